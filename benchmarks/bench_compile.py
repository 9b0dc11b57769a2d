"""Where the cold start's numba compile time goes (issue 13): per-kernel compile seconds of one
``synsimplex detect`` run on an empty numba cache.

    python benchmarks/bench_compile.py [--cloud FILE] [--sensor hdl32] [-- extra detect args]

Runs ``synsimplex detect <cloud> --sensor <sensor> --json <extra>`` in a fresh interpreter with a
new empty ``NUMBA_CACHE_DIR`` and numba's ``numba:compile`` events recorded: for every compiled
specialisation, its inclusive time (start to end of its compile) and its exclusive time (minus
the kernels compiled while it was being typed: numba compiles a callee inside its caller's
compile). Prints one line per specialisation, largest exclusive first, and the totals, plus the
whole run's wall time. A cache load fires no event, so a warm run lists nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CLOUD = ROOT.parent / "shared" / "data" / "nuscenes-demo" / "LIDAR_TOP.pcd.bin"

#: run inside the fresh interpreter: argv[1] = JSON list of the detect arguments
PROFILE_SCRIPT = r"""
import contextlib, io, json, sys, time
from numba.core import event

records, stack = [], []

class Listener(event.Listener):
    def on_start(self, ev):
        d = ev.data.get("dispatcher")
        f = getattr(d, "py_func", None)
        name = f"{getattr(f, '__module__', '?')}.{getattr(f, '__name__', '?')}"
        sig = ", ".join(str(a) for a in ev.data.get("args", ()))
        stack.append([name, sig, time.perf_counter(), 0.0])

    def on_end(self, ev):
        name, sig, t0, children = stack.pop()
        incl = time.perf_counter() - t0
        if stack:
            stack[-1][3] += incl
        records.append({"kernel": name, "signature": sig, "inclusive_s": incl, "exclusive_s": incl - children})

event.register("numba:compile", Listener())
from synsimplex.cli import main
t0 = time.perf_counter()
with contextlib.redirect_stdout(io.StringIO()):
    rc = main(json.loads(sys.argv[1]))
wall = time.perf_counter() - t0
print(json.dumps({"rc": rc, "wall_s": wall, "records": records}))
"""


def profile(detect_args: list[str], cache_dir: Path) -> dict:
    """The compile records of one fresh ``detect`` run on ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT / "src"), env.get("PYTHONPATH")) if p)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", PROFILE_SCRIPT, json.dumps(detect_args)], env=env,
                          capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"profile run failed ({proc.returncode}):\n{proc.stderr}")
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["process_wall_s"] = wall
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cloud", type=Path, default=DEFAULT_CLOUD, help="sweep file (default: the nuScenes demo)")
    ap.add_argument("--sensor", default="hdl32", help="sensor preset (default: hdl32)")
    ap.add_argument("--json", action="store_true", help="print the records as JSON")
    ap.add_argument("extra", nargs="*", help="more detect arguments (after --), e.g. -- --forward 90")
    args = ap.parse_args()
    detect_args = ["detect", str(args.cloud), "--sensor", args.sensor, "--json", *args.extra]
    with tempfile.TemporaryDirectory(prefix="bench-compile-") as tmp:
        res = profile(detect_args, Path(tmp) / "numba-cache")
    if args.json:
        print(json.dumps(res, indent=1))
        return 0
    recs = sorted(res["records"], key=lambda r: -r["exclusive_s"])
    print(f"load average: {os.getloadavg()[0]:.2f}   synsimplex {' '.join(detect_args)}")
    print(f"{'exclusive s':>11} {'inclusive s':>11}  kernel (signature)")
    for r in recs:
        print(f"{r['exclusive_s']:11.2f} {r['inclusive_s']:11.2f}  {r['kernel']} ({r['signature']})")
    top = sum(r["exclusive_s"] for r in recs)
    print(f"{len(recs)} specialisations compiled, {top:.2f} s of compile; "
          f"main() {res['wall_s']:.2f} s, whole process {res['process_wall_s']:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
