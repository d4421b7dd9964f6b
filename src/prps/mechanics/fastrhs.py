"""The C backend: the whole right-hand side ``dx/dt = f(t, x; mode)`` in C, one state or a batch
in one call.

The C source is generated but for a small driver: ``prps_generated`` holds the parameter table
(``params.h``), the kinematics (``kinematics.c``), Eq. 3's products (``kane.c``) and every force
and mass model (``models.c``); ``csrc/prps_rhs.c`` looks up the atmosphere and the wind, runs
the phase logic, solves Eq. 3 by L D L^T and runs vector lanes and threads. The model's numbers
are packed once by :mod:`prps.mechanics.parameters` into the generated table, whose hash the compiled
library reports and this module checks.

The library is compiled on first use into the kinematics cache (``$PRPS_CACHE_DIR``, default
``~/.cache/prps``), keyed by the hash of its source: :func:`build_library` returns None when there
is no C compiler and raises :class:`prps.mechanics.kinematics.CompileError` with the compiler's output when
compilation fails. With Python's headers it is a CPython extension type (a call costs ~0.1 us);
without, the same code through ctypes (~2 us).
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import importlib.util
import os
import sys
import sysconfig
import weakref
from importlib import resources
from pathlib import Path

import numpy as np

from prps.mechanics import kinematics, parameters
from prps.mechanics.kinematics import CompileError
from prps_generated import layout
from prps_generated import params as table

__all__ = ["FastRhs", "NoCompilerError", "bind", "build_library", "fast_rhs", "source",
           "CompileError", "mode_args", "lanes", "DIAGNOSTICS", "singular_text"]

N_X = 2 * len(layout.Q_NAMES)
_F8 = np.dtype(float)
#: states per vector in the batch path (2: SSE2, every x86-64; the vector code's results equal
#: the one-state code's bit for bit)
VECTOR_WIDTH = 2
_OFFSET_MACROS = {"C_NB": "C_NB", "points": "POINTS", "omega": "OMEGA", "Omega": "OMEGA_P",
                  "alpha_r": "ALPHA_R", "v": "V", "V": "V_P", "a_r": "A_R", "qdot": "QDOT"}
_FLAGS = ["-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno", "-D_POSIX_C_SOURCE=200809L",
          "-pthread"]
_STATUS_TEXT = {1: "singular generalized mass matrix (Eq. 3)"}
_KINDS = {"flight": 0, "bagged": 1, "snatch": 2}
_REPS = {"flight": 0, "deploy": 1, "given": 2}


class NoCompilerError(RuntimeError):
    """No C compiler was found (set CC): use ``Model.rhs`` (NumPy) instead."""


def source() -> str:
    """The C translation unit: vector type, kernel output offsets, the generated files, the
    driver."""
    prelude = ["/* prps.mechanics.fastrhs: the vector type of the batch path (GCC and Clang), PRPS_W states",
               "   per vector; -DPRPS_W=1 turns it off */", "#ifndef PRPS_W",
               f"#define PRPS_W {VECTOR_WIDTH}", "#endif", "#if PRPS_W > 1 && defined(__GNUC__)",
               "typedef double prps_vd __attribute__((vector_size(8 * PRPS_W)));",
               "#define PRPS_VD prps_vd", "#endif",
               "/* prps.mechanics.fastrhs: offsets of the generated kernel's packed output (layout.py) */"]
    for name, macro in _OFFSET_MACROS.items():
        prelude.append(f"#define PRPS_OFF_{macro} {layout.OUTPUT_LAYOUT[name][0]}")
    gen = resources.files("prps_generated")
    parts = [gen.joinpath(f).read_text() for f in ("params.h", "kinematics.c", "kane.c", "models.c")]
    rhs = resources.files("prps").joinpath("csrc", "prps_rhs.c").read_text()
    return "\n".join(prelude) + "\n" + "\n".join(parts) + "\n#line 1 \"prps_rhs.c\"\n" + rhs


def build_library(src: str | None = None) -> Path | None:
    """Compile the C right-hand side into the cache (once) and return the library's path.

    Returns None when there is no C compiler; raises :class:`CompileError` (the compiler's
    output, verbatim) when compilation fails.
    """
    return kinematics.compile_cached(source() if src is None else src, "prps_rhs", _FLAGS)


_lib: ctypes.CDLL | None = None
_ext = None  # the compiled extension module, once loaded


def _python_includes() -> list[str] | None:
    """-I flags for Python.h and NumPy's headers, or None where either is missing."""
    py = sysconfig.get_paths().get("include") or ""
    if not (Path(py) / "Python.h").exists():
        return None
    return ["-I" + py, "-I" + np.get_include()]


def extension_source(src: str | None = None) -> str:
    """The extension's translation unit: Python.h and NumPy first, :func:`source`, the module."""
    head = [f"/* prps.mechanics.fastrhs extension for Python {sys.version.split()[0]}, "
            f"NumPy {np.__version__} */",
            "#define PY_SSIZE_T_CLEAN", "#include <Python.h>",
            "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION", "#include <numpy/arrayobject.h>",
            "#define PRPS_PYTHON 1"]
    mod = resources.files("prps").joinpath("csrc", "prps_rhs_module.c").read_text()
    return ("\n".join(head) + "\n" + (source() if src is None else src)
            + "\n#line 1 \"prps_rhs_module.c\"\n" + mod)


def _abi() -> tuple[str, int, int]:
    return (table.TABLE_SHA256, table.N_PARAMS, len(table.FLAGS))


def _load_ext():
    """The extension module ``_prps_rhs``, or None where Python's or NumPy's headers are missing
    (the ctypes library is used then). Raises NoCompilerError / CompileError as _load does."""
    global _ext
    if _ext is not None:
        return _ext
    inc = _python_includes()
    if inc is None:
        return None
    path = kinematics.compile_cached(extension_source(), "prps_rhs_ext", _FLAGS + inc)
    if path is None:
        raise NoCompilerError("prps.mechanics.fastrhs: no C compiler found (set CC); use Model.rhs")
    loader = importlib.machinery.ExtensionFileLoader("_prps_rhs", str(path))
    spec = importlib.util.spec_from_file_location("_prps_rhs", str(path), loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    if mod.abi() != _abi():
        raise RuntimeError(f"{path}: parameter table differs from prps_generated (stale library?)")
    _ext = mod
    return mod


def bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    """Declare the C entry points of a compiled :func:`source` to ctypes, after checking its
    parameter table's hash; returns ``lib``."""
    lib.prps_rhs_table.restype = ctypes.c_char_p
    got = (lib.prps_rhs_table().decode(), lib.prps_rhs_nparams(), lib.prps_rhs_nflags())
    if got != _abi():
        raise RuntimeError(f"{lib._name}: parameter table differs from prps_generated (stale "
                           "library?)")
    vp = ctypes.c_void_p
    lib.prps_rhs_new.argtypes = [vp, vp, vp, vp]
    lib.prps_rhs_new.restype = vp
    lib.prps_rhs_free.argtypes = [vp]
    lib.prps_rhs_free.restype = None
    lib.prps_rhs_eval.argtypes = [vp, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_double,
                                  ctypes.c_long, ctypes.c_double, vp, vp, vp, ctypes.c_int]
    lib.prps_rhs_eval.restype = ctypes.c_long
    return lib


def _load() -> ctypes.CDLL:
    global _lib
    if _lib is not None:
        return _lib
    path = build_library()
    if path is None:
        raise NoCompilerError("prps.mechanics.fastrhs: no C compiler found (set CC); use Model.rhs")
    _lib = bind(ctypes.CDLL(str(path)))
    return _lib


def _default_threads() -> int:
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def mode_args(model, mode) -> tuple[int, int, int, float]:
    """(kind, rep, chart index, t_stretch) of a :class:`prps.mechanics.mode.Mode` for the C driver."""
    chart = kinematics.CHART_COMBINATIONS.index(tuple(mode.charts))
    return (_KINDS[model.kind(mode)], _REPS[model._rep(mode)], chart, float(mode.t_stretch))


class _CtypesRhs:
    """The extension's ``Rhs`` through ctypes, where Python's headers are missing (same calling
    convention: ``(t, x)``; other inputs go to ``fallback(t, x)``, failures to ``failed``)."""

    def __init__(self, P, F, atm, wind, threads, fallback, failed, kind, rep, chart, t_s) -> None:
        lib = _load()
        self._arrays = (P, F, atm, wind)
        ctx = lib.prps_rhs_new(P.ctypes.data, F.ctypes.data, atm.ctypes.data, wind.ctypes.data)
        if not ctx:
            raise MemoryError("prps_rhs_new")
        self._ctx = ctx
        self._finalizer = weakref.finalize(self, lib.prps_rhs_free, ctx)
        self._eval = lib.prps_rhs_eval
        self._mode = (kind, rep, chart, t_s)
        self.threads, self._fallback, self._failed = threads, fallback, failed

    def __call__(self, t, x):
        if not (type(x) is np.ndarray and x.dtype is _F8 and x.ndim >= 1
                and x.shape[-1] == N_X and x.flags.c_contiguous):
            return self._fallback(t, x)
        if isinstance(t, (str, bytes)):  # float() would parse it; the extension refuses it
            raise TypeError(f"t must be a real number, not {type(t).__name__}")
        t = float(t)
        n = x.size // N_X
        out = np.empty(x.shape)
        if n == 0:
            return out
        status = np.empty(n, dtype=np.intc)
        if self._eval(self._ctx, *self._mode, n, t, x.ctypes.data, out.ctypes.data,
                      status.ctypes.data, self.threads):
            self._failed(status)
        return out


class FastRhs:
    """``Model.rhs`` in C: ``FastRhs(model)(t, x, mode)`` for x of shape (24,) or (..., 24).

    Parameters
    ----------
    model : the :class:`prps.Model` whose right-hand side to evaluate (read once, here).
    threads : threads that share a large batch (default: the CPUs available, at most 8);
        a batch gets one thread per 128 states at most (smaller ones run on the caller's).
    singular : "raise" (default, as ``Model.rhs``): a singular state raises
        :class:`numpy.linalg.LinAlgError`; "nan": its row of the result is NaN and the others
        are returned (for batches of independent trajectories, ``integrate.rk4_many``).
    bridge : "extension" (default where Python's headers are found) or "ctypes".

    Raises
    ------
    NoCompilerError : no C compiler (use ``model.rhs``).
    CompileError : the compiler failed (its output).
    NotImplementedError : an atmosphere model the C code does not know.

    Notes
    -----
    :meth:`bound` is the compiled callable ``f(t, x)`` of one mode, what the integrators step.
    A state whose Eq. 3 is exactly singular makes the call raise
    :class:`numpy.linalg.LinAlgError`, as ``Model.rhs`` does (or gives NaN, see ``singular``);
    ``last_status`` then holds the per-state codes (0 ok, 1 mass matrix). Non-finite states give
    NaN, not errors. Complex states (complex-step derivatives) take the model's NumPy path.
    """

    def __init__(self, model, threads: int | None = None, singular: str = "raise",
                 bridge: str | None = None) -> None:
        if singular not in ("raise", "nan"):
            raise ValueError(f"singular must be 'raise' or 'nan', got {singular!r}")
        if bridge not in (None, "extension", "ctypes"):
            raise ValueError(f"bridge must be 'extension' or 'ctypes', got {bridge!r}")
        self._raise_singular = singular == "raise"
        self._model = weakref.ref(model)
        ext = None if bridge == "ctypes" else _load_ext()
        if bridge == "extension" and ext is None:
            raise NoCompilerError("prps.mechanics.fastrhs: Python's headers are missing (no extension)")
        self._kind = ext.Rhs if ext is not None else _CtypesRhs
        P, F = parameters.pack(model)
        F = np.ascontiguousarray(F.astype(np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}")))
        self._arrays = (np.ascontiguousarray(P), F, parameters.atmosphere_table(model),
                        parameters.wind_table(model))
        self._threads = _default_threads() if threads is None else max(1, int(threads))
        self.last_status = np.zeros(0, dtype=np.intc)
        self._bound: dict = {}
        self.bound(model.initial_mode())  # compile and check now, not at the first step

    @property
    def threads(self) -> int:
        """Threads that share a large batch."""
        return self._threads

    @threads.setter
    def threads(self, n: int) -> None:
        self._threads = max(1, int(n))
        for f in self._bound.values():
            f.threads = self._threads

    def bound(self, mode):
        """The compiled ``f(t, x)`` in ``mode`` (one per mode, kept)."""
        f = self._bound.get(mode)
        if f is None:
            model = self._model()
            args = mode_args(model, mode)
            f = self._kind(*self._arrays, self._threads,
                           lambda t, x, mode=mode: self._convert(t, x, mode), self._failed, *args)
            self._bound[mode] = f
        return f

    def __call__(self, t: float, x, mode=None) -> np.ndarray:
        """dx/dt = [q_dot, u_dot] at time t (one value for the batch), shaped like x."""
        model = self._model()
        return self.bound(model.initial_mode() if mode is None else mode)(t, x)

    def _convert(self, t, x, mode) -> np.ndarray:
        """What the compiled call does not take itself: other dtypes, views, lists, complex."""
        if np.iscomplexobj(x):
            return self._model()._rhs_numpy(t, x, mode)
        x = np.ascontiguousarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != N_X:
            raise ValueError(f"x must have shape (..., {N_X}), got {x.shape}")
        return self.bound(mode)(t, x)

    def _failed(self, status: np.ndarray) -> None:
        self.last_status = status
        if not self._raise_singular:
            return
        raise np.linalg.LinAlgError(singular_text(status))


def singular_text(status: np.ndarray) -> str:
    """The error of an evaluation whose per-state codes are ``status`` (some non-zero)."""
    bad = np.flatnonzero(status)
    code = int(status[bad[0]])
    return (f"Singular matrix: {_STATUS_TEXT.get(code, code)} at {bad.size} of {status.size} "
            f"state(s), first at index {bad[0]}")


#: what :func:`lanes` writes per state into ``dg``: the loads kernel's diagnostics (prps_rhs.c's
#: PRPS_NDIAG, in the order of codegen.models' loads outputs)
DIAGNOSTICS = ("tension", "alpha_pay", "q_pay", "alpha_par", "q_par", "wake", "aero_pay",
               "aero_par")


def has_lanes() -> bool:
    """Whether :func:`lanes` can be had here (a C compiler and Python's headers)."""
    try:
        return _load_ext() is not None
    except NoCompilerError:
        return False


def lanes():
    """The extension's ``lanes(rhs, m, t, h, t1, x, k, x1, k1, dg, pre, post, threads)``, for a
    study's lanes (:mod:`prps.integration.lanes`): lane i of n in the context and mode of the
    compiled callable ``rhs[i]`` (:meth:`FastRhs.bound`, a list).

    With ``h``: ``m[i]`` (int64, n) classical RK4 steps of lane i, from ``(t[i], x[i])`` with
    ``k[i] = f(t, x)``, step s by ``h[s, i]`` to ``t1[s, i]`` ((steps, n); the operations of
    :func:`prps.integration.integrate.rk4_step`, in its order), into ``x1[s, i]``,
    ``k1[s, i] = f(t1, x1)`` (steps, n, 24), ``dg[s, i]`` (steps, n, len(DIAGNOSTICS)): the loads
    diagnostics of (t1, x1); ``pre[s, i]`` (int32): a singular matrix in a stage (k2, k3, k4),
    ``post``: in k1; step s + 1 starts from step s's (t1, x1, k1). With ``m``, ``t``, ``h``,
    ``k``, ``pre`` None: ``k1 = f(t1, x1)`` only ((n,), (n, 24); ``dg`` may be None). Every
    lane's numbers are bit for bit the one-state call's. Raises NoCompilerError where there is
    no extension."""
    ext = _load_ext()
    if ext is None:
        raise NoCompilerError("prps.mechanics.fastrhs: the batched engine needs the CPython "
                              "extension (Python's headers)")
    return ext.lanes


def fast_rhs(model, threads: int | None = None, singular: str = "raise") -> FastRhs | None:
    """A :class:`FastRhs` for ``model``, or None where it cannot be had (no compiler, or a
    model the C code does not support); compiler errors propagate."""
    try:
        return FastRhs(model, threads, singular)
    except (NoCompilerError, NotImplementedError):
        return None

