"""The "usual" SymPy way: lambdify M(q) and f(q, u), solve numerically.

``sympy.lambdify(..., cse=True)`` of ``KanesMethod.mass_matrix`` and
``KanesMethod.forcing`` (never solved symbolically), then
``numpy.linalg.solve`` at every call.
"""
from __future__ import annotations

import functools
import time

import numpy as np
import sympy as sm

from .model import PARAM_NAMES, build_kane

__all__ = ["make_usual", "make_usual_terms", "lambdify_seconds", "PARAM_NAMES"]

_TIMES: dict[str, float] = {}


@functools.cache
def _lambdified():
    m = build_kane()
    args = (m.q, m.u, m.params)
    t0 = time.perf_counter()
    mm = sm.lambdify(args, m.mass_matrix, modules="numpy", cse=True)
    ff = sm.lambdify(args, m.forcing, modules="numpy", cse=True)
    qd = sm.lambdify(args, m.qdot, modules="numpy", cse=True)
    _TIMES["lambdify"] = time.perf_counter() - t0
    return mm, ff, qd


def lambdify_seconds() -> float:
    """Wall time the three lambdify calls took (after ``make_usual``)."""
    _lambdified()
    return _TIMES["lambdify"]


def make_usual_terms():
    """Return ``(eval_M, eval_f, eval_qdot)``, each ``fn(q, u, params)``.

    ``eval_M`` gives the 12 x 12 mass matrix, ``eval_f`` the forcing vector and
    ``eval_qdot`` the kinematic differential equations (both shape (12,)).
    """
    mm, ff, qd = _lambdified()

    def eval_M(q, u, params):
        return np.asarray(mm(q, u, params), dtype=float)

    def eval_f(q, u, params):
        return np.asarray(ff(q, u, params), dtype=float).reshape(-1)

    def eval_qdot(q, u, params):
        return np.asarray(qd(q, u, params), dtype=float).reshape(-1)

    return eval_M, eval_f, eval_qdot


def make_usual():
    """Return ``rhs_udot(q, u, params) -> udot`` (numpy arrays, shape (12,)).

    ``params`` is ordered as ``PARAM_NAMES``; q and u as ``model.Q_NAMES`` and
    ``model.U_NAMES``.
    """
    mm, ff, _ = _lambdified()
    solve = np.linalg.solve

    def rhs_udot(q, u, params):
        return solve(mm(q, u, params), ff(q, u, params)).reshape(-1)

    return rhs_udot
