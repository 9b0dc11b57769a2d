"""2-D rotations and projections with the same floats on every CPU: no BLAS (docs/simulator.md
"Determinism across CPUs").

numpy's ``@`` on float64 arrays calls the BLAS it was built with (OpenBLAS), which picks a kernel
per CPU: on a CPU with FMA (x86 since 2013, the Haswell / SkylakeX / Zen kernels) a 2-term row sum
is one rounded product and one fused multiply-add, on one without (a Sandy Bridge, a virtual CPU
that hides FMA, ``OPENBLAS_CORETYPE=Sandybridge``) two rounded products and a rounded sum. The
simulator's box corners and collision test and the safety layer's frame transform went through
``@``, so an episode's floats differed between the two in the last bits (issue 19, thirteenth
session: ``benchmarks/trace_digest.py`` printed other digests with ``OPENBLAS_CORETYPE=Sandybridge``).

The functions here compute what the FMA kernels compute, in numba loops with LLVM's ``llvm.fma``
(one rounding, on every CPU: the FMA instruction where there is one, the C library's correctly
rounded ``fma`` where there is not), so the results are those of the CPUs the golden episodes were
recorded on, and the same everywhere:

* :func:`rows_times` — ``xy @ m + t`` for (N, 2) rows and a 2 × K matrix (OpenBLAS's gemm:
  ``fma(y, m[1, j], x · m[0, j])``, then ``+ t[j]`` as numpy adds);
* :func:`rows_dot` — ``xy @ v`` for a 2-vector (OpenBLAS's gemv: ``fma(x, v[0], y · v[1])``);
  (numpy's ``@`` with a single row or a single column calls gemv too, whose order differs from
  gemm's: :func:`rows_times` keeps gemm's whatever the shape; the package's uses have ≥ 4 rows and
  ≥ 2 columns, where the two agree with numpy);
* :func:`box_corners` — a box's four corners, ``local @ R(yaw)ᵀ + centre`` (the simulator's
  obstacles and ego, the LiDAR and annotated boxes, the replay log's boxes: one definition);
* :func:`fma` — the fused multiply-add itself, for kernels.

A dot product of two 2-vectors (numpy: ``x0·y0 + x1·y1``, two roundings and a sum on every CPU
measured) is plain arithmetic on floats; no function is needed. ``tests/test_planar.py`` holds each
function to the C library's ``fma`` (through ``ctypes``) bit for bit, to numpy's ``@`` under
OpenBLAS's FMA kernel, and checks that the package uses no ``@`` and no BLAS call.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

from synsimplex.jit import kernel


@intrinsic
def _llvm_fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    """``llvm.fma.f64``: a · b + c with one rounding."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@kernel(inline="always")
def fma(a, b, c):
    """a · b + c rounded once (float64), m² or whatever the units multiply to."""
    return _llvm_fma(a, b, c)


@kernel
def _rows_times(xy, m, t, out):
    for i in range(xy.shape[0]):
        x = xy[i, 0]
        y = xy[i, 1]
        for j in range(m.shape[1]):
            out[i, j] = fma(y, m[1, j], x * m[0, j]) + t[j]


@kernel
def _rows_dot(xy, v0, v1, out):
    for i in range(xy.shape[0]):
        out[i] = fma(xy[i, 0], v0, xy[i, 1] * v1)


@kernel
def _box_corners(cx, cy, c, s, hl, hw, out):
    # (the corners (±hl, ±hw) counter-clockwise from front-left, each row as _rows_times makes it
    # with m = R(yaw)ᵀ = [[c, s], [−s, c]] and t = the centre)
    for i in range(4):
        x = hl if i == 0 or i == 3 else -hl
        y = hw if i < 2 else -hw
        out[i, 0] = fma(y, -s, x * c) + cx
        out[i, 1] = fma(y, c, x * s) + cy


def box_corners(cx: float, cy: float, yaw_rad: float, length_m: float, width_m: float) -> np.ndarray:
    """The (4, 2) corners (m) of a ``length_m`` × ``width_m`` box centred at (``cx``, ``cy``) with
    heading ``yaw_rad`` (rad), counter-clockwise from the front-left corner: the local corners
    (±length/2, ±width/2) · R(yaw)ᵀ + centre, as :func:`rows_times` computes it."""
    out = np.empty((4, 2))
    _box_corners(float(cx), float(cy), math.cos(yaw_rad), math.sin(yaw_rad), 0.5 * float(length_m),
                 0.5 * float(width_m), out)
    return out


def _rows(xy: Any) -> np.ndarray:
    a = np.ascontiguousarray(xy, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"rows must have shape (N, 2), got {a.shape}")
    return a


def rows_times(xy: Any, m: Any, t: Any = None) -> np.ndarray:
    """``xy @ m + t`` (m): (N, 2) rows times a (2, K) matrix, plus a (K,) offset (default 0), as a
    new (N, K) float64 array, with the floats of OpenBLAS's FMA kernels on every CPU."""
    a = _rows(xy)
    mat = np.ascontiguousarray(m, dtype=np.float64)
    if mat.ndim != 2 or mat.shape[0] != 2:
        raise ValueError(f"matrix must have shape (2, K), got {mat.shape}")
    k = mat.shape[1]
    shift = np.zeros(k) if t is None else np.ascontiguousarray(t, dtype=np.float64).reshape(-1)
    if shift.shape != (k,):
        raise ValueError(f"offset must have shape ({k},), got {np.shape(t)}")
    out = np.empty((a.shape[0], k))
    _rows_times(a, mat, shift, out)
    return out


def rows_dot(xy: Any, v: Any) -> np.ndarray:
    """``xy @ v``: the (N,) dot products of (N, 2) rows with a 2-vector, as OpenBLAS's FMA gemv
    computes them, on every CPU."""
    a = _rows(xy)
    v0, v1 = (float(x) for x in np.asarray(v, dtype=np.float64).reshape(2))
    out = np.empty(a.shape[0])
    _rows_dot(a, v0, v1, out)
    return out


__all__ = ["box_corners", "fma", "rows_dot", "rows_times"]
