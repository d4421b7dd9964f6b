"""Charts of each joint: the Euler sequences of :mod:`codegen.system` and the exact maps between
them (docs/derivation.md, "Charts").

For each body and each of its charts (Euler sequences) SymPy gives

* the joint DCM ``child_C_parent`` of the angles (:func:`codegen.derive.sequence_dcm`);
* Gamma, the joint's relative angular velocity in the child frame per angle rate
  (:func:`codegen.derive.gamma_matrix`);
* the inverse: the angles as functions of the DCM's entries. It is found, not typed: an entry
  equal to +-sin(middle angle) gives that angle by asin (the chart is regular, |middle| < 90 deg),
  and two entries of its row (column) equal to +-cos(middle) sin/cos of the first (last) angle
  give it by atan2. For a two-angle (universal) joint only the child's x axis is a physical
  direction (its twist about that axis is not: the riser has no axial inertia), so its angles
  come from the DCM's first row, the x axis in parent components.

The runtime switches a joint to its other chart when the middle angle passes +-60 deg, with
the maps of the coordinates (these inverses) and of the speeds (Gamma); :mod:`codegen.emit`
prints them for NumPy (``prps_generated/charts_numpy.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from codegen.derive import gamma_matrix, sequence_dcm
from codegen.system import PRPS, System


@dataclass(frozen=True)
class Chart:
    """One Euler sequence of one joint, with its DCM, Gamma and inverse over named symbols."""

    body: str
    index: int
    sequence: str
    angles: tuple[sp.Symbol, ...]  # a0, a1[, a2]
    dcm: sp.Matrix  # child_C_parent(angles)
    gamma: sp.Matrix  # omega(child/parent) in child = gamma * angle rates
    entries: sp.Matrix  # 3x3 symbols C_ij standing for child_C_parent
    inverse: tuple[sp.Expr, ...]  # the angles over ``entries`` (first row only for 2 angles)


def _sign_of(expr: sp.Expr, target: sp.Expr) -> int:
    """+1 or -1 if ``expr`` equals +-``target`` identically, else 0. The entries of an Euler DCM
    and the targets are sums of products of sines and cosines of distinct angles, so they are
    equal identically exactly when their expanded difference is zero."""
    for s in (1, -1):
        if sp.expand(expr - s * target) == 0:
            return s
    return 0


def _inverse(seq: str, a: tuple[sp.Symbol, ...], C: sp.Matrix, E: sp.Matrix) -> tuple[sp.Expr, ...]:
    """Angles of ``seq`` from the entries ``E`` of C = child_C_parent (see the module doc)."""
    mid = a[1]
    rows = [0] if len(a) == 2 else [0, 1, 2]
    for i in rows:
        for j in range(3):
            s = _sign_of(C[i, j], sp.sin(mid))
            if not s:
                continue
            b = sp.asin(s * E[i, j])
            found = {}
            # the first angle from the row's other entries (and for 3 angles also the column's)
            lines = [("row", [(i, k) for k in range(3) if k != j])]
            if len(a) == 3:
                lines.append(("col", [(k, j) for k in range(3) if k != i]))
            for _, cells in lines:
                for target in (a[0], a[-1]) if len(a) == 3 else (a[0],):
                    sn = cs = None
                    for cell in cells:
                        s_sin = _sign_of(C[cell], sp.cos(mid) * sp.sin(target))
                        s_cos = _sign_of(C[cell], sp.cos(mid) * sp.cos(target))
                        if s_sin:
                            sn = s_sin * E[cell]
                        if s_cos:
                            cs = s_cos * E[cell]
                    if sn is not None and cs is not None:
                        found[target] = sp.atan2(sn, cs)
            if all(t in found for t in ((a[0], a[-1]) if len(a) == 3 else (a[0],))):
                if len(a) == 2:
                    return (found[a[0]], b)
                return (found[a[0]], b, found[a[-1]])
    raise ValueError(f"no inverse found for the Euler sequence {seq!r}")


def chart(system: System, body: str, index: int) -> Chart:
    """The chart ``index`` of ``body``: DCM, Gamma and the inverse map."""
    b = next(bb for bb in system.bodies if bb.name == body)
    seq = b.charts[index]
    a = tuple(sp.Symbol(f"a{k}", real=True) for k in range(len(seq)))
    C = sequence_dcm(seq, list(a))
    E = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"C{i}{j}", real=True))
    return Chart(body, index, seq, a, C, gamma_matrix(seq, list(a)), E, _inverse(seq, a, C, E))


def all_charts(system: System = PRPS) -> tuple[Chart, ...]:
    """Every chart of every body, in body order."""
    return tuple(chart(system, b.name, k) for b in system.bodies for k in range(len(b.charts)))
