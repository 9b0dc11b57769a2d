"""Run the README's tour, every command as written, from a fresh clone, and time each (issue 13).

    python benchmarks/bench_tour.py [--only WORD ...] [--skip WORD ...] [--keep]

The clone is ``git clone`` of this checkout (committed state) into a temporary folder, with a
``shared`` link beside it pointing at ``../shared`` (the data the tour reads); every command runs
with the clone as working directory and its ``src/`` first on ``PYTHONPATH``, so the installed
package in this venv is not what runs. A warm-up (``synsimplex detect`` on the nuScenes sweep)
fills a fresh numba cache first, as the README's times are "after the first run has compiled the
LiDAR kernels"; the warm-up's own time is printed too. Prints one row per command: exit code,
wall time (s), the load average before it started, and the files it wrote. Exit 1 if any command
exits other than as the README expects (:func:`expected_exits`: 0; ``graph check`` 0 or 1; a
``campaign --mutate`` run 1, the collisions the mutant must let through).
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_ROW = re.compile(r"^\|\s*(?P<cmds>`[^|]+)\|")


def tour_commands(readme: Path) -> list[str]:
    """The commands of the README's "A short tour" table, in order (a cell may hold several
    commands separated by `` / ``); each is the text between backticks in the first column."""
    text = readme.read_text(encoding="utf-8")
    start = text.index("## A short tour")
    end = text.index("\n## ", start + 1)
    commands = []
    for line in text[start:end].splitlines():
        match = _ROW.match(line)
        if match:
            commands.extend(re.findall(r"`([^`]+)`", match.group("cmds")))
    return commands


def expected_exits(command: str) -> tuple[int, ...]:
    """The exit codes the README's tour promises for ``command``: a fault-graph check may say 1
    (an inadmissible input); a mutant campaign must say 1 (it finds the collisions the removed
    safeguard lets through: 0 would mean the evidence failed); everything else 0."""
    if command.startswith("synsimplex graph check"):
        return (0, 1)
    if "--mutate" in command:
        return (1,)
    return (0,)


def _snapshot(folder: Path) -> set[str]:
    skip = {".git", ".venv", ".numba-cache"}  # the numba cache is this benchmark's own, not an output
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if not skip & set(p.parts)}


def _new_outputs(before: set[str], after: set[str]) -> str:
    tops = sorted({Path(p).parts[0] for p in after - before})
    return ", ".join(tops) if tops else "—"


def run_tour(commands: list[str], clone: Path, logs: Path | None = None) -> list[tuple[str, int, float, float, str]]:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(clone / "src"))
    env["NUMBA_CACHE_DIR"] = str(clone / ".numba-cache")
    bin_dir = Path(sys.executable).parent
    env["PATH"] = os.pathsep.join((str(bin_dir), env.get("PATH", "")))
    rows = []
    for command in commands:
        load = os.getloadavg()[0]
        before = _snapshot(clone)
        t0 = time.perf_counter()
        proc = subprocess.run(shlex.split(command), cwd=clone, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - t0
        rows.append((command, proc.returncode, wall, load, _new_outputs(before, _snapshot(clone))))
        if logs is not None:
            name = re.sub(r"[^A-Za-z0-9]+", "_", command)[:80]
            (logs / f"{len(rows):02d}_{name}.log").write_text(f"$ {command}\n{proc.stdout}\n--- stderr\n{proc.stderr}")
        print(f"{proc.returncode:>3} {wall:8.1f} s  load {load:4.1f}  {command}", flush=True)
        if proc.returncode not in (0, 1):
            print(proc.stderr[-2000:], file=sys.stderr)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", default=[], help="run only commands containing one of these words")
    ap.add_argument("--skip", nargs="*", default=[], help="skip commands containing one of these words")
    ap.add_argument("--keep", action="store_true", help="keep the clone and print where it is")
    ap.add_argument("--logs", type=Path, help="write each command's stdout and stderr to a file in this folder")
    args = ap.parse_args()
    commands = tour_commands(ROOT / "README.md")
    if args.only:
        commands = [c for c in commands if any(w in c for w in args.only)]
    commands = [c for c in commands if not any(w in c for w in args.skip)]
    base = Path(tempfile.mkdtemp(prefix="synsimplex-tour-"))
    clone = base / "synsimplex"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    (base / "shared").symlink_to(ROOT.parent / "shared")
    head = subprocess.run(["git", "-C", str(clone), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    print(f"fresh clone of {head.stdout.strip()} at {clone}; {os.cpu_count()} CPUs")
    warm = run_tour(["synsimplex detect ../shared/data/nuscenes-demo/LIDAR_TOP.pcd.bin --sensor hdl32"], clone)
    print(f"(warm-up above: compiles the LiDAR kernels into a fresh cache, {warm[0][2]:.1f} s)")
    if args.logs:
        args.logs.mkdir(parents=True, exist_ok=True)
    rows = run_tour(commands, clone, args.logs)
    print("\n| command | exit | wall (s) | load before | wrote |\n|---|--:|--:|--:|---|")
    for command, code, wall, load, wrote in rows:
        print(f"| `{command}` | {code} | {wall:.1f} | {load:.1f} | {wrote} |")
    failed = [c for c, code, *_ in rows if code not in expected_exits(c)]
    if args.keep:
        print(f"clone kept at {clone}")
    else:
        subprocess.run(["rm", "-rf", str(base)], check=False)
    if failed:
        print("failed: " + "; ".join(failed), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
