"""Command-line entry point: ``synsimplex <command> …``.

Each command lives in its own module under ``synsimplex.commands`` exposing
``register(subparsers)``; heavy imports happen inside the command's handler so that
``synsimplex --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Order = order in `synsimplex --help`.
COMMAND_MODULES = (
    "synsimplex.commands.sensors",
    "synsimplex.commands.detect",
    "synsimplex.commands.detectability",
    "synsimplex.commands.replay",
    "synsimplex.commands.node",
    "synsimplex.commands.play",
    "synsimplex.commands.graph",
    "synsimplex.commands.paper",
    "synsimplex.commands.run",
    "synsimplex.commands.campaign",
    "synsimplex.commands.study",
    "synsimplex.commands.bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="synsimplex",
        description=(
            "Synergistic Simplex runtime assurance for AV obstacle detection: a verifiable LiDAR "
            "detector with its detectability envelope, fault-graph admissibility checks, and "
            "closed-loop ML / Perception Simplex / Synergistic Simplex experiments."
        ),
    )
    from synsimplex import __version__

    parser.add_argument("--version", action="version", version=f"synsimplex {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # command not built yet in this checkout
                continue
            raise
        module.register(sub)
    return parser


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _either(names: list[str]) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def check_options(parser: argparse.ArgumentParser, argv: list[str]) -> None:
    """Before parsing: an unknown command or option is reported by the (sub)command it was given
    to, with the closest of that command's own names (``difflib``), e.g. ``synsimplex
    detectability: error: unrecognized option --plto; did you mean --plot?`` (argparse would
    print the top-level usage, or first complain about a required option, and suggest nothing:
    issue 21). Exits 2 as argparse does; returns when every option is known (abbreviations
    included) and leaves the rest to argparse."""
    import difflib

    current, prog = parser, parser.prog
    for token in argv:
        if token == "--":
            return
        sub = _subparsers(current)
        if not token.startswith("-") or token == "-" or _is_number(token):
            if sub is not None and token in sub.choices:
                current = sub.choices[token]
            elif sub is not None and current is parser:  # the first word names the command
                close = difflib.get_close_matches(token, list(sub.choices), n=3, cutoff=0.5)
                hint = f"; did you mean {_either(close)}?" if close else f"; see `{prog} --help`"
                parser.error(f"unknown command {token!r}{hint}")
            continue
        name = token.split("=", 1)[0]
        known = list(current._option_string_actions)
        if name in known or (name.startswith("--") and sum(k.startswith(name) for k in known) == 1):
            continue  # (argparse accepts an unambiguous prefix)
        close = difflib.get_close_matches(name, [k for k in known if k.startswith("--")], n=3, cutoff=0.6)
        hint = f"; did you mean {_either(close)}?" if close else f"; see `{current.prog} --help`"
        current.error(f"unrecognized option {name}{hint}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    check_options(parser, sys.argv[1:] if argv is None else list(argv))
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return _run_handler(args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        # an output folder or file that cannot be written (read-only, missing parent, disk full) or
        # an input that cannot be read: the user's path, named, exit 2 (docs/design.md "Errors")
        from synsimplex.commands import fail

        where = exc.filename if exc.filename is not None else "a file"
        return fail(f"{args.command}: cannot use {str(where)!r}: {exc.strerror or exc}")


def _run_handler(args: argparse.Namespace) -> int:
    """The command's status; Python warnings (NumPy, UserWarning) raised meanwhile are held back
    and printed afterwards, one line each, or dropped when the command refuses its input (exit 2:
    stderr is then the one error line; issue 21)."""
    import warnings

    status = 2
    with warnings.catch_warnings(record=True) as caught:  # the filters in force decide what is caught
        try:
            status = int(args.handler(args) or 0)
        finally:
            held = list(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
    if status != 2:
        for message in held:
            print(f"warning: {message}", file=sys.stderr)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
