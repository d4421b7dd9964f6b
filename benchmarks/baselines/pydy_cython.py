"""The same KanesMethod system through PyDy's Cython code generator.

``pydy.codegen.ode_function_generators.generate_ode_function(...,
generator='cython')`` in PyDy's "min mass matrix" form (the one
``pydy.system.System`` uses): generated C evaluates M(q), f(q, u) and the
kinematic differential equations; PyDy then calls ``numpy.linalg.solve``.

Needs ``pydy`` and ``Cython`` (and a C compiler plus the Python headers).  If
the Cython/C build fails, PyDy itself only says "Failed to compile and import
Cython module."; :func:`make_pydy` re-raises instead the build's own output
(compiler messages) verbatim, as a :class:`CythonBuildError` whose message is
exactly that output.
"""
from __future__ import annotations

import functools
import subprocess
import time

import numpy as np

from .model import PARAM_NAMES, build_kane

__all__ = ["make_pydy", "build_seconds", "CythonBuildError", "PARAM_NAMES"]

_TIMES: dict[str, float] = {}


class CythonBuildError(RuntimeError):
    """The Cython/C build of PyDy's generated code failed.

    ``str(err)`` is the build output (setup.py build_ext, compiler stderr
    included) exactly as printed; ``err.returncode`` and ``err.cmd`` are those
    of the failed build command.
    """

    def __init__(self, output: str, returncode=None, cmd=None):
        super().__init__(output)
        self.output = output
        self.returncode = returncode
        self.cmd = cmd


def _find_called_process_error(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, subprocess.CalledProcessError):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


@functools.cache
def _generated_rhs():
    from pydy.codegen.ode_function_generators import generate_ode_function

    m = build_kane()
    t0 = time.perf_counter()
    try:
        rhs = generate_ode_function(
            m.forcing, m.q, m.u, m.params,
            mass_matrix=m.mass_matrix,
            coordinate_derivatives=m.qdot,
            generator="cython",
            linear_sys_solver="numpy",
            constants_arg_type="array",
        )
    except Exception as exc:  # PyDy hides the compiler output; surface it.
        cpe = _find_called_process_error(exc)
        if cpe is None:
            raise
        out = cpe.output
        if isinstance(out, bytes):
            out = out.decode(errors="replace")
        raise CythonBuildError(out, cpe.returncode, cpe.cmd) from exc
    _TIMES["build"] = time.perf_counter() - t0
    return rhs


def build_seconds() -> float:
    """Wall time of code generation + Cython/C compilation (after make_pydy)."""
    _generated_rhs()
    return _TIMES["build"]


def make_pydy():
    """Return ``rhs_udot(q, u, params) -> udot`` (numpy arrays, shape (12,)).

    Same signature and orders (``PARAM_NAMES``, ``model.Q_NAMES``,
    ``model.U_NAMES``) as :func:`benchmarks.baselines.usual.make_usual`.
    The first call in a process generates and compiles the C extension.
    """
    rhs = _generated_rhs()
    nq = 12
    x = np.empty(2 * nq)

    def rhs_udot(q, u, params):
        x[:nq] = q
        x[nq:] = u
        # PyDy's min-mass-matrix rhs returns one preallocated buffer that it
        # overwrites on every call: copy the udot part out.
        return rhs(x, 0.0, np.ascontiguousarray(params, dtype=float))[nq:].copy()

    return rhs_udot
