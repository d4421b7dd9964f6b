"""Eq. 3 assembled: the generalized mass matrix, backend agreement, and mechanics that any correct
equations of motion must obey (free fall, conservation of energy, the mass centre's motion)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import CASES, integration_error_bound
from scipy.integrate import solve_ivp

import prps
from prps.mechanics import kinematics
from prps.mechanics.state import INDEX, N_DOF
from prps_generated.layout import P_NAMES

CASE = CASES / "validation_ibrahim_engdahl.toml"
EPS = np.finfo(float).eps


def solve_budget(terms) -> np.ndarray:
    """Rounding of u_dot from Eq. 3, relative to its largest entry, per state: a backward-stable
    n x n solve is exact for data perturbed by ~3n eps (Higham, Accuracy and Stability of
    Numerical Algorithms, Thms. 9.4, 10.3), so u_dot is within 3n eps cond(M) (n = 12)."""
    return 3 * 12 * EPS * np.linalg.cond(terms.lhs())


MECHANICS_ONLY = {"payload": {"aerodynamics": False},
                  "parachute": {"aerodynamics": False, "apparent_mass": False,
                                "included_mass": False, "wake": False}}


def make_model(backend="numpy", **riser):
    """The validation case's bodies with gravity and the riser only (no air)."""
    over = {**MECHANICS_ONLY, "riser": riser}
    return prps.Model(prps.load_case(CASE, overrides=over), backend=backend)


def random_x(n, seed):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 24))
    x[:, :8] = rng.uniform(-0.8, 0.8, (n, 8))
    x[:, 8] = rng.uniform(500, 1500, n)
    x[:, 9:11] = rng.uniform(-50, 50, (n, 2))
    x[:, 11] = rng.uniform(19, 22, n)
    x[:, 12:20] = rng.uniform(-0.3, 0.3, (n, 8))
    x[:, 20:23] = rng.uniform(-60, 60, (n, 3))
    x[:, 23] = rng.uniform(-1, 1, n)
    return x


def energy(model, x):
    """Kinetic + gravitational + spring energy (the riser spring is conservative when zeta = 0)."""
    kin = model.kinematics(0.0, x)
    ms = model.mass_state(0.0, x)
    v = kin.v.reshape(x.shape[:-1] + (3, 3))
    w = kin.omega.reshape(v.shape)
    T = 0.5 * np.einsum("...k,...ki,...ki->...", ms.mass, v, v)
    T = T + 0.5 * np.einsum("...ki,...kij,...kj->...", w, ms.inertia, w)
    cg = kin.points[..., [0, 2, 4], 0].copy()
    cg[..., 2] += ms.material_offset * kin.C_NB[..., 2, 0, 0]  # the parachute's weight acts there
    Vg = model.params.g * np.einsum("...k,...k->...", ms.material_mass, cg)
    stretch = x[..., INDEX["L_riser"]] - model.params.L0
    if model.params.tension_only:
        stretch = np.maximum(stretch, 0.0)
    Vs = 0.5 * model.params.K * stretch**2
    return T, Vg + Vs


def test_mass_matrix_is_symmetric_positive_definite():
    model = make_model()
    lhs = model.kane_terms(0.0, random_x(50, 1)).lhs()
    np.testing.assert_allclose(lhs, np.swapaxes(lhs, -1, -2), rtol=0, atol=1e-13 * np.abs(lhs).max())
    assert np.all(np.linalg.eigvalsh(lhs) > 0)


def test_block_matrices_have_the_papers_shapes():
    terms = make_model().kane_terms(0.0, random_x(4, 2))
    assert terms.Omega.shape == terms.V.shape == (4, 9, 12)
    for m in (terms.m, terms.I, terms.m_dot, terms.I_dot):
        assert m.shape == (4, 9, 9)
    for v in (terms.omega, terms.v, terms.alpha_r, terms.a_r, terms.F, terms.M):
        assert v.shape == (4, 9)
    assert terms.lhs().shape == (4, 12, 12) and terms.rhs().shape == (4, 12)
    # lhs of the block form equals the dense products of Eq. 3
    dense = (np.swapaxes(terms.Omega, -1, -2) @ terms.I @ terms.Omega
             + np.swapaxes(terms.V, -1, -2) @ terms.m @ terms.V)
    np.testing.assert_allclose(terms.lhs(), dense, rtol=0, atol=1e-13 * np.abs(dense).max())


def test_backends_agree_on_lhs_and_rhs():
    if kinematics.build_library() is None:
        pytest.skip("no C compiler")
    x = random_x(100, 3)
    a = make_model("numpy").kane_terms(0.0, x)
    b = make_model("c").kane_terms(0.0, x)
    for f in ("lhs", "rhs"):
        A, B = getattr(a, f)(), getattr(b, f)()
        err = np.abs(A - B).max() / np.abs(A).max()
        assert err < 1e-12, f"{f}: backends differ by {err:.1e} (relative to the largest entry)"
    # the whole right-hand side: two solves, each within solve_budget of the exact u_dot
    c, n = make_model("c").rhs(0.0, x[0]), make_model("numpy").rhs(0.0, x[0])
    assert np.abs(c - n).max() <= 2 * solve_budget(a)[0] * np.abs(n).max()


def test_batched_rhs_equals_single_state_rhs():
    model = make_model()
    x = random_x(5, 4)
    batch = model.rhs(0.0, x)
    budget = 2 * solve_budget(model.kane_terms(0.0, x))  # batched and single kernels, solves
    for i in range(5):
        one = model.rhs(0.0, x[i])
        assert np.abs(batch[i] - one).max() <= budget[i] * np.abs(one).max()


def test_at_rest_with_slack_free_riser_everything_falls_at_g():
    """No support, no tension: u_dot = -g on dx0 and zero elsewhere (rounding: solve_budget)."""
    model = make_model()
    x = model.initial_state()
    x[:8] = 0.0
    x[12:] = 0.0
    x[INDEX["L_riser"]] = model.params.L0
    udot = model.rhs(0.0, x)[N_DOF:]
    expect = np.zeros(12)
    expect[INDEX["dx0"] - N_DOF] = -model.params.g
    np.testing.assert_allclose(udot, expect, rtol=0,
                               atol=solve_budget(model.kane_terms(0.0, x)) * model.params.g)


def test_without_the_spring_the_mass_centre_falls_at_exactly_g():
    model = make_model()
    model.params = dataclasses.replace(model.params, K=0.0, zeta=0.0)
    x = random_x(20, 5)
    terms = model.kane_terms(0.0, x)
    udot = terms.solve()
    a = (np.einsum("...in,...n->...i", terms.V, udot) + terms.a_r).reshape(20, 3, 3)
    acm = np.einsum("nk,nki->ni", terms.mass, a) / terms.mass.sum(-1)[:, None]
    # u_dot to solve_budget of its largest entry; a = V u_dot + a_r sums ~12 terms of that size
    err = np.abs(acm - [-model.params.g, 0, 0]).max(axis=1)
    scale = np.abs(udot).max(axis=1) * np.abs(terms.V).max(axis=(1, 2)) * 12
    assert np.all(err <= solve_budget(terms) * scale), err


def test_energy_is_conserved_without_damping():
    """zeta = 0, m2 = 1e-6 kg: T + V constant over 20 s (DOP853, rtol 1e-12) within the
    integration's worst-case error (conftest.integration_error_bound: ~4e-8 of the kinetic
    energy). NOTES.md: the rod model's missing stretching energy, m2 L dL |omega_perp|^2 / 12,
    is ~1e-15 of that here."""
    model = make_model(damping=0.0, mass=1e-6, tension_only=False)
    x0 = model.initial_state()
    x0[:8] = np.radians([20, 10, -15, 8, -6, 12, 9, -7])
    x0[12:20] = np.radians([3, -2, 4, 5, -3, 6, 4, -5])
    x0[INDEX["dy0"]], x0[INDEX["dz0"]] = 3.0, -2.0
    x0[INDEX["L_riser"]] = model.params.L0 + 0.05
    x0[INDEX["dL_riser"]] = 0.1
    sol = solve_ivp(model.rhs, (0, 20), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=False, t_eval=np.linspace(0, 20, 201))
    assert sol.success, sol.message
    T, V = energy(model, sol.y.T)
    E = T + V
    drift = np.abs(E - E[0]).max() / T.max()
    tol = integration_error_bound(lambda y: float(sum(energy(model, y))), sol.y.T, sol.nfev,
                                  1e-12, 1e-12) / T.max()
    assert drift < tol, f"energy drift {drift:.2e} of the kinetic energy scale (budget {tol:.1e})"


def test_rk4_global_error_falls_sixteenfold_when_the_step_halves():
    model = make_model(tension_only=False)
    x0 = model.initial_state()
    x0[:8] = np.radians([20, 5, -5, 8, -6, 12, 9, -7])
    x0[INDEX["L_riser"]] = model.params.L0 + 0.2
    t_end = 1.0
    ref = solve_ivp(model.rhs, (0, t_end), x0, method="DOP853", rtol=1e-13, atol=1e-12).y[:, -1]
    errs = []
    for dt in (0.004, 0.002):  # omega dt <= 0.12 for the riser mode (28.6 rad/s): asymptotic regime
        sol = prps.integration.integrate.rk4(model.rhs, x0, t_end, dt)
        assert sol.t[-1] == pytest.approx(t_end, abs=1e-12)
        errs.append(np.abs(sol.x[-1] - ref).max())
    ratio = errs[0] / errs[1]
    print(f"rk4 error ratio {ratio:.3f}")
    assert 14.0 < ratio < 18.0, f"error ratio {ratio:.2f} for dt 0.004 -> 0.002 (4th order: 16)"


def test_many_trajectories_stepped_together_equal_each_one_alone():
    """rk4_many on a batch equals rk4 on each row (same steps); each lands on its own."""
    model = make_model()
    X0 = np.tile(model.initial_state(), (3, 1))
    X0[:, 8] = [40.0, 60.0, 80.0]  # different altitudes: they land at different times
    X0[:, 0] = np.radians([5.0, 10.0, 15.0])
    sol = prps.integration.integrate.rk4_many(model.rhs, X0, 10.0, 0.01, INDEX["x0"])
    assert list(sol.status) == ["event"] * 3 and np.all(np.diff(sol.t_end) > 0)
    for i in range(3):
        one = prps.integration.integrate.rk4(model.rhs, X0[i], 10.0, 0.01, [prps.integration.simulation.SPLASHDOWN])
        assert one.t[-1] == pytest.approx(sol.t_end[i], abs=1e-9)
        np.testing.assert_allclose(sol.x_end[i], one.x[-1], rtol=1e-7, atol=1e-7)


# ----- the generated assembly of Eq. 3 (prps_generated/kane.c), used by the C backend ------------
def _kane_c():
    """prps_generated/kane.c compiled with a driver that evaluates the kinematics kernel first."""
    import ctypes
    from importlib import resources

    gen = resources.files("prps_generated")
    src = (gen.joinpath("kinematics.c").read_text() + "\n" + gen.joinpath("kane.c").read_text()
           + """
void kane_eval(const double *q, const double *u, const double *p, const double *inertia,
               const double *mass, const double *moment, const double *force, double *A,
               double *b)
{
    double o[PRPS_KIN_NOUT];
    prps_kinematics_000(1, q, u, p, 0, 0, 0, o);
    prps_mass_matrix(o, inertia, mass, A);
    prps_generalized_forces(o, moment, force, b);
}
""")
    path = kinematics.compile_cached(src, "test_kane", ["-O2", "-fPIC", "-shared", "-std=c99"])
    if path is None:
        pytest.skip("no C compiler")
    f = ctypes.CDLL(str(path)).kane_eval
    f.argtypes = [ctypes.c_void_p] * 9
    f.restype = None
    return f


def test_generated_assembly_equals_the_dense_products():
    """kane.c's unrolled Omega^T [I] Omega + V^T [m] V and Omega^T M + V^T F (structural zeros
    dropped symbolically) equal kane.mass_matrix's einsums and the dense products, at 1e-12 of
    each result's largest entry (the same sums, in another order: rounding only), for random
    states, symmetric positive definite inertias and random loads."""
    f = _kane_c()
    rng = np.random.default_rng(11)
    kern = kinematics.kernel("numpy")
    for _ in range(50):
        q, u = rng.uniform(-1.2, 1.2, 12), rng.uniform(-2, 2, 12)
        q[11] = rng.uniform(5, 40)
        p = np.concatenate([rng.uniform(-30, 30, 3), rng.uniform(1, 80, len(P_NAMES) - 3)])
        R = [np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(3)]
        inertia = np.array([r @ np.diag(rng.uniform(1, 1e6, 3)) @ r.T for r in R])
        mass = rng.uniform(1, 7e4, 3)
        moment, force = rng.normal(0, 1e5, 9), rng.normal(0, 1e5, 9)
        A, b = np.empty(144), np.empty(12)
        args = [np.ascontiguousarray(a, dtype=float) for a in (q, u, p, inertia, mass, moment,
                                                                force)]
        f(*(a.ctypes.data for a in args), A.ctypes.data, b.ctypes.data)
        k = kern(q, u, p)
        A_ref = prps.mechanics.kane.mass_matrix(k.Omega, k.V, mass, inertia)
        b_ref = k.Omega.T @ moment + k.V.T @ force
        assert np.max(np.abs(A.reshape(12, 12) - A_ref)) <= 1e-12 * np.max(np.abs(A_ref))
        assert np.max(np.abs(b - b_ref)) <= 1e-12 * np.max(np.abs(b_ref))


# ----- the generated L D L^T solve of Eq. 3 (prps_generated/kane.c, codegen.emit.ldl_c) ----------
def _ldl_c():
    """kane.c's prps_ldl_solve and its vector twin on 2 lanes, behind one C entry point."""
    import ctypes
    from importlib import resources

    gen = resources.files("prps_generated")
    src = ("#define PRPS_W 2\ntypedef double prps_vd __attribute__((vector_size(16)));\n"
           "#define PRPS_VD prps_vd\n" + gen.joinpath("kinematics.c").read_text() + "\n"
           + gen.joinpath("kane.c").read_text() + """
/* two systems (A 2 x 144, b 2 x 12): by the scalar solve into xs, by the vector one into xv */
void ldl_eval(const double *A, const double *b, double *xs, double *xv, int *status)
{
    PRPS_VD Av[144], bv[12];
    prps_vl bad;
    for (int l = 0; l < 2; ++l) {
        for (int i = 0; i < 12; ++i) xs[12 * l + i] = b[12 * l + i], bv[i][l] = b[12 * l + i];
        for (int i = 0; i < 144; ++i) Av[i][l] = A[144 * l + i];
        status[l] = prps_ldl_solve(A + 144 * l, xs + 12 * l);
    }
    prps_ldl_solve_v(Av, bv, &bad);
    for (int l = 0; l < 2; ++l) {
        status[2 + l] = bad[l] != 0;
        for (int i = 0; i < 12; ++i) xv[12 * l + i] = bv[i][l];
    }
}
""")
    path = kinematics.compile_cached(src, "test_ldl", ["-O2", "-fPIC", "-shared", "-std=gnu99"])
    if path is None:
        pytest.skip("no C compiler")
    f = ctypes.CDLL(str(path)).ldl_eval
    f.argtypes = [ctypes.c_void_p] * 5
    f.restype = None

    def solve(A, b):
        A, b = np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(b, dtype=float)
        xs, xv, st = np.empty((2, 12)), np.empty((2, 12)), np.empty(4, dtype=np.intc)
        f(A.ctypes.data, b.ctypes.data, xs.ctypes.data, xv.ctypes.data, st.ctypes.data)
        return xs, xv, st

    return solve


def test_ldl_solve_matches_numpy():
    """The generated L D L^T solve of a symmetric positive definite 12 x 12 system equals LAPACK's
    (numpy.linalg.solve) to its forward-error bound, 50 n eps cond(A) (Golub and Van Loan,
    Matrix Computations, 4th ed., Sec. 4.2: backward stable without pivoting), over matrices
    with condition numbers up to 1e8; the vector twin equals the scalar solve bit for bit; a
    singular (positive semi-definite) matrix is reported, by both, and only in its lane."""
    solve = _ldl_c()
    rng = np.random.default_rng(5)
    eps = np.finfo(float).eps
    for k in range(60):
        A, b = np.empty((2, 12, 12)), rng.normal(0, 1e3, (2, 12))
        for lane in range(2):
            Q = np.linalg.qr(rng.normal(size=(12, 12)))[0]
            A[lane] = Q @ np.diag(np.logspace(0, rng.uniform(0, 8), 12) * rng.uniform(1, 1e5)) @ Q.T
            A[lane] = (A[lane] + A[lane].T) / 2
        xs, xv, st = solve(A.reshape(2, 144), b)
        assert not st.any()
        np.testing.assert_array_equal(xs, xv)
        for lane in range(2):
            ref = np.linalg.solve(A[lane], b[lane])
            bound = 50 * 12 * eps * np.linalg.cond(A[lane])
            assert np.max(np.abs(xs[lane] - ref)) <= bound * np.max(np.abs(ref)), (k, lane)
    A[0] = np.diag([1.0] * 5 + [0.0] + [1.0] * 6)  # singular: pivot 5 is exactly 0
    xs, xv, st = solve(A.reshape(2, 144), b)
    assert st.tolist() == [1, 0, 1, 0]
    np.testing.assert_array_equal(xs[1], xv[1])
    A[0] = np.diag([1.0] * 5 + [np.nan] + [1.0] * 6)  # a NaN pivot goes on: NaN out, not singular
    xs, xv, st = solve(A.reshape(2, 144), b)
    assert st.tolist() == [0, 0, 0, 0] and np.isnan(xs[0]).any() and np.isnan(xv[0]).any()
