"""Transcendental functions on arrays with the C library's results on every CPU (docs/simulator.md
"Determinism across CPUs").

numpy dispatches ``arctan2``, ``arctan``, ``arcsin``, ``arccos``, ``tan``, ``exp``, ``log``,
``power`` (``a ** 3`` included) and a dozen more to SVML loops on CPUs with AVX-512, whose last
bits differ from libm's — the functions ``math`` and numba kernels call — in 0.01–40 % of the
values (numpy 2.4.6, 20,000 random values each: arctan2 7.7 %, its float32 loop 39 %, log 0.015 %;
``sin``, ``cos``, ``sqrt``, ``hypot`` and the reductions do not differ). A simulated episode is
then not a function of its inputs alone: one golden episode's planner headings (``np.arctan``)
moved in the last bit on an AVX-512 host and its digest changed (issue 19, eleventh session). On
CPUs without AVX-512, numpy's loops give libm's values exactly, so these functions are what numpy
computes there, on every CPU.

Each takes array-likes of real numbers and returns a new array of their (broadcast) shape, float32
when every array argument is float32 (libm's ``atanf``, ``atan2f``, …: what numpy computes for them
without AVX-512), else float64; the work is one numba loop per call (:func:`synsimplex.jit.kernel`),
element by element through libm — a few µs a call, ~20 µs for :func:`power` of a scalar exponent
(broadcast): inside a kernel, call ``math`` there instead. For one number use ``math`` itself.
``tests/test_libm.py`` holds every function to the C library's own (through ``ctypes``) bit for
bit and checks that the package calls none of numpy's dispatched functions outside a numba kernel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from synsimplex.jit import kernel

#: numpy's float64 ufuncs whose AVX-512 loops differ from libm (numpy 2.4.6 on an AVX-512 host,
#: 10^5 random values each; tanh and float_power did not): the package calls them only inside numba
#: kernels, else through here
SVML_DISPATCHED = frozenset({
    "arccos", "arccosh", "arcsin", "arcsinh", "arctan", "arctan2", "arctanh", "cbrt", "cosh", "exp", "exp2",
    "expm1", "log", "log10", "log1p", "log2", "power", "sinh", "tan",
})


@kernel
def _atan_loop(a, out):
    for i in range(a.shape[0]):
        out[i] = math.atan(a[i])


@kernel
def _tan_loop(a, out):
    for i in range(a.shape[0]):
        out[i] = math.tan(a[i])


@kernel
def _exp_loop(a, out):
    for i in range(a.shape[0]):
        out[i] = math.exp(a[i])


@kernel
def _atan2_loop(y, x, out):
    for i in range(y.shape[0]):
        out[i] = math.atan2(y[i], x[i])


@kernel
def _pow_loop(a, p, out):
    for i in range(a.shape[0]):
        out[i] = math.pow(a[i], p[i])


def _dtype(*values: Any) -> type:
    """numpy's result type of these functions: float32 when every array argument is float32 (a
    Python int or float does not count, as in numpy; a numpy scalar does: np.float64(3.0) makes
    float64), else float64."""
    arrays = [v for v in values if type(v) not in (int, float)]
    if arrays and all(getattr(v, "dtype", None) == np.float32 for v in arrays):
        return np.float32
    return np.float64


def _flat(arr: np.ndarray, shape: tuple) -> np.ndarray:
    """``arr`` as a contiguous, writeable 1-D array of ``shape``'s elements (numba compiles one
    loop for writeable arrays; a read-only or broadcast one is copied)."""
    if arr.shape != shape:
        arr = np.broadcast_to(arr, shape)
    if not (arr.flags.c_contiguous and arr.flags.writeable):
        arr = np.array(arr, order="C")
    return arr.reshape(-1)


def _unary(loop: Any, a: Any) -> np.ndarray:
    arr = np.asarray(a, dtype=_dtype(a))
    out = np.empty(arr.shape, dtype=arr.dtype)
    if arr.size:
        loop(_flat(arr, arr.shape), out.reshape(-1))
    return out


def _binary(loop: Any, a: Any, b: Any) -> np.ndarray:
    dt = _dtype(a, b)
    x, y = np.asarray(a, dtype=dt), np.asarray(b, dtype=dt)
    shape = np.broadcast_shapes(x.shape, y.shape)
    out = np.empty(shape, dtype=dt)
    if out.size:
        loop(_flat(x, shape), _flat(y, shape), out.reshape(-1))
    return out


def atan(a: Any) -> np.ndarray:
    """``math.atan`` of every element (rad): ``np.arctan`` without the CPU-dependent last bits."""
    return _unary(_atan_loop, a)


def tan(a: Any) -> np.ndarray:
    """``math.tan`` of every element (a in rad): ``np.tan`` without the CPU-dependent last bits."""
    return _unary(_tan_loop, a)


def exp(a: Any) -> np.ndarray:
    """``math.exp`` of every element: ``np.exp`` without the CPU-dependent last bits."""
    return _unary(_exp_loop, a)


def atan2(y: Any, x: Any) -> np.ndarray:
    """``math.atan2(y, x)`` element by element (rad, in [−π, π]), broadcast: ``np.arctan2``
    without the CPU-dependent last bits."""
    return _binary(_atan2_loop, y, x)


def power(a: Any, p: Any) -> np.ndarray:
    """``math.pow(a, p)`` element by element, broadcast (``a ** p`` of numpy arrays for an exponent
    other than 0, ±1, 0.5 and 2, which numpy computes exactly by other means); NaN where libm's
    ``pow`` has no real value (a negative base, a non-integer exponent), as numpy gives."""
    return _binary(_pow_loop, a, p)


__all__ = ["SVML_DISPATCHED", "atan", "atan2", "exp", "power", "tan"]
