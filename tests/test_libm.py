"""Results are functions of the inputs on every CPU (src/synsimplex/libm.py; docs/design.md
"Determinism").

Found on an AVX-512 host (issue 19, eleventh session): numpy's SVML loops for ``arctan``,
``arctan2``, ``tan``, ``power`` … differ from libm in the last bits, and the golden episode
``s2m_planner/ss/0`` changed digest there (its planner's ``np.arctan`` headings). Three checks:

* every function of :mod:`synsimplex.libm` equals the C library's own function (called through
  ``ctypes``: an oracle that is neither numpy nor numba) bit for bit, float64 and float32;
* the package calls none of numpy's dispatched functions outside a numba kernel (an AST scan; the
  mutant — ``np.arctan2`` back in the range image's column rule — fails it on any CPU);
* on a CPU with AVX-512, the golden episodes give the stored digests with numpy's AVX-512 loops
  switched off too (a second interpreter with ``NPY_DISABLE_CPU_FEATURES``): the same numbers
  with and without them. Skipped, saying so, on a CPU without AVX-512 (both runs would be one).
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

from synsimplex import libm
from tests.numpy_cpu import cpu_dispatch, cpu_features

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src" / "synsimplex"

_C = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")


def _c_function(name: str, n_args: int, single: bool):
    fn = getattr(_C, name + ("f" if single else ""))
    c_type = ctypes.c_float if single else ctypes.c_double
    fn.restype, fn.argtypes = c_type, [c_type] * n_args
    return fn


#: (libm.<name>, the C function's name, arguments)
_FUNCTIONS = (("atan", "atan", 1), ("tan", "tan", 1), ("exp", "exp", 1), ("atan2", "atan2", 2),
              ("power", "pow", 2))


def _reference(c_name: str, n_args: int, args: list[np.ndarray]) -> np.ndarray:
    single = all(a.dtype == np.float32 for a in args)
    fn = _c_function(c_name, n_args, single)
    dt = np.float32 if single else np.float64
    flat = [np.broadcast_to(a, np.broadcast_shapes(*(b.shape for b in args))).ravel() for a in args]
    out = np.array([fn(*(float(v[i]) for v in flat)) for i in range(flat[0].size)], dtype=dt)
    return out.reshape(np.broadcast_shapes(*(a.shape for a in args)))


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """The same dtype, shape and bits, a NaN matching any NaN (its payload is not a result: a digest
    writes every NaN as 'nan')."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    return bool((nan_a == nan_b).all()) and a[~nan_a].tobytes() == b[~nan_b].tobytes()


_floats64 = st.floats(allow_nan=True, allow_infinity=True, width=64)
_floats32 = st.floats(allow_nan=True, allow_infinity=True, width=32)


@pytest.mark.parametrize("name, c_name, n_args", _FUNCTIONS)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_each_function_is_the_c_library_s_bit_for_bit(name, c_name, n_args, data):
    dtype = data.draw(st.sampled_from([np.float64, np.float32]))
    shape = data.draw(hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=40))
    elements = _floats32 if dtype is np.float32 else _floats64
    args = [data.draw(hnp.arrays(dtype, shape, elements=elements)) for _ in range(n_args)]
    if n_args == 2 and data.draw(st.booleans()):  # a row against a matrix: numpy's broadcasting
        args[1] = args[1][..., :1] if args[1].ndim else args[1]
    with np.errstate(all="ignore"):
        got = getattr(libm, name)(*args)
    want = _reference(c_name, n_args, args)
    assert _same_bits(np.asarray(got), want), (name, args, got, want)


def test_typical_values_a_cube_and_a_python_exponent():
    u = np.linspace(0.0, 1.0, 101)
    assert _same_bits(libm.power(u, 3.0), np.array([math.pow(v, 3.0) for v in u]))
    assert libm.power(np.float32([2.0]), 3.0).dtype == np.float32  # a Python number does not widen
    for exponent in (3.0, 3, np.float64(3.0), np.float32(3.0)):  # numpy's own result type, a numpy scalar widening
        assert libm.power(np.float32([2.0]), exponent).dtype == np.power(np.float32([2.0]), exponent).dtype
    assert libm.atan2(np.float64([1.0]), np.float32([1.0])).dtype == np.float64
    assert libm.tan([]).shape == (0,) and libm.atan(0.5).shape == ()
    ro = np.arange(6.0).reshape(2, 3)
    ro.setflags(write=False)
    assert _same_bits(libm.atan2(ro[:, ::2], ro[0, ::2]),
                      np.array([[math.atan2(a, b) for a, b in zip(r[::2], ro[0, ::2])] for r in ro]))


# --------------------------------------------------------------------------------------------
# no dispatched numpy function outside a kernel
# --------------------------------------------------------------------------------------------
_KERNEL_DECORATORS = {"kernel", "njit", "jit", "vectorize", "guvectorize", "generated_jit"}


def _is_kernel(fn: ast.FunctionDef) -> bool:
    for dec in fn.decorator_list:
        node = dec.func if isinstance(dec, ast.Call) else dec
        name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")
        if name in _KERNEL_DECORATORS:
            return True
    return False


def dispatched_calls(source: str, numpy_names: frozenset[str] = libm.SVML_DISPATCHED) -> list[tuple[int, str]]:
    """(line, name) of every ``np.<name>`` / ``numpy.<name>`` reference with a dispatched name
    outside a function compiled by numba."""
    tree = ast.parse(source)
    inside: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _is_kernel(node):
            inside.update(id(n) for n in ast.walk(node))
    return sorted((node.lineno, node.attr) for node in ast.walk(tree)
                  if isinstance(node, ast.Attribute) and node.attr in numpy_names and id(node) not in inside
                  and isinstance(node.value, ast.Name) and node.value.id in ("np", "numpy"))


def test_the_package_calls_no_dispatched_numpy_function_outside_a_kernel():
    found = {str(p.relative_to(SRC)): calls for p in sorted(SRC.rglob("*.py"))
             if (calls := dispatched_calls(p.read_text()))}
    assert not found, f"numpy functions whose AVX-512 loops differ from libm (use synsimplex.libm): {found}"


def test_the_scan_finds_a_call_and_skips_a_kernel():
    src = ("import numpy as np\nfrom synsimplex.jit import kernel\n"
           "def path(s):\n    return np.arctan(s)\n"
           "@kernel\ndef k(a):\n    return np.arctan2(a, a)\n"
           "@kernel(inline='always')\ndef k2(a):\n    return np.tan(a)\n"
           "def fine(a):\n    return np.sin(a) + np.hypot(a, a)\n")
    assert dispatched_calls(src) == [(4, "arctan")]
    # the defect as found was the planner's np.arctan (now libm's atan inside its kernel); a mutant
    # of another site: the range image's column rule
    module = (SRC / "lidar" / "range_image.py").read_text()
    site = "libm.atan2(p[:, 1], p[:, 0])"
    assert not dispatched_calls(module) and module.count(site) == 1
    mutant = module.replace(site, "np.arctan2(p[:, 1], p[:, 0])")
    assert dispatched_calls(mutant) == [(module[:module.index(site)].count("\n") + 1, "arctan2")]


# --------------------------------------------------------------------------------------------
# the golden episodes with and without numpy's AVX-512 loops
# --------------------------------------------------------------------------------------------
def _avx512_dispatch() -> list[str]:
    """The AVX-512 targets numpy dispatches to on this CPU (empty: none, or cannot tell)."""
    found = cpu_features()
    return [t for t in cpu_dispatch() if found.get(t) and (t.startswith("AVX512") or t == "X86_V4")]


_GOLDEN_IN_CHILD = """
import json, sys
from tests.sim import golden
stored = golden.load()
out = {e["name"]: golden.run(e)["digest"] == stored[e["name"]]["digest"] for e in golden.episodes()}
print(json.dumps(out))
"""


@pytest.mark.slow
def test_golden_episodes_are_the_same_without_numpy_s_avx512_loops():
    targets = _avx512_dispatch()
    if not targets:
        pytest.skip("numpy dispatches no AVX-512 loop on this CPU: the default run is already that run")
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES=" ".join(targets))
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "src"), env.get("PYTHONPATH", "")])
    child = subprocess.run([sys.executable, "-c", _GOLDEN_IN_CHILD], cwd=REPO, env=env, capture_output=True,
                           text=True, timeout=1800)
    assert child.returncode == 0, child.stderr[-3000:]
    same = json.loads(child.stdout.strip().splitlines()[-1])
    changed = [name for name, ok in same.items() if not ok]
    assert len(same) > 40 and not changed, f"digest differs with numpy's AVX-512 loops off ({targets}): {changed}"


#: numpy ufuncs and the C library's function of the same value (CPython's math.hypot is its own
#: algorithm, not libm's: the oracle is the C function through ctypes)
_LIBM_OF = {"sin": "sin", "cos": "cos", "sqrt": "sqrt", "hypot": "hypot", "tanh": "tanh", "arctan2": "atan2",
            "arctan": "atan", "tan": "tan", "exp": "exp", "log": "log", "arcsin": "asin", "arccos": "acos",
            "sinh": "sinh", "cosh": "cosh", "log1p": "log1p", "expm1": "expm1", "log10": "log10", "log2": "log2",
            "cbrt": "cbrt"}


def _numpy_names_called(numpy_names: frozenset[str]) -> set[str]:
    return {name for p in SRC.rglob("*.py") for _, name in dispatched_calls(p.read_text(), numpy_names)}


def test_numpy_functions_the_package_calls_outside_kernels_give_libm_s_values_on_this_cpu():
    """The other side of SVML_DISPATCHED: every numpy function with a libm counterpart that the
    package still calls outside a kernel (np.sin, np.cos, np.hypot, np.sqrt …) gives libm's value on
    this CPU, element for element, over 20,000 random values — on an AVX-512 CPU the claim that
    those loops are not SVML's; and every name in SVML_DISPATCHED that differs here is one the
    scan above keeps out of the package."""
    called = _numpy_names_called(frozenset(_LIBM_OF))
    assert called >= {"sin", "cos", "sqrt", "hypot"}  # (the scan sees the package's calls at all)
    assert not called & libm.SVML_DISPATCHED
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-60.0, 60.0, 20_000), rng.uniform(-60.0, 60.0, 20_000)
    for name in sorted(called):
        fn = getattr(np, name)
        ref = _c_function(_LIBM_OF[name], fn.nin, False)
        args = (x, y) if fn.nin == 2 else ((np.abs(x),) if name in ("sqrt", "log", "log10", "log2") else (x / 60.0,))
        want = np.array([ref(*(float(a) for a in v)) for v in zip(*args)], dtype=np.float64)
        assert _same_bits(fn(*args), want), f"np.{name} differs from libm on this CPU: add it to SVML_DISPATCHED"


def test_no_kernel_asks_numba_for_fastmath():
    """numba keeps IEEE order (no reassociation, no contraction to FMA) unless a kernel asks for
    ``fastmath``: then its sums could differ between CPUs of different vector widths
    (docs/simulator.md "Determinism across CPUs")."""
    asked = [f"{p.relative_to(SRC)}:{node.lineno}" for p in sorted(SRC.rglob("*.py"))
             for node in ast.walk(ast.parse(p.read_text()))
             if isinstance(node, ast.keyword) and node.arg == "fastmath"]
    assert not asked, asked
    assert any(isinstance(n, ast.keyword) and n.arg == "fastmath"
               for n in ast.walk(ast.parse("@kernel(fastmath=True)\ndef k(a):\n    return a\n")))  # (the scan's own test)
