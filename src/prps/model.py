"""The PRPS model: frozen parameters, mass properties and forces assembled into Eq. 3.

Data flows one way: a validated :class:`~prps.case.Case` -> :class:`Params` (plain numbers, SI)
-> :class:`Model` (kernels + force and mass models) -> ``rhs(t, x)``, a pure function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from prps import kinematics, massprops, riser

from prps.atmosphere import make_atmosphere
from prps.case import Case
from prps.gravity import gravity_forces
from prps.jet import Jet
from prps.kane import KaneTerms
from prps.state import ALTITUDE, DX0, LENGTH, LENGTH_RATE, N_DOF
from prps_generated.layout import POINTS


@dataclass(frozen=True)
class Params:
    """Numbers the model needs, in SI units, derived once from a case."""

    g: float
    m1: float
    I1: np.ndarray  # (3, 3)
    r_J1_O1: np.ndarray  # (3,)
    m2: float
    L0: float
    K: float
    zeta: float
    tension_only: bool
    canopy_mass: float
    lines_mass: float
    line_length: float
    L1: float
    R0: float
    canopy_radius: float
    canopy_height: float
    alpha_0: float
    included: bool
    apparent: bool
    density_height: float  # O1 to the canopy when hanging straight (for mass-property density)
    given: tuple[float, ...] | None  # mass_model = given: m3, Ixx, Iyy, Izz, L_cm

    @staticmethod
    def from_case(case: Case) -> Params:
        pay, ris, par = case["payload"], case["riser"], case["parachute"]
        r, h = par["canopy_radius"], par["canopy_height"]
        att = np.array(pay["riser_attachment"])
        return Params(
            g=case["environment"]["gravity"], m1=pay["mass"], I1=np.array(pay["inertia"]),
            r_J1_O1=att, m2=ris["mass"], L0=ris["unstretched_length"], K=ris["stiffness"],
            zeta=ris["damping"], tension_only=ris["tension_only"],
            canopy_mass=par["canopy_mass"], lines_mass=par["lines_mass"],
            line_length=par["line_length"], L1=par["confluence_to_canopy"],
            R0=par["nominal_radius"], canopy_radius=r, canopy_height=h,
            alpha_0=massprops.alpha0(r, h), included=par["included_mass"],
            apparent=par["apparent_mass"],
            density_height=float(att[0] + ris["unstretched_length"] + par["confluence_to_canopy"]),
            given=((par["mass"], *par["inertia"], par["cg_from_confluence"])
                   if par["mass_model"] == "given" else None),
        )


@dataclass(frozen=True)
class MassState:
    """Per-body masses and inertias with their rates, and the kernel parameters they fix."""

    mass: np.ndarray  # (..., 3) in [m]
    mass_rate: np.ndarray  # (..., 3)
    inertia: np.ndarray  # (..., 3, 3, 3) about each CG in its frame
    inertia_rate: np.ndarray  # (..., 3, 3, 3)
    material_mass: np.ndarray  # (..., 3), on which gravity acts
    p: np.ndarray  # (..., 7) kernel parameters: r(J1/O1), L_cm, Lcm_x0, Lcm_t, ddL_cm


class Model:
    """The 12-DoF parachute-riser-payload model of a case.

    Parameters
    ----------
    case : a validated case (:func:`prps.load_case`).
    backend : "numpy" or "c" (generated kinematics kernels; both give the same numbers).

    Notes
    -----
    ``rhs(t, x)`` is a pure function of time and state ``x = [q, u]`` of shape (..., 24).
    """

    def __init__(self, case: Case, backend: str = "numpy") -> None:
        self.case = case
        self.backend = backend
        self.params = Params.from_case(case)
        env = case["environment"]
        kind = env["atmosphere"]
        self.atmosphere = make_atmosphere(
            kind, density=env["density"] if kind == "constant" else None,
            table=env["atmosphere_table"] if kind == "table" else None)
        self._kinematics = kinematics.kernel(backend)
        self._variable_parachute = self.params.included or self.params.apparent
        self._constant_parachute = None if self._variable_parachute else self._fixed_parachute()

    # ----- state ---------------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        """x at t = 0 from the case's [initial] table, shape (24,)."""
        ini = self.case["initial"]
        d = math.radians
        q = [d(ini[f"{n}_deg"]) for n in ("theta_pay", "psi_pay", "phi_pay", "theta_riser",
                                          "psi_riser", "theta_par", "phi_par", "psi_par")]
        q += list(ini["position"]) + [ini["riser_length"]]
        u = [d(w) for w in ini["body_rates_deg_s"]] + [d(w) for w in ini["riser_rates_deg_s"]]
        u += [d(w) for w in ini["parachute_rates_deg_s"]] + list(ini["velocity"])
        u += [ini["riser_rate"]]
        return np.array(q + u, dtype=float)

    # ----- mass properties -----------------------------------------------------------------
    def _fixed_parachute(self) -> massprops.ParachuteMass:
        g = self.params.given
        if g is None:
            return self._parachute_jets(Jet(1.0), Jet(1.0))[0]
        m, ixx, iyy, izz, lcm = (Jet.of(v) for v in g)
        return massprops.ParachuteMass(m, m, Jet(0.0), Jet(0.0), lcm, ixx, iyy, izz)

    def _parachute_jets(self, rho: Jet, size: Jet) -> tuple[massprops.ParachuteMass, Jet]:
        p = self.params
        pm = massprops.parachute(p.canopy_mass, p.lines_mass, p.line_length, p.L1, p.R0,
                                 p.canopy_radius, p.canopy_height, size, rho, p.alpha_0,
                                 p.included, p.apparent)
        return pm, pm.L_cm

    def mass_state(self, t: float, x: np.ndarray) -> MassState:
        """Masses, inertias, their rates and the kernel parameters at (t, x)."""
        p = self.params
        batch = x.shape[:-1]
        L, dL = x[..., LENGTH], x[..., LENGTH_RATE]
        if self._variable_parachute:
            h = x[..., ALTITUDE] + p.density_height
            rho, drho = self.atmosphere.density_and_gradient(h)
            xd = x[..., DX0]
            d2rho = drho * drho / rho  # exact within each log-linear segment of the atmosphere
            pm, _ = self._parachute_jets(Jet(rho, drho * xd, d2rho * xd * xd), Jet(1.0))
            L_x0 = self._parachute_jets(Jet(rho, drho, 0.0), Jet(1.0))[1].d
        else:
            pm, L_x0 = self._constant_parachute, 0.0
        L_cm = np.broadcast_to(pm.L_cm.v, batch)
        L_t = pm.L_cm.d - L_x0 * (x[..., DX0] if self._variable_parachute else 0.0)
        It, It_dot = massprops.riser_inertia(p.m2, L, dL)
        zeros = np.zeros(batch)
        mass = np.stack(np.broadcast_arrays(p.m1 + zeros, p.m2 + zeros, pm.inertial_mass.v + zeros), -1)
        mass_rate = np.stack(np.broadcast_arrays(zeros, zeros, pm.inertial_mass.d + zeros), -1)
        inertia = np.zeros(batch + (3, 3, 3))
        inertia[..., 0, :, :] = p.I1
        inertia[..., 1, 1, 1] = inertia[..., 1, 2, 2] = It  # Eq. 30
        inertia[..., 2, 0, 0] = pm.Ixx.v  # Eq. 31
        inertia[..., 2, 1, 1] = pm.Iyy.v
        inertia[..., 2, 2, 2] = pm.Izz.v
        inertia_rate = np.zeros_like(inertia)
        inertia_rate[..., 1, 1, 1] = inertia_rate[..., 1, 2, 2] = It_dot
        inertia_rate[..., 2, 0, 0] = pm.Ixx.d
        inertia_rate[..., 2, 1, 1] = pm.Iyy.d
        inertia_rate[..., 2, 2, 2] = pm.Izz.d
        material = np.stack(np.broadcast_arrays(p.m1 + zeros, p.m2 + zeros,
                                                pm.material_mass.v + zeros), -1)
        kp = np.empty(batch + (7,))
        kp[..., 0:3] = p.r_J1_O1
        kp[..., 3] = L_cm
        kp[..., 4] = L_x0
        kp[..., 5] = L_t
        kp[..., 6] = pm.L_cm.dd
        return MassState(mass, mass_rate, inertia, inertia_rate, material, kp)

    # ----- Eq. 3 ---------------------------------------------------------------------------
    def _evaluate(self, t: float, x: np.ndarray) -> tuple[kinematics.Kinematics, KaneTerms]:
        x = np.asarray(x, dtype=float)
        ms = self.mass_state(t, x)
        kin = self._kinematics(x[..., :N_DOF], x[..., N_DOF:], ms.p)
        F, M = self._loads(kin, ms, x)
        terms = KaneTerms(Omega=kin.Omega, V=kin.V, mass=ms.mass, inertia=ms.inertia,
                          mass_rate=ms.mass_rate, inertia_rate=ms.inertia_rate, omega=kin.omega,
                          v=kin.v, alpha_r=kin.alpha_r, a_r=kin.a_r, F=F, M=M)
        return kin, terms

    def kane_terms(self, t: float, x: np.ndarray) -> KaneTerms:
        """The parts of Eq. 3 at (t, x); x of shape (..., 24)."""
        return self._evaluate(t, x)[1]

    def riser_tension(self, x: np.ndarray) -> np.ndarray:
        """Riser tension [N] (Eq. 23, physical sign), shape (...,)."""
        p = self.params
        return riser.tension(x[..., LENGTH], x[..., LENGTH_RATE], p.K, p.L0, p.zeta, p.tension_only)

    def _loads(self, kin: kinematics.Kinematics, ms: MassState, x: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """{F} in N and {M} in body frames (Eqs. 19-23), flattened to (..., 9)."""
        F = gravity_forces(ms.material_mass, self.params.g)  # Eq. 22
        Fs, Ms = riser.riser_loads(self.riser_tension(x), kin.C_NB, self.params.r_J1_O1,
                                   ms.p[..., 3])  # Eq. 23
        F = F + Fs
        batch = x.shape[:-1]
        return F.reshape(batch + (9,)), Ms.reshape(batch + (9,))

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """dx/dt = [q_dot, u_dot], shape (..., 24)."""
        kin, terms = self._evaluate(t, x)
        return np.concatenate([kin.qdot, terms.solve()], axis=-1)

    def points(self, t: float, x: np.ndarray) -> dict[str, np.ndarray]:
        """Positions in N of O1, J1, O2, J2, O3 (Eq. 11), each (..., 3)."""
        x = np.asarray(x, dtype=float)
        ms = self.mass_state(t, x)
        kin = self._kinematics(x[..., :N_DOF], x[..., N_DOF:], ms.p)
        return {name: kin.points[..., i, :] for i, name in enumerate(POINTS)}

    def kinematics(self, t: float, x: np.ndarray) -> kinematics.Kinematics:
        """All kernel outputs at (t, x) (DCMs, points, velocities, partials)."""
        x = np.asarray(x, dtype=float)
        ms = self.mass_state(t, x)
        return self._kinematics(x[..., :N_DOF], x[..., N_DOF:], ms.p)
