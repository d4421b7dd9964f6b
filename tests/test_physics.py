"""Tier 3: the force and mass models inside Eq. 3 obey mechanics (power, momentum, symmetry,
terminal descent), and the paper's two cases behave as it describes (Section 4)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import CASES
from scipy.integrate import solve_ivp

import prps
from prps import kinematics
from prps.state import INDEX, N_DOF

VALIDATION = CASES / "validation_ibrahim_engdahl.toml"
END_TO_END = CASES / "end_to_end.toml"


def _states(model, n, seed):
    """Random descending states near the hanging configuration, riser taut."""
    rng = np.random.default_rng(seed)
    x = np.tile(model.initial_state(), (n, 1))
    x[:, :8] += rng.uniform(-0.3, 0.3, (n, 8))
    x[:, 8] = rng.uniform(800, 1500, n)
    x[:, 9:11] = rng.uniform(-50, 50, (n, 2))
    x[:, 11] = model.params.L0 * rng.uniform(1.002, 1.01, n)
    x[:, 12:20] = rng.uniform(-0.2, 0.2, (n, 8))
    x[:, 20] = rng.uniform(-70, -30, n)
    x[:, 21:23] = rng.uniform(-10, 10, (n, 2))
    x[:, 23] = rng.uniform(-0.2, 0.2, n)
    return x


def _complex_rate(model, x, xdot, what):
    """d/dt of a kernel output along (q_dot, p_dot) by complex step (constant masses: p_dot = 0)."""
    ms = model.mass_state(0.0, x)
    h = 1e-30
    q = x[:N_DOF] + 1j * h * xdot[:N_DOF]
    return np.imag(what(kinematics.numpy_kernel(q, x[N_DOF:] + 0j, ms.p + 0j))) / h


def test_power_balance_at_random_states():
    """d(T + V)/dt from u_dot equals the power of the aerodynamic loads and the riser damping,
    computed from the points' own velocities (complex-step derivatives of their positions).
    Constant masses (frozen air masses); m2 = 1e-6 kg makes NOTES.md's rod term ~1e-15."""
    model = prps.Model(prps.load_case(VALIDATION))
    p = model.params
    for x in _states(model, 8, 11):
        kin, ms, loads, terms = model.evaluate(0.0, x)
        udot = terms.solve()
        xdot = np.concatenate([kin.qdot, udot])
        v = kin.v.reshape(3, 3)
        w = kin.omega.reshape(3, 3)
        a = (kin.V @ udot + kin.a_r).reshape(3, 3)
        alpha = (kin.Omega @ udot + kin.alpha_r).reshape(3, 3)
        dT = sum(ms.mass[k] * v[k] @ a[k] + w[k] @ ms.inertia[k] @ alpha[k] for k in range(3))
        # gravity: the material CGs' vertical velocities; the parachute's is off O3 along x_B3
        C3 = kin.C_NB[2]
        off = ms.material_offset
        mat3 = lambda k: k.points[4] + off * k.C_NB[2][:, 0]  # noqa: E731
        v_mat3 = _complex_rate(model, x, xdot, mat3)
        dV = p.g * (ms.material_mass[0] * v[0, 0] + ms.material_mass[1] * v[1, 0]
                    + ms.material_mass[2] * v_mat3[0])
        L, dL = x[INDEX["L_riser"]], x[INDEX["dL_riser"]]
        dV += p.K * (L - p.L0) * dL
        # aerodynamic power: force at the centre of pressure, pure moment times the body rate
        power = 0.0
        for k, load, cp in ((0, loads.payload, lambda kk: kk.points[0] + p.payload_cp * kk.C_NB[0][:, 0]),
                            (2, loads.parachute, lambda kk: kk.points[3] + p.parachute_cp * kk.C_NB[2][:, 0])):
            C = kin.C_NB[k]
            r_cp = np.array([(p.payload_cp if k == 0 else p.parachute_cp - ms.p[3]), 0, 0])
            pure = load.moment_cg - np.cross(r_cp, load.force)
            power += (C @ load.force) @ _complex_rate(model, x, xdot, cp) + (C @ pure) @ (C @ w[k])
        T = loads.tension
        power += -(T - p.K * (L - p.L0)) * dL  # riser damping (tension taut: T = K dL' + zeta dL)
        scale = abs(dT) + abs(dV) + abs(power)
        assert abs(dT + dV - power) < 1e-8 * scale, (dT + dV - power, scale)
        del C3


def _momenta(model, t, x):
    kin, ms, loads, _ = model.evaluate(t, x)
    m = ms.mass
    v = kin.v.reshape(3, 3)
    r = kin.points[[0, 2, 4]]
    P = (m[:, None] * v).sum(0)
    H = sum(np.cross(r[k], m[k] * v[k]) + kin.C_NB[k] @ ms.inertia[k] @ kin.omega[3 * k:3 * k + 3]
            for k in range(3))
    F = loads.F.sum(0)  # the riser's pair cancels: gravity, aerodynamics, generalized thrust
    M = sum(np.cross(r[k], loads.F[k]) + kin.C_NB[k] @ loads.M[k] for k in range(3))
    scale_F = sum(np.linalg.norm(f) for f in loads.F)
    scale_M = sum(np.linalg.norm(np.cross(r[k], loads.F[k])) + np.linalg.norm(loads.M[k])
                  for k in range(3))
    return P, H, F, M, scale_F, scale_M


@pytest.fixture(scope="module")
def end_to_end():
    model = prps.Model(prps.load_case(END_TO_END))
    return model, prps.simulate(model)


def test_momentum_balance_with_variable_masses(end_to_end):
    """Along the end-to-end run: 4th-order central differences (h = 1 ms, DOP853 at rtol 1e-12
    around each sample) of the linear momentum sum([m] v) and of the angular momentum about N's
    origin equal the external forces (gravity, aerodynamics, generalized thrust) and their
    moments, within 1e-6 of the sum of their magnitudes (difference truncation ~h^4)."""
    model, res = end_to_end
    h = 1e-3
    bps = np.array(model.breakpoints())
    samples = [0.6, 1.6, 5.0, 8.9, 12.0, 20.0]  # deploying, inflating, reefed, disreefing, open
    for ts in samples:
        assert np.min(np.abs(bps - ts)) > 4 * h
        i = np.searchsorted(res.t, ts)
        t0, x0 = res.t[i], res.x[i]
        P0, H0, F, M, sF, sM = _momenta(model, t0, x0)
        Ps, Hs = {}, {}
        for k in (-2, -1, 1, 2):
            sol = solve_ivp(model.rhs, (t0, t0 + k * h), x0, method="DOP853", rtol=1e-12, atol=1e-10)
            Ps[k], Hs[k], *_ = _momenta(model, t0 + k * h, sol.y[:, -1])
        dP = (-Ps[2] + 8 * Ps[1] - 8 * Ps[-1] + Ps[-2]) / (12 * h)
        dH = (-Hs[2] + 8 * Hs[1] - 8 * Hs[-1] + Hs[-2]) / (12 * h)
        assert np.abs(dP - F).max() < 1e-6 * sF, f"t = {t0}: dP/dt - F = {dP - F}, |F| ~ {sF:.3g}"
        assert np.abs(dH - M).max() < 1e-6 * sM, f"t = {t0}: dH/dt - M = {dH - M}, |M| ~ {sM:.3g}"


def test_mirror_symmetry_keeps_a_planar_swing_planar():
    """No lateral offset, no wind, a disturbance about Y only: the out-of-plane states stay 0."""
    model = prps.Model(prps.load_case(VALIDATION, overrides={"simulation": {"t_end": 10.0}}))
    res = prps.simulate(model)
    out = ["psi_pay", "phi_pay", "psi_riser", "phi_par", "psi_par", "y0",
           "p_pay", "r_pay", "dpsi_riser", "dphi_par", "dpsi_par", "dy0"]
    worst = max(np.abs(res[n]).max() for n in out)
    assert worst < 1e-10, f"out-of-plane state reached {worst:.2e}"
    assert np.abs(res["theta_pay"]).max() > 0.3  # and the swing itself is there


def test_terminal_descent_speed_matches_the_drag_balance():
    """Constant density, no wake: v = sqrt(2 W / (rho sum C_D S)) with C_D = C_A(0) (Table 2)."""
    rho = 1.0
    over = {"environment": {"atmosphere": "constant", "density": rho},
            "parachute": {"wake": False},
            "initial": {"theta_pay_deg": 0.0, "position": [20000.0, 0.0, 0.0]},
            "simulation": {"t_end": 120.0}}
    case = prps.load_case(VALIDATION, overrides=over)
    model = prps.Model(case)
    res = prps.simulate(model)
    pay, par = case["payload"], case["parachute"]
    W = (pay["mass"] + case["riser"]["mass"] + par["canopy_mass"] + par["lines_mass"]) * model.params.g
    cds = pay["axial"][0] * pay["reference_area"] + par["axial"][0] * par["reference_area"]
    v_t = np.sqrt(2 * W / (rho * cds))
    v_end = res.series["speed"][-1]
    assert abs(v_end / v_t - 1) < 0.005, f"steady {v_end:.3f} m/s vs analytic {v_t:.3f} m/s"


def test_validation_case_is_a_damped_pendulum():
    """The 20 deg disturbance decays: the swing's amplitude in successive 10 s windows falls, for
    the payload and the parachute (two coupled pendulum modes, so not every swing is smaller)."""
    model = prps.Model(prps.load_case(VALIDATION))
    res = prps.simulate(model)
    assert res.status == "event" and res.events[-1][0] == "splashdown"
    for name in ("theta_pay_N_deg", "theta_par_N_deg"):
        th = res.series[name]
        amps = [np.abs(th[(res.t >= a) & (res.t < a + 10)]).max() for a in (0, 10, 20)]
        assert amps[0] > 15 and amps[0] > amps[1] > amps[2] and amps[2] < amps[0] / 3, (name, amps)


def test_end_to_end_case_phases_velocity_and_tension(end_to_end):
    model, res = end_to_end
    names = [n for n, _ in res.events]
    assert names == ["line_stretch", "reefed_open", "reef_cut", "full_open", "splashdown"]
    times = dict(res.events)
    assert all(np.diff([te for _, te in res.events]) > 0)
    speed, t, T = res.series["speed"], res.t, res.series["riser_tension"]
    at = lambda tt: speed[np.searchsorted(t, tt)]  # noqa: E731
    assert at(times["line_stretch"]) > at(0.0) + 5, "payload should speed up before line stretch"
    assert at(times["reef_cut"]) < at(times["reefed_open"]), "reefed canopy should slow it"
    assert at(times["full_open"] + 5) < at(times["reef_cut"]) - 10, "full canopy should slow it"
    steady = np.median(T[t > t[-1] - 5])
    W = 9.80665 * (model.params.m1 + model.params.m2)
    assert abs(steady / W - 1) < 0.05, "steady tension ~ the weight hanging below the riser"
    first = T[(t >= times["line_stretch"] - 1.0) & (t < times["reef_cut"])].max()
    second = T[(t >= times["reef_cut"]) & (t < times["full_open"] + 3)].max()
    assert first > 1.5 * steady and second > 1.5 * steady, (first, second, steady)
    assert T[(t > times["full_open"] + 3) & (t < times["full_open"] + 10)].max() < second
