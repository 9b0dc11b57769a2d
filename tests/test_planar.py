"""2-D rotations and projections with the same floats on every CPU (src/synsimplex/planar.py;
docs/simulator.md "Determinism across CPUs").

Found in issue 19's thirteenth session: numpy's ``@`` calls OpenBLAS, whose kernel depends on the
CPU, and ``benchmarks/trace_digest.py --draws 12`` printed other digests with
``OPENBLAS_CORETYPE=Sandybridge`` (a kernel without FMA) than with the FMA kernels (6 of 24 draws
differed). Four checks:

* :func:`~synsimplex.planar.rows_times` / :func:`~synsimplex.planar.rows_dot` equal the C
  library's ``fma`` composed as the docstring says (through ``ctypes``: neither numpy nor numba);
* they equal numpy's ``@`` under OpenBLAS's FMA kernel (a second interpreter with
  ``OPENBLAS_CORETYPE=Haswell``) — why the golden episodes did not move;
* the package uses no ``@``, no BLAS function of numpy and no LAPACK solver (an AST scan: the
  mutant, ``xy @ rot.T`` back in the safety layer's frame transform, fails it on any CPU; so would
  scipy's ``savgol_coeffs`` back in the ground methods' taps);
* whole episodes are bit for bit the same under OpenBLAS's FMA and non-FMA kernels (two
  interpreters; before this module the draw used here differed).
"""

from __future__ import annotations

import ast
import ctypes
import ctypes.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from synsimplex.planar import box_corners, fma, rows_dot, rows_times
from tests.numpy_cpu import cpu_features

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src" / "synsimplex"

_C = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
_C.fma.restype, _C.fma.argtypes = ctypes.c_double, [ctypes.c_double] * 3


def _c_fma(a: float, b: float, c: float) -> float:
    return _C.fma(float(a), float(b), float(c))


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


_coords = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False, width=64)
_unit = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, width=64)


@settings(max_examples=150, deadline=None)
@given(xy=hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)), elements=_coords),
       m=hnp.arrays(np.float64, st.tuples(st.just(2), st.integers(1, 5)), elements=_unit),
       with_t=st.booleans(), data=st.data())
def test_rows_times_is_the_c_library_s_fma_row_by_row(xy, m, with_t, data):
    t = data.draw(hnp.arrays(np.float64, (m.shape[1],), elements=_coords)) if with_t else None
    got = rows_times(xy, m, t)
    shift = np.zeros(m.shape[1]) if t is None else t
    want = np.array([[_c_fma(y, m[1, j], x * m[0, j]) + shift[j] for j in range(m.shape[1])] for x, y in xy])
    assert got.shape == want.shape and _bits(got) == _bits(want)


@settings(max_examples=100, deadline=None)
@given(xy=hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)), elements=_coords),
       v=hnp.arrays(np.float64, (2,), elements=_unit))
def test_rows_dot_is_the_c_library_s_fma_row_by_row(xy, v):
    got = rows_dot(xy, v)
    want = np.array([_c_fma(x, v[0], y * v[1]) for x, y in xy])
    assert _bits(got) == _bits(want)


@settings(max_examples=150, deadline=None)
@given(cx=_coords, cy=_coords, yaw=st.floats(-10.0, 10.0), length=st.floats(1e-3, 50.0), width=st.floats(1e-3, 50.0))
def test_box_corners_are_the_local_corners_times_the_rotation(cx, cy, yaw, length, width):
    """The one box-corner definition (sim, LiDAR, annotated and replay boxes) = rows_times of the
    local corners, counter-clockwise from front-left, by R(yaw)ᵀ plus the centre."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    want = rows_times(local, np.array([[c, s], [-s, c]]), np.array([cx, cy]))
    assert _bits(box_corners(cx, cy, yaw, length, width)) == _bits(want)


def test_fma_rounds_once_and_inputs_are_checked():
    assert fma(0.1, 10.0, -1.0) == _c_fma(0.1, 10.0, -1.0) == 5.551115123125783e-17  # (0.1 * 10.0 - 1.0 == 0.0)
    strided = np.arange(12.0).reshape(6, 2)[::2]  # a non-contiguous view: copied, same numbers
    assert _bits(rows_times(strided, np.eye(2))) == _bits(strided)
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        rows_times(np.zeros((3, 3)), np.eye(2))
    with pytest.raises(ValueError, match=r"shape \(2, K\)"):
        rows_times(np.zeros((3, 2)), np.eye(3))
    with pytest.raises(ValueError, match=r"offset must have shape \(2,\)"):
        rows_times(np.zeros((3, 2)), np.eye(2), [1.0, 2.0, 3.0])


# --------------------------------------------------------------------------------------------
# numpy's @ under OpenBLAS
# --------------------------------------------------------------------------------------------
def _openblas() -> bool:
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    except Exception:
        return False
    return "openblas" in str(blas.get("name", "")).lower()


def _fma_cpu() -> bool:
    """Does this CPU have AVX2 and FMA (OpenBLAS's Haswell kernel can run)? numpy's own CPU
    features (False where it cannot tell)."""
    found = cpu_features()
    return bool(found.get("AVX2") and found.get("FMA3"))


_AGAINST_NUMPY = r"""
import json, math
import numpy as np
from synsimplex.planar import rows_dot, rows_times
rng = np.random.default_rng(19)
bad = {"gemm": 0, "gemv": 0, "dot2": 0}
for _ in range(400):
    n, k = int(rng.integers(2, 40)), int(rng.integers(2, 6))
    xy = rng.normal(0.0, 40.0, (n, 2))
    h = rng.uniform(-4.0, 4.0)
    rot_t = np.array([[math.cos(h), math.sin(h)], [-math.sin(h), math.cos(h)]])
    t = rng.normal(0.0, 100.0, 2)
    m = rng.normal(0.0, 1.0, (2, k))
    v = rng.normal(0.0, 1.0, 2)
    bad["gemm"] += int((rows_times(xy, rot_t, t) != xy @ rot_t + t).sum() + (rows_times(xy, m) != xy @ m).sum())
    bad["gemv"] += int((rows_dot(xy, v) != xy @ v).sum())
    p = xy[0]
    bad["dot2"] += int(float(p @ v) != float(p[0] * v[0] + p[1] * v[1]))
print(json.dumps(bad))
"""


def _start(code: str, coretype: str) -> subprocess.Popen:
    env = {**os.environ, "OPENBLAS_CORETYPE": coretype}
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=REPO)


def _last_line(proc: subprocess.Popen, timeout: float = 600) -> str:
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-2000:]
    return out.strip().splitlines()[-1]


def _run(code: str, coretype: str) -> str:
    return _last_line(_start(code, coretype))


@pytest.mark.skipif(not _openblas(), reason="numpy is not built on OpenBLAS")
@pytest.mark.skipif(not _fma_cpu(), reason="no AVX2 + FMA CPU: OpenBLAS's Haswell kernel cannot run")
def test_the_functions_are_numpy_s_matmul_under_openblas_s_fma_kernel():
    """What the golden episodes were recorded with: numpy's ``@`` of (N ≥ 2, 2) rows by a (2, K ≥ 2)
    matrix (gemm), by a 2-vector (gemv), and the 2-vector dot product (plain arithmetic)."""
    assert json.loads(_run(_AGAINST_NUMPY, "Haswell")) == {"gemm": 0, "gemv": 0, "dot2": 0}


# --------------------------------------------------------------------------------------------
# no @ and no BLAS call in the package
# --------------------------------------------------------------------------------------------
_BLAS_CALLS = frozenset({"dot", "matmul", "inner", "vdot", "tensordot", "einsum", "outer", "kron"})
#: scipy functions that solve through LAPACK (the Savitzky–Golay taps were scipy's savgol_coeffs)
_LAPACK_NAMES = frozenset({"savgol_coeffs", "savgol_filter", "lstsq", "solve", "inv", "pinv"})


def blas_uses(source: str) -> list[tuple[int, str]]:
    """(line, what) of every ``@`` / ``@=``, every ``np.<BLAS function>`` or ``.dot(`` call, and every
    import of a LAPACK solver (scipy.linalg, numpy.linalg, savgol_coeffs, lstsq, …)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.BinOp, ast.AugAssign)) and isinstance(node.op, ast.MatMult):
            found.append((node.lineno, "@"))
        elif isinstance(node, ast.Attribute) and node.attr in _BLAS_CALLS and (
                node.attr == "dot" or (isinstance(node.value, ast.Name) and node.value.id in ("np", "numpy"))):
            found.append((node.lineno, node.attr))
        elif isinstance(node, ast.Attribute) and node.attr == "linalg":
            found.append((node.lineno, "linalg"))
        elif isinstance(node, ast.ImportFrom) and node.module and (
                node.module.startswith(("scipy.linalg", "numpy.linalg"))
                or any(a.name in _LAPACK_NAMES for a in node.names)):
            found.append((node.lineno, node.module))
    return sorted(found)


def test_the_package_uses_no_blas():
    # np.linalg.norm(x, axis=1) is sqrt(add.reduce(x * x)): no BLAS (without an axis it calls dot)
    allowed = {"lidar/raycast/noise.py": 1, "lidar/sensor_fit.py": 2}
    found = {}
    for p in sorted(SRC.rglob("*.py")):
        rel = str(p.relative_to(SRC))
        uses = blas_uses(p.read_text())
        if [w for _, w in uses if w != "linalg"] or len(uses) != allowed.get(rel, 0):
            found[rel] = uses
    assert not found, f"BLAS-dependent calls (use synsimplex.planar or plain arithmetic): {found}"
    for rel in allowed:
        assert "linalg.norm(" in (SRC / rel).read_text() and "axis=1)" in (SRC / rel).read_text()


def test_the_scan_finds_the_mutant():
    assert blas_uses("def f(xy, rot, shift):\n    return xy @ rot.T + shift\n") == [(2, "@")]
    assert blas_uses("import numpy as np\nv = np.dot(a, b)\nw = a.dot(b)\nz = np.linalg.norm(a)\n") == [
        (2, "dot"), (3, "dot"), (4, "linalg")]
    assert blas_uses("def taps(w):\n    from scipy.signal import savgol_coeffs\n    return savgol_coeffs(w, 2)\n") == [
        (2, "scipy.signal")]


# --------------------------------------------------------------------------------------------
# whole episodes under both kernels
# --------------------------------------------------------------------------------------------
#: examples/campaigns/in_envelope_ss.yaml's draw 3 (seed 3; ``CampaignSpec.tasks``' overrides for it)
_DRAW_3 = {"preset": "default", "sim.end_when_passed": "true", "obstacles.0.distance_m": "102.648",
           "obstacles.0.height_m": "2.721", "obstacles.0.width_m": "2.057", "obstacles.0.lateral_offset_m": "-0.147",
           "ego.cruise_speed_mps": "10.337", "lidar.sensor": "hdl64", "fault.type": "drop", "lidar.rate_hz": "10.0"}

_EPISODE_DIGEST = "DRAW_3 = " + repr(_DRAW_3) + r"""
import hashlib, json
import numpy as np
from synsimplex.sim.runner import run_episode
from synsimplex.sim.scenarios import load_scenario

def canon(v):
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, dict):
        return {str(k): canon(x) for k, x in sorted(v.items(), key=lambda kv: str(kv[0]))
                if not str(k).startswith("timing") and str(k) not in ("wall_s", "elapsed_s")}
    if isinstance(v, (list, tuple)):
        return [canon(x) for x in v]
    if hasattr(v, "tolist"):
        return canon(v.tolist())
    return v if isinstance(v, (int, str, bool, type(None))) else repr(v)

# which OpenBLAS kernel ran: does numpy's @ round each product and the sum (no FMA)?
rng = np.random.default_rng(0)
xy, m = rng.normal(0.0, 40.0, (64, 2)), rng.normal(0.0, 1.0, (2, 2))
plain = bool((xy @ m == xy[:, :1] * m[0] + xy[:, 1:] * m[1]).all())
steps = []
def on_step(layer, t_s, ego, proposal, step):
    steps.append([repr(t_s), repr(step.control), step.branch, repr(step.speed_cap_mps),
                  [o.footprint.wkt for o in step.verified_obstacles]])
r = run_episode(load_scenario("exp1_in_lane", DRAW_3), "ss", 3, trace=True, on_step=on_step)
rec = {k: v for k, v in r.to_record().items() if k != "wall_s"}
digest = hashlib.sha256(json.dumps(canon([r.trace, rec, steps]), sort_keys=True, default=repr).encode()).hexdigest()
print(json.dumps({"digest": digest, "numpy_plain": plain}))
"""


@pytest.mark.slow
@pytest.mark.skipif(not _openblas(), reason="numpy is not built on OpenBLAS")
@pytest.mark.skipif(not _fma_cpu(), reason="no AVX2 + FMA CPU: no FMA kernel to compare with")
def test_an_episode_is_the_same_under_openblas_s_fma_and_non_fma_kernels():
    """In-envelope draw 3 (hdl64, a parked car missed by the ML layer): its trace, record and every step's
    control and footprints, floats by repr. Before synsimplex.planar (at da89276: ``@`` in the frame
    transform and the box corners) the two digests differed."""
    runs = [_start(_EPISODE_DIGEST, kernel) for kernel in ("Haswell", "Sandybridge")]  # (side by side)
    fma_run, plain_run = (json.loads(_last_line(p)) for p in runs)
    # (the two kernels really differ: else the comparison would prove nothing)
    assert fma_run["numpy_plain"] is False and plain_run["numpy_plain"] is True
    assert fma_run["digest"] == plain_run["digest"]
