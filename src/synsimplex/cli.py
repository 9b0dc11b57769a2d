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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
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
