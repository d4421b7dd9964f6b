"""Shared symbolic model of the bare 12-DoF parachute-riser-payload system.

Derived directly with ``sympy.physics.mechanics.KanesMethod`` from the
conventions below; it deliberately shares no code with ``prps``/``codegen`` so
that comparing the two is a real test.

Conventions
-----------
* N inertial: X_N up, Y_N and Z_N horizontal. Gravity ``-g X_N`` on every body.
* B1 payload (mass centre O1): from N, body-fixed rotations about Y by
  ``theta_pay``, about the new Z by ``psi_pay``, about the new X by ``phi_pay``
  (SymPy ``orient_body_fixed(..., 'YZX')``).  All rotations are right-handed:
  a positive angle about an axis turns the frame anticlockwise seen from the
  axis' tip (SymPy's convention), which reproduces Gamma_2 and Gamma_3 of the
  paper's Eq. 6 exactly.
* B2 riser (mass centre O2, the midpoint): from B1 about Y by ``theta_riser``
  then about the new Z by ``psi_riser`` (universal joint J1, no twist).
  J1 is fixed on B1 at ``r(J1/O1) = rJ1_x x_B1 + rJ1_y y_B1 + rJ1_z z_B1``.
  ``J2 = J1 + L x_B2`` with the riser length ``L = L_riser`` a coordinate and
  ``O2 = J1 + (L/2) x_B2``.
* B3 parachute (mass centre O3): from B2 about Y by ``theta_par``, new X by
  ``phi_par``, new Z by ``psi_par`` (spherical joint at J2);
  ``O3 = J2 + L_cm x_B3``.
* Generalized coordinates (``Q_NAMES``)::

      theta_pay, psi_pay, phi_pay, theta_riser, psi_riser,
      theta_par, phi_par, psi_par, x0, y0, z0, L_riser

  (x0, y0, z0) is the position of O1 in N, N components.
* Generalized speeds (``U_NAMES``)::

      p, q, r, dtheta_riser, dpsi_riser, dtheta_par, dphi_par, dpsi_par,
      dx0, dy0, dz0, dL_riser

  (p, q, r) is the angular velocity of B1 in N in B1 components (so the
  payload angles obey the Y-Z-X kinematic differential equations, singular at
  psi_pay = +-90 deg); the other speeds are the time derivatives of the
  corresponding coordinates.
* Constant masses; inertias about the mass centres in body axes:
  ``I1 = diag(I1xx, I1yy, I1zz)``, ``I2 = diag(0, m2 L^2/12, m2 L^2/12)``
  (depends on the coordinate L: KanesMethod then includes ``dI2/dt . omega2``
  in the generalized inertia force, as the paper's Eq. 3 does),
  ``I3 = diag(I3xx, I3yy, I3zz)``.
* Riser tension ``T = K (L - L0) + zeta dL`` (linear, either sign: no slack
  model in this baseline).  Force ``+T x_B2`` on B1 at J1 and ``-T x_B2`` on B3
  at J2.  No aerodynamics.
* Kane's equations ``fr + frstar = 0`` written ``M(q) udot = f(q, u)``
  (``KanesMethod.mass_matrix`` and ``KanesMethod.forcing``).

Parameter vector order: ``PARAM_NAMES``.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field

import sympy as sm
import sympy.physics.mechanics as me

__all__ = [
    "PARAM_NAMES",
    "Q_NAMES",
    "U_NAMES",
    "BareModel",
    "build_kane",
]

#: Order of the parameter vector ``params`` accepted by every baseline.
PARAM_NAMES: tuple[str, ...] = (
    "g",
    "m1", "I1xx", "I1yy", "I1zz",
    "m2",
    "m3", "I3xx", "I3yy", "I3zz",
    "rJ1_x", "rJ1_y", "rJ1_z",
    "L_cm",
    "K", "L0", "zeta",
)

#: Order of the generalized coordinates q.
Q_NAMES: tuple[str, ...] = (
    "theta_pay", "psi_pay", "phi_pay",
    "theta_riser", "psi_riser",
    "theta_par", "phi_par", "psi_par",
    "x0", "y0", "z0",
    "L_riser",
)

#: Order of the generalized speeds u.
U_NAMES: tuple[str, ...] = (
    "p", "q", "r",
    "dtheta_riser", "dpsi_riser",
    "dtheta_par", "dphi_par", "dpsi_par",
    "dx0", "dy0", "dz0",
    "dL_riser",
)


@dataclass
class BareModel:
    """Everything the baselines and the tests need from the derivation."""

    kane: me.KanesMethod
    q: list            # dynamicsymbols, order Q_NAMES
    u: list            # dynamicsymbols, order U_NAMES
    params: list       # sympy Symbols, order PARAM_NAMES
    mass_matrix: sm.Matrix   # M(q, params), 12 x 12
    forcing: sm.Matrix       # f(q, u, params), 12 x 1
    qdot: sm.Matrix          # kinematic differential equations qdot(q, u)
    frames: dict             # name -> ReferenceFrame (N, B1, B2, B3)
    points: dict             # name -> Point (O, O1, J1, O2, J2, O3)
    bodies: list             # [B1, B2, B3] RigidBody objects
    loads: list
    derivation_seconds: float = field(default=float("nan"))

    @property
    def param_index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(PARAM_NAMES)}


@functools.cache
def build_kane() -> BareModel:
    """Derive the bare 12-DoF system with KanesMethod (cached per process)."""
    t0 = time.perf_counter()
    t = me.dynamicsymbols._t

    # ---- symbols -----------------------------------------------------------
    # The speed symbols get a "u_" prefix in SymPy so that p, q, r cannot
    # collide with anything else in generated code; the order is U_NAMES.
    q = list(me.dynamicsymbols(" ".join(Q_NAMES)))
    u = list(me.dynamicsymbols(" ".join("u_" + n for n in U_NAMES)))
    params = list(sm.symbols(" ".join(PARAM_NAMES), real=True))
    (g, m1, I1xx, I1yy, I1zz, m2, m3, I3xx, I3yy, I3zz,
     rJ1_x, rJ1_y, rJ1_z, L_cm, K, L0, zeta) = params

    (th_pay, psi_pay, phi_pay, th_r, psi_r, th_par, phi_par, psi_par,
     x0, y0, z0, L) = q
    (p_, q_, r_, dth_r, dpsi_r, dth_par, dphi_par, dpsi_par,
     dx0, dy0, dz0, dL) = u

    # ---- frames ------------------------------------------------------------
    N = me.ReferenceFrame("N")
    B1 = me.ReferenceFrame("B1")
    B1.orient_body_fixed(N, (th_pay, psi_pay, phi_pay), "YZX")
    # Kinematic differential equations of the payload: the angular velocity
    # that the orientation implies (in qdot) must equal the body rates u.
    w1_from_angles = B1.ang_vel_in(N)
    kd = [
        w1_from_angles.dot(B1.x) - p_,
        w1_from_angles.dot(B1.y) - q_,
        w1_from_angles.dot(B1.z) - r_,
    ]
    B1.set_ang_vel(N, p_ * B1.x + q_ * B1.y + r_ * B1.z)

    # Riser: universal joint, Y then new Z.
    B2p = me.ReferenceFrame("B2p")
    B2p.orient_axis(B1, B1.y, th_r)
    B2p.set_ang_vel(B1, dth_r * B1.y)
    B2 = me.ReferenceFrame("B2")
    B2.orient_axis(B2p, B2p.z, psi_r)
    B2.set_ang_vel(B2p, dpsi_r * B2p.z)

    # Parachute: spherical joint, Y then new X then new Z.
    B3 = me.ReferenceFrame("B3")
    B3.orient_body_fixed(B2, (th_par, phi_par, psi_par), "YXZ")
    B3.set_ang_vel(B2, B3.ang_vel_in(B2).xreplace(
        {th_par.diff(t): dth_par, phi_par.diff(t): dphi_par,
         psi_par.diff(t): dpsi_par}))

    # The remaining coordinates are integrated directly from their rates.
    kd += [
        th_r.diff(t) - dth_r, psi_r.diff(t) - dpsi_r,
        th_par.diff(t) - dth_par, phi_par.diff(t) - dphi_par,
        psi_par.diff(t) - dpsi_par,
        x0.diff(t) - dx0, y0.diff(t) - dy0, z0.diff(t) - dz0,
        L.diff(t) - dL,
    ]

    # ---- points (all velocities written in the generalized speeds) ---------
    O = me.Point("O")
    O.set_vel(N, 0)
    O1 = O.locatenew("O1", x0 * N.x + y0 * N.y + z0 * N.z)
    O1.set_vel(N, dx0 * N.x + dy0 * N.y + dz0 * N.z)
    J1 = O1.locatenew("J1", rJ1_x * B1.x + rJ1_y * B1.y + rJ1_z * B1.z)
    J1.v2pt_theory(O1, N, B1)
    O2 = J1.locatenew("O2", L / 2 * B2.x)
    O2.set_vel(B2, dL / 2 * B2.x)
    O2.v1pt_theory(J1, N, B2)
    J2 = J1.locatenew("J2", L * B2.x)
    J2.set_vel(B2, dL * B2.x)
    J2.v1pt_theory(J1, N, B2)
    O3 = J2.locatenew("O3", L_cm * B3.x)
    O3.v2pt_theory(J2, N, B3)

    # ---- bodies --------------------------------------------------------------
    body1 = me.RigidBody("payload", O1, B1, m1,
                         (me.inertia(B1, I1xx, I1yy, I1zz), O1))
    body2 = me.RigidBody("riser", O2, B2, m2,
                         (me.inertia(B2, 0, m2 * L**2 / 12, m2 * L**2 / 12), O2))
    body3 = me.RigidBody("parachute", O3, B3, m3,
                         (me.inertia(B3, I3xx, I3yy, I3zz), O3))
    bodies = [body1, body2, body3]

    # ---- loads ---------------------------------------------------------------
    T = K * (L - L0) + zeta * dL
    loads = [
        (O1, -m1 * g * N.x),
        (O2, -m2 * g * N.x),
        (O3, -m3 * g * N.x),
        (J1, T * B2.x),     # riser pulls the payload towards J2
        (J2, -T * B2.x),    # and the parachute towards J1
    ]

    kane = me.KanesMethod(N, q_ind=q, u_ind=u, kd_eqs=kd)
    kane.kanes_equations(bodies, loads)

    kdd = kane.kindiffdict()
    qdot = sm.Matrix([kdd[qi.diff(t)] for qi in q])

    return BareModel(
        kane=kane,
        q=q,
        u=u,
        params=params,
        mass_matrix=kane.mass_matrix,
        forcing=kane.forcing,
        qdot=qdot,
        frames={"N": N, "B1": B1, "B2p": B2p, "B2": B2, "B3": B3},
        points={"O": O, "O1": O1, "J1": J1, "O2": O2, "J2": J2, "O3": O3},
        bodies=bodies,
        loads=loads,
        derivation_seconds=time.perf_counter() - t0,
    )


if __name__ == "__main__":  # pragma: no cover - manual timing aid
    m = build_kane()
    print(f"derivation: {m.derivation_seconds:.2f} s; "
          f"M ops={sm.count_ops(m.mass_matrix)}, f ops={sm.count_ops(m.forcing)}")
