"""The Newton-Euler reference model (prps.validation.newton_euler) and the paper's Fig. 2.

First the reference model is checked on its own, by physics that needs no other model: the
system mass centre falls at g, angular momentum about it is conserved when the only forces
besides uniform gravity are the riser's internal ones, energy is conserved without damping and
decreases with it, and a uniform wind is a Galilean change of frame. Then the Kane model is
compared with it on the validation case (Section 4): both pitch angles must agree to 1e-6 rad.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CASES

import prps
from prps.validation import newton_euler as ne
from prps.validation.newton_euler import NewtonEuler, pitch, run, simulate_kane, simulate_newton_euler

VALIDATION = CASES / "validation_ibrahim_engdahl.toml"
FIG2_TOL = 1e-6  # rad, both pitch angles over the whole run

# A non-trivial initial state: stretched riser, every angle and rate non-zero.
TUMBLE = {
    "riser_length": 20.4, "riser_rate": 0.3, "body_rates_deg_s": [0.5, 1.0, -0.7],
    "riser_rates_deg_s": [2.0, -1.0], "parachute_rates_deg_s": [1.0, 3.0, -2.0],
    "phi_pay_deg": 10.0, "psi_pay_deg": -15.0, "psi_riser_deg": 5.0, "theta_par_deg": -8.0,
    "phi_par_deg": 4.0, "psi_par_deg": 3.0,
}
NO_AIR = {"payload": {"aerodynamics": False}, "parachute": {"aerodynamics": False, "wake": False}}
NO_AIR_MASS = {"apparent_mass": False, "included_mass": False}


def _case(**sections: dict) -> prps.Case:
    """The validation case with aerodynamics off, the TUMBLE initial state and ``sections``."""
    ov: dict[str, dict] = {k: dict(v) for k, v in NO_AIR.items()}
    ov["initial"] = dict(TUMBLE)
    for sec, kv in sections.items():
        ov.setdefault(sec, {}).update(kv)
    return prps.load_case(VALIDATION, overrides=ov)


# ---- the reference model alone --------------------------------------------------------------
def test_quaternion_round_trip_and_rate():
    rng = np.random.default_rng(3)
    for _ in range(20):
        C = ne.sequence(*(zip("YZX", rng.uniform(-3, 3, 3), strict=True))).T
        q = ne.dcm_to_quat(C)
        assert np.allclose(ne.quat_to_dcm(q), C, atol=1e-14)
        # dC/dt = C [w x] for body rates w: check the quaternion rate by a finite difference.
        w = rng.uniform(-1, 1, 3)
        h = 1e-6
        dq = ne.quat_rate(q, w)
        dC = (ne.quat_to_dcm(q + h * dq) - ne.quat_to_dcm(q - h * dq)) / (2 * h)
        wx = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        assert np.allclose(dC, C @ wx, atol=1e-8)


def test_pitch_is_first_angle_of_Y_Z_X():
    for th, ps, ph in ((0.3, 0.2, -1.0), (-1.2, -0.5, 2.5), (2.0, 0.1, 0.4)):
        C = ne.sequence(("Y", th), ("Z", ps), ("X", ph)).T
        assert pitch(C) == pytest.approx(th, abs=1e-14)


def test_initial_state_matches_the_case_geometry(validation_case):
    model = NewtonEuler(_case())
    y = model.initial_state()
    ld = model.loads(0.0, y)
    ini = model.case["initial"]
    assert ld.L == pytest.approx(ini["riser_length"], abs=1e-12)
    assert ld.dL == pytest.approx(ini["riser_rate"], abs=1e-12)
    assert pitch(ld.C1) == pytest.approx(math.radians(ini["theta_pay_deg"]), abs=1e-14)
    # The paper's case: a straight line tilted by 20 deg, both bodies at theta = 20 deg.
    m = NewtonEuler(validation_case)
    ld = m.loads(0.0, m.initial_state())
    assert pitch(ld.C1) == pytest.approx(math.radians(20.0), abs=1e-15)
    assert pitch(ld.C3) == pytest.approx(math.radians(20.0), abs=1e-15)
    assert np.allclose(ld.J2 - ld.J1, 20.1 * ld.C1[:, 0], atol=1e-12)


def test_free_bodies_mass_centre_falls_at_g_and_angular_momentum_is_conserved():
    """Aerodynamics off, K = zeta = 0: two free bodies under uniform gravity."""
    model = NewtonEuler(_case(parachute=NO_AIR_MASS))
    model.K = model.zeta = 0.0  # the case schema wants K > 0
    _check_cg_and_momentum(model, g_eff=model.g)


def test_riser_forces_are_internal():
    """With the riser (K, zeta > 0, tension-only) its forces are internal and central: the mass
    centre still falls at g and the angular momentum about it is still conserved."""
    model = NewtonEuler(_case(parachute=NO_AIR_MASS))
    r = _check_cg_and_momentum(model, g_eff=model.g)
    assert r.tension.max() > 1e5  # the riser did work hard


def test_apparent_mass_slows_the_mass_centre():
    """Gravity acts on m_C + m_L only, the inertia is m_C + m_L + m_I + m_3A: the (inertia-
    weighted) mass centre falls at g (m1 + m3_material) / (m1 + m3_inertial)."""
    model = NewtonEuler(_case())
    assert model.m3 > 2 * model.m3_gravity
    g_eff = model.g * (model.m1 + model.m3_gravity) / (model.m1 + model.m3)
    _check_cg_and_momentum(model, g_eff=g_eff, momentum=False)


def _check_cg_and_momentum(model: NewtonEuler, g_eff: float, momentum: bool = True):
    t = np.linspace(0.0, 20.0, 201)
    r = run(model, 20.0, t_eval=t)
    rc = np.array([model.mass_centre(y)[0] for y in r.y])
    vc0 = model.mass_centre(r.y[0])[1]
    expect = rc[0] + np.outer(t, vc0)
    expect[:, 0] -= 0.5 * g_eff * t**2
    err = np.abs(rc - expect).max(axis=1)
    k = int(np.argmax(err))
    assert err[k] < 1e-8, f"mass centre off its parabola by {err[k]:.3e} m at t = {t[k]:g} s"
    if momentum:
        H = np.array([model.angular_momentum(y) for y in r.y])
        dH = np.linalg.norm(H - H[0], axis=1)
        scale = np.linalg.norm(H[0])
        k = int(np.argmax(dH))
        assert scale > 1e5
        assert dH[k] < 1e-10 * scale, (f"angular momentum about the mass centre drifted by "
                                       f"{dH[k] / scale:.3e} (relative) at t = {t[k]:g} s")
    return r


@pytest.mark.parametrize("tension_only", [True, False])
def test_energy_is_conserved_without_damping(tension_only):
    """Aerodynamics off, zeta = 0 (and the frozen air masses of the case): kinetic + gravity +
    spring energy is constant to 1e-9 of the kinetic-energy scale over 20 s."""
    model = NewtonEuler(_case(riser={"damping": 0.0, "tension_only": tension_only}))
    t = np.linspace(0.0, 20.0, 2001)
    r = run(model, 20.0, t_eval=t)
    parts = [model.energy(y) for y in r.y]
    E = np.array([sum(p.values()) for p in parts])
    kinetic = max(p["kinetic"] for p in parts)
    assert max(p["spring"] for p in parts) > 1e4  # the spring did exchange energy
    if tension_only:
        assert (r.riser_length < model.L0).any()  # and went slack at times
    dE = np.abs(E - E[0])
    k = int(np.argmax(dE))
    assert dE[k] < 1e-9 * kinetic, (f"energy drifted by {dE[k]:.3e} J ({dE[k] / kinetic:.3e} of "
                                    f"the kinetic energy {kinetic:.3e} J) at t = {t[k]:g} s")


def test_damping_only_dissipates():
    model = NewtonEuler(_case(riser={"damping": 3e4}))
    t = np.linspace(0.0, 10.0, 1001)
    r = run(model, 10.0, t_eval=t)
    E = np.array([sum(model.energy(y).values()) for y in r.y])
    scale = max(model.energy(y)["kinetic"] for y in r.y)
    assert np.diff(E).max() < 1e-10 * scale
    assert E[0] - E[-1] > 1e3  # it did dissipate


def test_uniform_wind_is_a_change_of_frame(validation_case):
    """A uniform horizontal wind W: the motion is the still-air motion started at v0 - W,
    carried along with the air (density depends on altitude only)."""
    W = np.array([0.0, 7.0, -4.0])
    t = np.linspace(0.0, 5.0, 51)
    windy = simulate_newton_euler(validation_case, 5.0, t_eval=t, wind=lambda h: W)
    still = NewtonEuler(validation_case)
    y0 = still.initial_state()
    y0[ne.V1] -= W
    y0[ne.V3] -= W
    calm = run(still, 5.0, t_eval=t, y0=y0)
    assert np.abs(windy.O1 - (calm.O1 + np.outer(t, W))).max() < 1e-7
    assert np.abs(windy.O3 - (calm.O3 + np.outer(t, W))).max() < 1e-7
    assert np.abs(windy.theta_par - calm.theta_par).max() < 1e-9


def test_wind_profile_axes():
    case = prps.load_case(VALIDATION, overrides={
        "wind": {"altitude": [0.0, 1000.0], "east": [0.0, 10.0], "north": [4.0, 4.0]},
        "environment": {"launch_azimuth_deg": 90.0}})
    wind = ne.wind_from_case(case)
    # psi_L = 90 deg: Z_N points East, Y_N = Z_N x X_N points South.
    assert np.allclose(wind(500.0), [0.0, -4.0, 5.0])
    assert np.allclose(wind(5000.0), [0.0, -4.0, 10.0])
    assert ne.wind_from_case(prps.load_case(VALIDATION)) is None


# ---- the paper's validation: Kane against Newton-Euler (Fig. 2) ------------------------------
def test_initial_attitudes_agree_with_the_kane_model():
    case = _case()
    kane = prps.Model(case, backend="numpy")
    C = np.asarray(kane.kinematics(0.0, kane.initial_state()[None, :]).C_NB)[0]
    model = NewtonEuler(case)
    ld = model.loads(0.0, model.initial_state())
    assert np.allclose(C[0], ld.C1, atol=1e-14)
    assert np.allclose(C[2], ld.C3, atol=1e-14)


def test_fig2_kane_matches_newton_euler(validation_case):
    """Section 4, Fig. 2: pitch angles of payload and parachute relative to N, over the case's
    whole run (t_end), agree to 1e-6 rad. Whatever the case's switches are, the test runs."""
    T = validation_case["simulation"]["t_end"]
    t = np.linspace(0.0, T, int(round(20 * T)) + 1)
    ref = simulate_newton_euler(validation_case, T, rtol=1e-10, atol=1e-10, t_eval=t)
    kane = simulate_kane(validation_case, T, rtol=1e-10, atol=1e-10, t_eval=t)
    assert np.all(np.isfinite(kane.theta_pay)) and np.all(np.isfinite(kane.theta_par))
    swing = np.ptp(ref.theta_pay)
    assert swing > math.radians(1.0), "the validation case should swing"
    problems = []
    for name, label in (("theta_pay", "payload"), ("theta_par", "parachute")):
        d = np.abs(np.angle(np.exp(1j * (getattr(kane, name) - getattr(ref, name)))))
        k = int(np.argmax(d))
        if d[k] > FIG2_TOL:
            first = int(np.argmax(d > FIG2_TOL))
            problems.append(f"{label} pitch differs by up to {d[k]:.3e} rad at t = {t[k]:.2f} s "
                            f"(Kane {getattr(kane, name)[k]:.9f}, Newton-Euler "
                            f"{getattr(ref, name)[k]:.9f} rad); first above {FIG2_TOL:g} at "
                            f"t = {t[first]:.2f} s")
    assert not problems, "; ".join(problems)
    # Positions agree too (O1 is a Kane state, x0..z0).
    dO1 = np.abs(kane.x[:, 8:11] - ref.O1).max()
    assert dO1 < 1e-5, f"payload mass centre differs by {dO1:.3e} m"


def test_script_writes_fig2(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "fig2.png"
    assert ne.main([str(VALIDATION), "--t-end", "2", "--points", "41", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert "max |d theta| payload" in capsys.readouterr().out
