"""The whole right-hand side ``dx/dt = f(t, x)`` in C, for one state or a batch in one call.

:class:`FastRhs` packs a :class:`prps.Model`'s numbers once (parameters, atmosphere and wind
tables, aerodynamic polynomials after the parity mask, the phase schedule) and evaluates
``csrc/prps_rhs.c``, a port of :meth:`prps.Model.rhs` (mass properties with their rates,
the generated kinematics kernel, loads, the J2 joint springs, Eq. 3 and its LU solve) that
loops over the batch in C. It agrees with ``Model.rhs`` to rounding (``tests/test_fastrhs.py``).

The library is compiled on first use into the kinematics cache (``$PRPS_CACHE_DIR``, default
``~/.cache/prps``), keyed by the hash of its source (the generated ``kinematics.c`` included):
:func:`build_library` returns None when there is no C compiler and raises
:class:`prps.kinematics.CompileError` with the compiler's output when compilation fails.

The model is read once, at construction: a FastRhs does not follow later changes to it.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
import importlib.util
import math
import os
import sys
import sysconfig
import weakref
from importlib import resources
from pathlib import Path

import numpy as np

from prps import kinematics
from prps.atmosphere import ConstantAtmosphere, GridAtmosphere, TableAtmosphere
from prps.kinematics import CompileError
from prps_generated import layout

__all__ = ["FastRhs", "NoCompilerError", "bind", "build_library", "fast_rhs", "source",
           "CompileError"]

N_X = 2 * len(layout.Q_NAMES)
_F8 = np.dtype(float)

#: Layout of the packed double parameters: (name, size), in the order of enum P_* in the C file.
P_LAYOUT = (
    ("g", 1), ("m1", 1), ("I1", 9), ("r_J1_O1", 3), ("m2", 1), ("L0", 1), ("K", 1), ("zeta", 1),
    ("canopy_mass", 1), ("lines_mass", 1), ("line_length", 1), ("L1", 1), ("R0", 1),
    ("canopy_radius", 1), ("canopy_height", 1), ("alpha_0", 1), ("included", 1),
    ("apparent", 1), ("density_height", 1), ("rho_frozen", 1),
    ("parachute", 27),  # the constant ParachuteMass: 9 jets (v, d, dd) in field order
    ("payload_cp", 1), ("payload_area", 1), ("payload_length", 1),
    ("parachute_cp", 1), ("parachute_area", 1), ("parachute_length", 1),
    ("wake_a", 1), ("wake_k", 1), ("wake_m", 1), ("wake_n", 1), ("forebody_diameter", 1),
    ("twist_k", 1), ("twist_c", 1),
    ("t_stretch", 1), ("t_inflation", 1), ("t_reef_cut_delay", 1), ("t_disreef", 1),
    ("reefed_area", 1), ("packed_size", 1), ("exponent", 1), ("alignment_frequency", 1),
    ("alignment_damping_ratio", 1),
    ("wind_cos", 1), ("wind_sin", 1),
    ("rho_constant", 1), ("atm_H0", 1), ("atm_inv_dH", 1), ("atm_radius", 1),
    ("atm_gravity_ratio", 1), ("atm_kr", 1),
)
#: Integer flags, in the order of enum F_* (the last: 6 (offset, length) polynomial slices).
F_LAYOUT = ("tension_only", "variable_parachute", "rho_varies", "schedule", "payload_aero",
            "parachute_aero", "wake", "atm_kind", "atm_n", "wind_n", "poly")
_N_POLY = 12
#: (ABI version, packed doubles, packed flags): what a compiled library must report
_ABI = (1, sum(size for _, size in P_LAYOUT), len(F_LAYOUT) - 1 + _N_POLY)
#: states per vector in the batch path (2: SSE2, every x86-64; the vector code's results equal
#: the one-state code's bit for bit)
VECTOR_WIDTH = 2
_ATM_CONSTANT, _ATM_GRID, _ATM_TABLE = 0, 1, 2
_PM_FIELDS = ("inertial_mass", "material_mass", "included_mass", "apparent_mass", "L_cm",
              "material_cg", "Ixx", "Iyy", "Izz")
# the kernel outputs as named in prps_rhs.c (omega/Omega and v/V differ only in case)
_OFFSET_MACROS = {"C_NB": "C_NB", "points": "POINTS", "omega": "OMEGA", "Omega": "OMEGA_P",
                  "alpha_r": "ALPHA_R", "v": "V", "V": "V_P", "a_r": "A_R", "qdot": "QDOT"}
_EXPECTED_SHAPES = {"C_NB": (9, 3), "points": (15, 1), "omega": (9, 1), "Omega": (9, 12),
                    "alpha_r": (9, 1), "v": (9, 1), "V": (9, 12), "a_r": (9, 1), "qdot": (12, 1)}
_FLAGS = ["-O3", "-fPIC", "-shared", "-std=c99", "-fno-math-errno", "-D_POSIX_C_SOURCE=200809L",
          "-pthread"]
_STATUS_TEXT = {1: "singular generalized mass matrix (Eq. 3)",
                2: "singular Gamma_3 (the parachute's joint angles, phi_par = +-90 deg)"}


class NoCompilerError(RuntimeError):
    """No C compiler was found (set CC): use ``Model.rhs`` (NumPy) instead."""


def _check_layout() -> None:
    if (layout.Q_NAMES[8], layout.Q_NAMES[11], len(layout.Q_NAMES), len(layout.P_NAMES),
            layout.BODIES, layout.POINTS) != ("x0", "L_riser", 12, 7, ("B1", "B2", "B3"),
                                              ("O1", "J1", "O2", "J2", "O3")):
        raise NotImplementedError("prps_generated layout changed: update prps/csrc/prps_rhs.c")
    for name, (rows, cols) in _EXPECTED_SHAPES.items():
        if tuple(layout.OUTPUT_LAYOUT[name][1:]) != (rows, cols):
            raise NotImplementedError(f"prps_generated output {name} changed shape: update "
                                      "prps/csrc/prps_rhs.c")


def source() -> str:
    """The C translation unit: kernel output offsets, the generated kernel, prps_rhs.c."""
    _check_layout()
    prelude = ["/* prps.fastrhs: the vector type of the batch path (GCC and Clang), PRPS_W states",
               "   per vector; -DPRPS_W=1 turns it off */", "#ifndef PRPS_W",
               f"#define PRPS_W {VECTOR_WIDTH}", "#endif", "#if PRPS_W > 1 && defined(__GNUC__)",
               "typedef double prps_vd __attribute__((vector_size(8 * PRPS_W)));",
               "#define PRPS_VD prps_vd", "#endif",
               "/* prps.fastrhs: offsets of the generated kernel's packed output (layout.py) */"]
    for name, macro in _OFFSET_MACROS.items():
        prelude.append(f"#define PRPS_OFF_{macro} {layout.OUTPUT_LAYOUT[name][0]}")
    gen = resources.files("prps_generated")
    kin = gen.joinpath("kinematics.c").read_text() + "\n" + gen.joinpath("kane.c").read_text()
    rhs = resources.files("prps").joinpath("csrc", "prps_rhs.c").read_text()
    return "\n".join(prelude) + "\n" + kin + "\n#line 1 \"prps_rhs.c\"\n" + rhs


def build_library(src: str | None = None) -> Path | None:
    """Compile the C right-hand side into the cache (once) and return the library's path.

    Returns None when there is no C compiler; raises :class:`CompileError` (the compiler's
    output, verbatim) when compilation fails.
    """
    return kinematics.compile_cached(source() if src is None else src, "prps_rhs", _FLAGS)


_lib: ctypes.CDLL | None = None
_ext = None  # the compiled extension module, once loaded
_NO_EXT = False  # True: use the ctypes library even where the extension can be built (tests)


def _python_includes() -> list[str] | None:
    """-I flags for Python.h and NumPy's headers, or None where either is missing."""
    py = sysconfig.get_paths().get("include") or ""
    if not (Path(py) / "Python.h").exists():
        return None
    return ["-I" + py, "-I" + np.get_include()]


def extension_source(src: str | None = None) -> str:
    """The extension's translation unit: Python.h and NumPy first, :func:`source`, the module."""
    head = [f"/* prps.fastrhs extension for Python {sys.version.split()[0]}, "
            f"NumPy {np.__version__} */",
            "#define PY_SSIZE_T_CLEAN", "#include <Python.h>",
            "#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION", "#include <numpy/arrayobject.h>",
            "#define PRPS_PYTHON 1"]
    mod = resources.files("prps").joinpath("csrc", "prps_rhs_module.c").read_text()
    return ("\n".join(head) + "\n" + (source() if src is None else src)
            + "\n#line 1 \"prps_rhs_module.c\"\n" + mod)


def _load_ext():
    """The extension module ``_prps_rhs``, or None where Python's or NumPy's headers are missing
    (the ctypes library is used then). Raises NoCompilerError / CompileError as _load does."""
    global _ext
    if _NO_EXT:
        return None
    if _ext is not None:
        return _ext
    inc = _python_includes()
    if inc is None:
        return None
    path = kinematics.compile_cached(extension_source(), "prps_rhs_ext", _FLAGS + inc)
    if path is None:
        raise NoCompilerError("prps.fastrhs: no C compiler found (set CC); use Model.rhs")
    loader = importlib.machinery.ExtensionFileLoader("_prps_rhs", str(path))
    spec = importlib.util.spec_from_file_location("_prps_rhs", str(path), loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    if mod.abi() != _ABI:
        raise RuntimeError(f"{path}: parameter layout differs from prps.fastrhs (stale library?)")
    _ext = mod
    return mod


def bind(lib: ctypes.CDLL) -> ctypes.CDLL:
    """Declare the C entry points of a compiled prps_rhs.c (any build of :func:`source`) to
    ctypes, after checking its parameter layout; returns ``lib``."""
    if (lib.prps_rhs_abi(), lib.prps_rhs_nparams(), lib.prps_rhs_nflags()) != _ABI:
        raise RuntimeError(f"{lib._name}: parameter layout differs from prps.fastrhs (stale "
                           "library?)")
    vp = ctypes.c_void_p
    lib.prps_rhs_new.argtypes = [vp, vp, vp, vp, vp]
    lib.prps_rhs_new.restype = vp
    lib.prps_rhs_free.argtypes = [vp]
    lib.prps_rhs_free.restype = None
    lib.prps_rhs_eval.argtypes = [vp, ctypes.c_long, ctypes.c_double, vp, vp, vp, ctypes.c_int]
    lib.prps_rhs_eval.restype = ctypes.c_long
    return lib


def _load() -> ctypes.CDLL:
    global _lib
    if _lib is not None:
        return _lib
    path = build_library()
    if path is None:
        raise NoCompilerError("prps.fastrhs: no C compiler found (set CC); use Model.rhs")
    _lib = bind(ctypes.CDLL(str(path)))
    return _lib


def _default_threads() -> int:
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    return max(1, min(n, 8))


def _f64(a) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=float).ravel())


class _CtypesRhs:
    """The extension's ``Rhs`` through ctypes, where Python's headers are missing (same calling
    convention: ``(t, x)``; other inputs go to ``fallback(t, x)``, failures to ``failed``)."""

    def __init__(self, P, F, atm, wind, aero, threads, fallback, failed) -> None:
        lib = _load()
        self._arrays = (P, F, atm, wind, aero)
        ctx = lib.prps_rhs_new(P.ctypes.data, F.ctypes.data, atm.ctypes.data, wind.ctypes.data,
                               aero.ctypes.data)
        if not ctx:
            raise MemoryError("prps_rhs_new")
        self._ctx = ctx
        self._finalizer = weakref.finalize(self, lib.prps_rhs_free, ctx)
        self._eval = lib.prps_rhs_eval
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
        if self._eval(self._ctx, n, t, x.ctypes.data, out.ctypes.data,
                      status.ctypes.data, self.threads):
            self._failed(status)
        return out


class FastRhs:
    """``Model.rhs`` in C: ``FastRhs(model)(t, x)`` for x of shape (24,) or (..., 24).

    Parameters
    ----------
    model : the :class:`prps.Model` whose right-hand side to evaluate (read once, here).
    threads : threads that share a large batch (default: the CPUs available, at most 8);
        a batch gets one thread per 128 states at most (smaller ones run on the caller's).
    singular : "raise" (default, as ``Model.rhs``): a singular state raises
        :class:`numpy.linalg.LinAlgError`; "nan": its row of the result is NaN and the others
        are returned (for batches of independent trajectories, ``integrate.rk4_many``).
    complex_rhs : where given, ``complex_rhs(t, x)`` evaluates complex states (``Model`` passes
        its NumPy path, for complex-step derivatives); otherwise they raise TypeError.

    Raises
    ------
    NoCompilerError : no C compiler (use ``model.rhs``).
    CompileError : the compiler failed (its output).
    NotImplementedError : an atmosphere model the C code does not know.

    Notes
    -----
    :attr:`call` is the compiled callable itself, a CPython extension type (about 0.1 us per
    call; through ctypes, about 2 us, where Python's headers are missing). The C code loops
    over the batch, with threads for large ones and the GIL released. A state whose Eq. 3 (or
    Gamma_3, for the joint moments) is exactly singular makes the call raise
    :class:`numpy.linalg.LinAlgError`, as ``Model.rhs`` does (or gives NaN, see ``singular``);
    ``last_status`` then holds the per-state codes (0 ok, 1 mass matrix, 2 Gamma_3).
    Non-finite states give NaN, not errors. Safe to call from several threads.
    """

    def __init__(self, model, threads: int | None = None, singular: str = "raise",
                 complex_rhs=None) -> None:
        if singular not in ("raise", "nan"):
            raise ValueError(f"singular must be 'raise' or 'nan', got {singular!r}")
        self._raise_singular = singular == "raise"
        self._complex_rhs = complex_rhs
        ext = _load_ext()
        arrays = _pack(model)
        n = _default_threads() if threads is None else max(1, int(threads))
        self.last_status = np.zeros(0, dtype=np.intc)
        kind = ext.Rhs if ext is not None else _CtypesRhs
        #: the compiled callable ``call(t, x) -> dx`` (what ``__call__`` forwards to)
        self.call = kind(*arrays, n, self._convert, self._failed)

    @property
    def threads(self) -> int:
        """Threads that share a large batch."""
        return self.call.threads

    @threads.setter
    def threads(self, n: int) -> None:
        self.call.threads = max(1, int(n))

    def __call__(self, t: float, x) -> np.ndarray:
        """dx/dt = [q_dot, u_dot] at time t (one value for the batch), shaped like x."""
        return self.call(t, x)

    def _convert(self, t, x) -> np.ndarray:
        """What the compiled call does not take itself: other dtypes, views, lists, complex."""
        if np.iscomplexobj(x):
            if self._complex_rhs is not None:
                return self._complex_rhs(t, x)
            raise TypeError("FastRhs evaluates real states only (use Model.rhs)")
        x = np.ascontiguousarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != N_X:
            raise ValueError(f"x must have shape (..., {N_X}), got {x.shape}")
        return self.call(t, x)

    def _failed(self, status: np.ndarray) -> None:
        self.last_status = status
        if not self._raise_singular:
            return
        bad = np.flatnonzero(status)
        code = int(status[bad[0]])
        raise np.linalg.LinAlgError(f"Singular matrix: {_STATUS_TEXT.get(code, code)} at "
                                    f"{bad.size} of {status.size} state(s), first at index "
                                    f"{bad[0]}")


def fast_rhs(model, threads: int | None = None, singular: str = "raise",
             complex_rhs=None) -> FastRhs | None:
    """A :class:`FastRhs` for ``model``, or None where it cannot be had (no compiler, or a
    model the C code does not support); compiler errors propagate."""
    try:
        return FastRhs(model, threads, singular, complex_rhs)
    except (NoCompilerError, NotImplementedError):
        return None


# ----- packing -------------------------------------------------------------------------------
def _pack(model) -> tuple[np.ndarray, ...]:
    p, sch, atm, wind = model.params, model.schedule, model.atmosphere, model.wind
    v: dict[str, object] = {
        "g": p.g, "m1": p.m1, "I1": np.asarray(p.I1, dtype=float).reshape(9), "r_J1_O1": p.r_J1_O1,
        "m2": p.m2, "L0": p.L0, "K": p.K, "zeta": p.zeta, "canopy_mass": p.canopy_mass,
        "lines_mass": p.lines_mass, "line_length": p.line_length, "L1": p.L1, "R0": p.R0,
        "canopy_radius": p.canopy_radius, "canopy_height": p.canopy_height,
        "alpha_0": p.alpha_0, "included": 1.0 if p.included else 0.0,
        "apparent": 1.0 if p.apparent else 0.0, "density_height": p.density_height,
        "rho_frozen": model._rho_frozen, "payload_cp": p.payload_cp,
        "parachute_cp": p.parachute_cp, "forebody_diameter": p.forebody_diameter,
        "twist_k": p.twist[0], "twist_c": p.twist[1],
        "t_stretch": sch.t_stretch, "t_inflation": sch.t_inflation,
        "t_reef_cut_delay": sch.t_reef_cut_delay, "t_disreef": sch.t_disreef,
        "reefed_area": sch.reefed_area, "packed_size": sch.packed_size, "exponent": sch.exponent,
        "alignment_frequency": sch.alignment_frequency,
        "alignment_damping_ratio": sch.alignment_damping_ratio,
        "wind_cos": math.cos(wind.azimuth), "wind_sin": math.sin(wind.azimuth),
    }
    pm = model._constant_parachute
    v["parachute"] = ([float(x) for f in _PM_FIELDS for j in (getattr(pm, f),)
                       for x in (j.v, j.d, j.dd)] if pm is not None else [0.0] * 27)
    if p.wake is not None:
        v["wake_a"], v["wake_k"], v["wake_m"], v["wake_n"] = p.wake
    aero: list[float] = []
    poly: list[int] = []
    for key, body in (("payload", p.payload_aero), ("parachute", p.parachute_aero)):
        if body is None:
            poly += [0, 0] * 3
            continue
        v[f"{key}_area"], v[f"{key}_length"] = body.area, body.length
        for c in body.polynomials:
            poly += [len(aero), len(c)]
            aero += [float(x) for x in c]
    if isinstance(atm, GridAtmosphere):
        kind, table = _ATM_GRID, _f64(atm.rho_coef)
        n_atm = atm.rho_coef.shape[0]
        v.update(atm_H0=atm.H0_m, atm_inv_dH=atm._inv_dH, atm_radius=atm.earth_radius_m,
                 atm_gravity_ratio=atm.gravity_ratio, atm_kr=atm._kr)
    elif isinstance(atm, ConstantAtmosphere):
        kind, table, n_atm = _ATM_CONSTANT, np.zeros(1), 0
        v["rho_constant"] = atm.rho
    elif isinstance(atm, TableAtmosphere):
        kind, n_atm = _ATM_TABLE, atm.altitude_m.size
        table = _f64(np.concatenate([atm.altitude_m, atm._lnrho, atm._s_rho]))
    else:
        raise NotImplementedError(f"prps.fastrhs: atmosphere {type(atm).__name__} is not "
                                  "supported in C (use Model.rhs)")
    P = np.zeros(sum(size for _, size in P_LAYOUT))
    i = 0
    for name, size in P_LAYOUT:
        if name in v:
            P[i:i + size] = np.asarray(v.pop(name), dtype=float).ravel()
        i += size
    assert not v, v
    F = np.array([p.tension_only, model._variable_parachute, model._rho_varies, sch.enabled,
                  p.payload_aero is not None, p.parachute_aero is not None, p.wake is not None,
                  kind, n_atm, 0 if wind.calm else len(wind.altitude), *poly], dtype=np.int_)
    if F.dtype.itemsize != ctypes.sizeof(ctypes.c_long):
        F = F.astype(np.dtype(f"i{ctypes.sizeof(ctypes.c_long)}"))
    w = (_f64(np.concatenate([wind.altitude, wind.east, wind.north])) if not wind.calm
         else np.zeros(1))
    return P, np.ascontiguousarray(F), table, w, _f64(aero if aero else [0.0])
