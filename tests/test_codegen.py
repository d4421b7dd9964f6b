"""Tier 1: symbolic identities of the derivation, and the generator's determinism."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

sp = pytest.importorskip("sympy")

from conftest import ROOT  # noqa: E402

from codegen.derive import gamma_matrix, sequence_dcm, vee  # noqa: E402

a, b, c = sp.symbols("a b c", real=True)


@pytest.mark.parametrize("seq", ["YZX", "YZ", "YXZ", "XYZ", "ZYX"])
def test_dcm_is_orthonormal(seq):
    angles = [a, b, c][: len(seq)]
    C = sequence_dcm(seq, angles)
    assert sp.simplify(C * C.T - sp.eye(3)) == sp.zeros(3, 3)
    assert sp.simplify(C.det() - 1) == 0


def test_dcm_rejects_bad_sequence():
    with pytest.raises(ValueError, match="bad Euler sequence 'YQ'"):
        sequence_dcm("YQ", [a, b])


@pytest.mark.parametrize("seq", ["YZX", "YZ", "ZY", "YXZ", "XYZ", "ZYX"])
def test_gamma_is_the_angular_velocity_of_the_dcm(seq):
    """Gamma (the rotated axes of codegen.derive.gamma_matrix) against its definition: for
    C = child_C_parent, [w x] = -C_dot C^T, and Gamma = dw/d(rates) (Eq. 6; docs/derivation.md)."""
    angles = [a, b, c][: len(seq)]
    rates = sp.symbols(f"r0:{len(seq)}", real=True)
    C = sequence_dcm(seq, angles)
    C_dot = sum((C.diff(x) * r for x, r in zip(angles, rates, strict=True)), sp.zeros(3, 3))
    S = (-C_dot * C.T).applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
    assert (S + S.T).is_zero_matrix  # skew, so that w is all of it
    assert (vee(S).jacobian(rates) - gamma_matrix(seq, angles)).applyfunc(sp.expand).is_zero_matrix


def test_gammas_are_the_papers_eq6(derivation):
    """Eq. 6, as printed (its Gamma_2 and Gamma_3 survived the conversion)."""
    th, ps = sp.symbols("psi_riser", real=True), sp.Symbol("psi_par", real=True)
    ph = sp.Symbol("phi_par", real=True)
    gamma2 = sp.Matrix([[sp.sin(th), 0], [sp.cos(th), 0], [0, 1]])
    gamma3 = sp.Matrix([[sp.cos(ph) * sp.sin(ps), sp.cos(ps), 0],
                        [sp.cos(ph) * sp.cos(ps), -sp.sin(ps), 0],
                        [-sp.sin(ph), 0, 1]])
    assert sp.simplify(derivation.gammas["B2"] - gamma2) == sp.zeros(3, 2)
    assert sp.simplify(derivation.gammas["B3"] - gamma3) == sp.zeros(3, 3)


def test_root_kinematic_equations_invert_gamma1(derivation):
    """Y-Z-X Euler-angle rates from body rates: Gamma_1 * qdot_root = omega_1."""
    qd = derivation.outputs["qdot"][:3, 0]
    w = sp.Matrix(derivation.u[:3])
    assert sp.simplify(derivation.gammas["B1"] * qd - w) == sp.zeros(3, 1)


def test_omega_block_structure_matches_notes(derivation):
    """NOTES.md on Eq. 8: rows of B2 are [B2_C_B1, Gamma_2, 0, 0, 0], of B3
    [B3_C_B1, B3_C_B2 Gamma_2, Gamma_3, 0, 0] (column blocks 3, 2, 3, 3, 1)."""
    q = {s.name: s for s in derivation.q}
    Om = derivation.substituted("Omega")
    C21 = sequence_dcm("YZ", [q["theta_riser"], q["psi_riser"]])
    C32 = sequence_dcm("YXZ", [q["theta_par"], q["phi_par"], q["psi_par"]])
    G2, G3 = derivation.gammas["B2"], derivation.gammas["B3"]
    expect = sp.zeros(9, 12)
    expect[0:3, 0:3] = sp.eye(3)
    expect[3:6, 0:3], expect[3:6, 3:5] = C21, G2
    expect[6:9, 0:3], expect[6:9, 3:5], expect[6:9, 5:8] = C32 * C21, C32 * G2, G3
    assert sp.simplify(Om - expect) == sp.zeros(9, 12)


def test_V_of_payload_and_riser_length_columns(derivation):
    """Eq. 15: v(O1) = v_1; dL moves O2 by L2cm_L x_B2 (1/2 in flight: the paper's mid-length;
    0 while deploying: the line's material at rest in B2) and O3 by x_B2 (V's last column)."""
    V = derivation.substituted("V")
    C = derivation.substituted("C_NB")
    assert V[0:3, 8:11] == sp.eye(3) and V[0:3, [0, 1, 2, 3, 4, 5, 6, 7, 11]] == sp.zeros(3, 9)
    x_b2 = C[3:6, 0]
    L2cm_L = next(s for s in derivation.params if s.name == "L2cm_L")
    assert sp.simplify(V[3:6, 11] - L2cm_L * x_b2) == sp.zeros(3, 1)
    assert sp.simplify(V[6:9, 11] - x_b2) == sp.zeros(3, 1)


def test_every_output_uses_declared_symbols_only(derivation):
    declared = set(derivation.q) | set(derivation.u) | set(derivation.params)
    for name in derivation.outputs:
        assert derivation.substituted(name).free_symbols <= declared, name


def test_generation_is_deterministic_and_committed_kernels_are_fresh(tmp_path):
    """`make generate` output equals what is committed (SymPy's test_known_facts idea)."""
    env = dict(os.environ, PYTHONHASHSEED="1")  # the generator must pin this itself
    for out in (tmp_path / "a", tmp_path / "b"):
        subprocess.run([sys.executable, "-m", "codegen", str(out)], cwd=ROOT, env=env, check=True,
                       capture_output=True)
    committed = ROOT / "src" / "prps_generated"
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f"{f.name} not deterministic"
        assert f.read_bytes() == (committed / f.name).read_bytes(), (
            f"src/prps_generated/{f.name} is stale: run `make generate`")


def test_generated_headers_say_where_they_came_from():
    for f in (ROOT / "src" / "prps_generated").iterdir():
        if f.suffix in (".py", ".c"):
            head = f.read_text().splitlines()[:3]
            assert "Do NOT edit" in head[0] and "make generate" in head[1], f.name
            assert f"SymPy {sp.__version__}" in head[2] and "sha256" in head[2], f.name


def test_missing_argument_is_named():
    from codegen.derive import derive
    from codegen.emit import kernel_source
    from codegen.system import PRPS, Body, System

    bad = System(bodies=(PRPS.bodies[0], Body(
        name="B2", cg="O2", parent="B1", sequence="Y", angles=("t2",), speeds=("w2",),
        joint="J1", joint_from_parent_cg=("0", "0", "0"), cg_from_joint=("ell", "0", "0"))),
        root_position=PRPS.root_position, root_velocity=PRPS.root_velocity, prismatic=(),
        parameters=())
    with pytest.raises(ValueError, match="'ell'"):
        kernel_source(derive(bad))
