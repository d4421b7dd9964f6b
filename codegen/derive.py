"""Symbolic derivation of the PRPS kinematics for Kane's matrix equation (paper Eq. 3).

From the body chain in :mod:`codegen.system` SymPy builds, by multiplication and
differentiation only (no hand-typed derivative):

* the direction cosine matrices of each joint from its Euler sequence (Section 3.3);
* Gamma (Eq. 6) of each joint, from [omega x] = -C_dot C^T, and the root body's kinematic
  differential equations (Euler-angle rates from body rates);
* the body angular velocities (Eq. 7) and Omega = d omega / d u (Eq. 8);
* the points O1, J1, O2, J2, O3 in N (Eq. 11, as corrected in docs/derivation.md), the CG velocities
  (Eq. 15) and V = d v / d u (Eq. 16, missing from the paper);
* the remainder accelerations alpha_r = d omega/dt|_{u_dot=0} and a_r = d v/dt|_{u_dot=0}
  (Eqs. 9-10, 17-18).

Time derivatives use the transport rule for the root's attitude: the root DCM N_C_B1 enters
as nine symbols c_ij whose rate is N_C_B1 [omega_1 x]. This keeps the payload's Euler-angle
singularity (psi_pay = +-90 deg) out of every quantity except the kinematic differential
equations, where it belongs. The derivation is documented in docs/derivation.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import sympy as sp

from codegen.system import PRPS, System

_AXES = {"X": 0, "Y": 1, "Z": 2}


def frame_rotation(axis: str, angle: sp.Expr) -> sp.Matrix:
    """DCM of a frame turned by ``angle`` about its ``axis``: maps old-frame to new-frame components."""
    c, s = sp.cos(angle), sp.sin(angle)
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    m = sp.eye(3)
    m[j, j], m[j, k], m[k, j], m[k, k] = c, s, -s, c
    return m


def sequence_dcm(sequence: str, angles: list[sp.Symbol]) -> sp.Matrix:
    """child_C_parent for body-fixed rotations about ``sequence`` by ``angles`` (first applied first)."""
    if len(sequence) != len(angles) or any(a not in _AXES for a in sequence):
        raise ValueError(f"bad Euler sequence {sequence!r} for angles {angles}")
    m = sp.eye(3)
    for axis, angle in zip(sequence, angles, strict=True):
        m = frame_rotation(axis, angle) * m
    return m


def vee(skew: sp.Matrix) -> sp.Matrix:
    """Vector of a skew-symmetric matrix: [w x] -> w."""
    return sp.Matrix([skew[2, 1], skew[0, 2], skew[1, 0]])


def skew(w: sp.Matrix) -> sp.Matrix:
    """Cross-product matrix [w x]."""
    return sp.Matrix([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def gamma_matrix(sequence: str, angles: list[sp.Symbol]) -> sp.Matrix:
    """Gamma with omega(child/parent) in child = Gamma * angle rates (Eq. 6): column k is the axis
    of rotation k carried into the child frame by the rotations after it,
    ``C_n ... C_(k+1) e_k``. That is [w x] = -C_dot C^T worked out for a product of elementary
    rotations, term by term (tests/test_codegen.py checks the two agree for every sequence)."""
    cols = []
    for k, axis in enumerate(sequence):
        e = sp.zeros(3, 1)
        e[_AXES[axis]] = 1
        for later, angle in zip(sequence[k + 1:], angles[k + 1:], strict=True):
            e = frame_rotation(later, angle) * e
        cols.append(e)
    return sp.Matrix.hstack(*cols)


@dataclass(frozen=True)
class Derivation:
    """The symbolic kinematics.

    Every output is over ``q``, ``u``, ``params`` and the frame symbols: each body's N_C_Bk enters
    as nine symbols (``frames``), defined in chain order by ``frame_defs`` (the root's from its
    Euler angles, each child's as its parent's times the joint DCM). ``substituted`` expands them.
    """

    system: System
    charts: tuple[int, ...]  # the chart (index into Body.charts) of each body
    q: list[sp.Symbol]
    u: list[sp.Symbol]
    params: list[sp.Symbol]
    frames: dict[str, sp.Matrix]  # body -> N_C_Bk as symbols
    frame_defs: dict[str, sp.Matrix]  # body -> N_C_Bk over the parent's frame symbols and angles
    gammas: dict[str, sp.Matrix]  # Gamma of each joint (root: body rates from Euler-angle rates)
    outputs: dict[str, sp.Matrix]  # name -> matrix (see OUTPUTS)

    def substituted(self, name: str) -> sp.Matrix:
        """Output ``name`` over ``q``, ``u`` and ``params`` only."""
        m = self.outputs[name]
        for b in reversed(self.system.bodies):  # children first: their definitions use the parent
            m = m.xreplace(dict(zip(list(self.frames[b.name]), list(self.frame_defs[b.name]), strict=True)))
        return m


#: kernel outputs: name -> description (shape in the kernel, for a 3-body chain).
OUTPUTS = {
    "C_NB": "DCMs N_C_Bk of each body, rows stacked (3*nb, 3)",
    "points": "joints and mass centres in N in chain order: O1, J1, O2, J2, O3 (3*np,)",
    "omega": "angular velocity of each body in its own frame (Eq. 7) (3*nb,)",
    "Omega": "partial angular velocities (Eq. 8) (3*nb, n)",
    "alpha_r": "remainder angular accelerations in body frames (Eqs. 9-10) (3*nb,)",
    "v": "mass-centre velocities in N (Eq. 15) (3*nb,)",
    "V": "partial velocities (Eq. 16) (3*nb, n)",
    "a_r": "remainder accelerations of the mass centres in N (Eqs. 17-18) (3*nb,)",
    "qdot": "coordinate rates from speeds (kinematic differential equations) (n,)",
}


def _parse(text: str, table: dict[str, sp.Symbol]) -> sp.Expr:
    expr = sp.parse_expr(text, local_dict=dict(table), evaluate=True)
    unknown = expr.free_symbols - set(table.values())
    if unknown:
        raise ValueError(f"{text!r} uses undeclared symbol(s) {sorted(map(str, unknown))}")
    return expr


def sequences(system: System, charts: tuple[int, ...]) -> tuple[str, ...]:
    """The Euler sequence of each body in the chart combination ``charts``."""
    if len(charts) != len(system.bodies):
        raise ValueError(f"charts {charts} must give one chart per body ({len(system.bodies)})")
    out = []
    for b, k in zip(system.bodies, charts, strict=True):
        if not 0 <= k < len(b.charts):
            raise ValueError(f"body {b.name} has {len(b.charts)} chart(s), got chart {k}")
        out.append(b.charts[k])
    return tuple(out)


@cache
def derive(system: System = PRPS, charts: tuple[int, ...] | None = None) -> Derivation:
    """Derive every kernel output for ``system`` in the chart combination ``charts`` (one
    chart index per body; default: the paper's sequences, all 0)."""
    bodies = system.bodies
    charts = tuple(0 for _ in bodies) if charts is None else tuple(charts)
    seqs = sequences(system, charts)
    root = bodies[0]
    if root.parent != "N" or any(b.parent == "N" for b in bodies[1:]):
        raise ValueError("the first body, and only it, must have parent 'N'")
    sym = lambda n: sp.Symbol(n, real=True)  # noqa: E731
    # Eq. 4 order: root rates, joint rates, root velocity, prismatic rates.
    q_names = [a for b in bodies for a in b.angles] + list(system.root_position)
    q_names += [c for c, _ in system.prismatic]
    u_names = [s for b in bodies for s in b.speeds] + list(system.root_velocity)
    u_names += [s for _, s in system.prismatic]
    q = [sym(n) for n in q_names]
    u = [sym(n) for n in u_names]
    params = [sym(n) for n in system.parameters]
    table = {s.name: s for s in q + u + params}

    frames: dict[str, sp.Matrix] = {}  # N_C_Bk as symbols
    frame_defs: dict[str, sp.Matrix] = {}
    gammas: dict[str, sp.Matrix] = {}
    omegas: dict[str, sp.Matrix] = {}  # omega(Bk/N) in Bk
    cg_pos: dict[str, sp.Matrix] = {}
    points: list[sp.Matrix] = []
    for b, seq in zip(bodies, seqs, strict=True):
        if b.parent != "N" and b.parent not in frames:
            raise ValueError(f"body {b.name}: parent {b.parent!r} must come before it")
        angles = [table[a] for a in b.angles]
        k_c_p = sequence_dcm(seq, angles)  # Bk_C_parent (Section 3.3)
        gammas[b.name] = gamma_matrix(seq, angles)  # Eq. 6
        frames[b.name] = sp.Matrix(3, 3, lambda i, j, n=b.name: sym(f"c{n}_{i}{j}"))
        sigma = sp.Matrix([table[s] for s in b.speeds])
        if b.parent == "N":
            frame_defs[b.name] = k_c_p.T
            omegas[b.name] = sigma  # Eq. 5a/7a: body rates are speeds
            cg_pos[b.name] = sp.Matrix([table[n] for n in system.root_position])  # Eq. 11a
            points.append(cg_pos[b.name])
            continue
        frame_defs[b.name] = frames[b.parent] * k_c_p.T
        omegas[b.name] = k_c_p * omegas[b.parent] + gammas[b.name] * sigma  # Eq. 7b, 7c
        joint = cg_pos[b.parent] + frames[b.parent] * sp.Matrix(
            [_parse(t, table) for t in b.joint_from_parent_cg])  # Eq. 11b, 11d
        cg_pos[b.name] = joint + frames[b.name] * sp.Matrix(
            [_parse(t, table) for t in b.cg_from_joint])  # Eq. 11c, 11e
        points += [joint, cg_pos[b.name]]

    # d/dt at u_dot = 0. Frames by the transport rule d(N_C_B)/dt = N_C_B [omega x]; joint angles,
    # positions and prismatic lengths from their speeds. The root's Euler angles never appear
    # outside frame_defs, so its rates (singular at psi_pay = +-90 deg) are not needed here.
    root_angles = {table[a] for a in root.angles}
    rates = {s: r for s, r in zip(q, u, strict=True) if s not in root_angles}
    rate_of = lambda name: rates[table[name]]  # noqa: E731
    for name, f in frames.items():
        f_rate = f * skew(omegas[name])
        rates.update({f[i, j]: f_rate[i, j] for i in range(3) for j in range(3)})
    # A moving offset l(x, t): dl/dt = sum_i l_xi * dx_i + l_t, and d2l/dt2 at u_dot = 0 is a
    # parameter (the accelerations' part, l_xi * ddx_i, is carried by V through the l_xi dx_i).
    for name, partials, l_t, l_tt in system.moving:
        explicit = table[l_t] if l_t else sp.Integer(0)
        rates[table[name]] = sum((table[l_x] * rate_of(c) for c, l_x in partials), explicit)
        for _, l_x in partials:
            rates[table[l_x]] = sp.Integer(0)
        if l_t:
            rates[table[l_t]] = table[l_tt]

    def d_dt(m: sp.Matrix) -> sp.Matrix:
        out = sp.zeros(*m.shape)
        for s in sorted(m.free_symbols & set(rates), key=sp.default_sort_key):
            out += m.diff(s) * rates[s]
        return out

    omega = sp.Matrix.vstack(*[omegas[b.name] for b in bodies])
    v_cg = sp.Matrix.vstack(*[d_dt(cg_pos[b.name]) for b in bodies])  # Eq. 15
    um = sp.Matrix(u)
    n_root = len(root.angles)
    qdot_root = (gammas[root.name].inv() * omegas[root.name]).applyfunc(sp.trigsimp)
    qdot = sp.Matrix(list(qdot_root) + list(u[n_root:len(q)]))
    outputs = {
        "C_NB": sp.Matrix.vstack(*[frames[b.name] for b in bodies]),
        "points": sp.Matrix.vstack(*points),
        "omega": omega,
        "Omega": omega.jacobian(um),  # Eq. 8
        "alpha_r": d_dt(omega),  # Eqs. 9-10
        "v": v_cg,
        "V": v_cg.jacobian(um),  # Eq. 16
        "a_r": d_dt(v_cg),  # Eqs. 17-18
        "qdot": qdot,
    }
    return Derivation(system, charts, q, u, params, frames, frame_defs, gammas, outputs)
