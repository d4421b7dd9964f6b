"""prps.mechanics.parameters: the lookups' tables the C driver reads, against the models they pack.

The C driver (``csrc/prps_rhs.c``: ``cell``, ``density``, ``wind``) reads every lookup as cells
of five doubles, an origin u_i and four coefficients of t = u - u_i. These tests read the packed
cells by that documented rule, written out here in NumPy, and compare with the runtime's own
models (``prps.models.atmosphere``, ``prps.models.wind``), so that a packing error is named
here rather than as a difference in dx; then the C lookups themselves, compiled with a small
harness, against the same models (tests/test_fastrhs.py checks them again end to end, in dx).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from conftest import CASES

import prps
from prps.mechanics import fastrhs, kinematics, parameters
from prps.models.atmosphere import isa

END_TO_END = CASES / "end_to_end.toml"


def _cell(cells: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The cell of each u: the last whose origin is <= u, the first below them all."""
    return np.maximum(np.searchsorted(cells[:, 0], u, side="right") - 1, 0)


def _model(overrides):
    return prps.Model(prps.load_case(END_TO_END, overrides))


def _density_of_cells(model, h):
    """rho, rho', rho'' from the packed atmosphere, by the rule in prps_rhs.c's density."""
    atm = model.atmosphere
    cells = parameters.atmosphere_table(model).reshape(-1, 5)
    if isinstance(atm, prps.models.atmosphere.GridAtmosphere):
        r = atm.earth_radius_m
        u = (atm._kr * h / (r + h) - atm.H0_m) * atm._inv_dH  # H = (g_s/g0) r h/(r + h)
        du = atm._inv_dH * atm.gravity_ratio * (r / (r + h)) ** 2
        d2u = -2.0 * du / (r + h)
        n = cells.shape[0] - 2
        i = np.where(u < 0, 0, np.where(u < n, np.floor(np.maximum(u, 0)) + 1, n + 1)).astype(int)
        assert np.array_equal(i, _cell(cells, u))  # the O(1) index is the bisection's
    else:
        u, du, d2u, i = h, 1.0, 0.0, _cell(cells, h)
    o, c0, c1, c2, c3 = cells[i].T
    t = u - o
    rho = np.exp(c0 + t * (c1 + t * (c2 + t * c3)))
    Ft, Ftt = c1 + t * (2 * c2 + 3 * t * c3), 2 * c2 + 6 * c3 * t
    return rho, rho * Ft * du, rho * ((Ft * du) ** 2 + Ftt * du**2 + Ft * d2u)


# altitudes inside, on the nodes of, and beyond the tables (ISA's grid ends at 81 km geometric)
H = np.concatenate([np.linspace(-6000.0, 95000.0, 2001), np.arange(-1000.0, 4001.0, 250.0)])


def _atmosphere_overrides(kind, tmp_path):
    overrides = {"environment": {"atmosphere": kind}}
    if kind == "constant":
        overrides["environment"]["density"] = 1.1
    if kind == "table":
        levels = np.array([-500.0, 0.0, 700.0, 1500.0, 2200.0, 3000.0, 4000.0])
        csv = tmp_path / "atm.csv"
        csv.write_text("altitude_m,density_kg_m3\n" + "".join(
            f"{float(a)!r},{isa().density(float(a))!r}\n" for a in levels))
        overrides["environment"]["atmosphere_table"] = str(csv)
    return overrides


@pytest.mark.parametrize("kind", ["isa", "itra", "table"])
def test_atmosphere_cells_reproduce_the_model(kind, tmp_path):
    """Density and its two altitude derivatives from the cells equal the atmosphere's own to
    rounding: the same formulas, associated differently (a few ulps of ln rho, times |ln rho|
    <= 15 inside the tables and <= 40 at the ends of H: 1e-13 relative, 1e-12 for rho'' whose
    terms nearly cancel where the lapse rate changes)."""
    model = _model(_atmosphere_overrides(kind, tmp_path))
    got = _density_of_cells(model, H)
    want = model.atmosphere.density_derivatives(H)
    for g, w, tol in zip(got, want, (1e-13, 1e-13, 1e-12), strict=True):
        np.testing.assert_allclose(g, w, rtol=tol, atol=0.0)


def test_constant_atmosphere_has_no_cells():
    model = _model({"environment": {"atmosphere": "constant", "density": 1.1}})
    assert model.flags[list(prps.mechanics.parameters.table.FLAGS).index("atm_n")] == 0
    assert model.P[parameters.table.PARAMS["rho_constant"][0]] == 1.1


@pytest.mark.parametrize("levels", [
    {"altitude": [0.0, 400.0, 1200.0, 2500.0], "east": [2.0, 6.0, 9.0, 14.0],
     "north": [-1.0, 1.5, 2.5, 1.0]},
    # uneven levels, a close pair, falling winds
    {"altitude": [150.0, 151.5, 3000.0], "east": [4.0, -7.25, -0.1], "north": [-3.0, 0.3, 12.0]},
])
def test_wind_cells_are_numpy_interp_bit_for_bit(levels):
    """East and north from the cells, c0 + (h - h_i) c1, are numpy.interp's
    slope (x - xp[j]) + fp[j] with the same slope, so equal to the bit: on the levels, between
    them, below and above (held), and NaN for NaN."""
    model = _model({"wind": levels})
    cells = parameters.wind_table(model).reshape(-1, 5)
    assert model.flags[list(parameters.table.FLAGS).index("wind_n")] == cells.shape[0]
    h = np.concatenate([np.linspace(-800.0, 3500.0, 4001), levels["altitude"], [np.nan]])
    c = cells[_cell(cells, h)]
    east, north = c[:, 1] + (h - c[:, 0]) * c[:, 2], c[:, 3] + (h - c[:, 0]) * c[:, 4]
    want_east, want_north = model.wind.enu(h)
    np.testing.assert_array_equal(east, want_east)
    np.testing.assert_array_equal(north, want_north)


def test_calm_wind_has_no_cells():
    model = _model({"wind": {"altitude": [], "east": [], "north": []}})
    assert model.flags[list(parameters.table.FLAGS).index("wind_n")] == 0


# ----- the C lookups themselves --------------------------------------------------------------
HARNESS = r"""
/* tests/test_parameters.py: the driver's lookups at n altitudes, (rho, rho', rho'', wind N) */
void prps_test_lookups(const double *P, const long *F, const double *atm, const double *wc,
                       long n, const double *h, double *out)
{
    prps_ctx c = {.P = P, .F = F, .atm = atm, .wind = wc};
    for (long i = 0; i < n; ++i) {
        out[6 * i] = density(&c, h[i], out + 6 * i + 1, out + 6 * i + 2);
        wind(&c, h[i], out + 6 * i + 3);
    }
}
"""


@pytest.fixture(scope="module")
def c_lookups():
    """The driver's translation unit (fastrhs.source) with the harness, compiled as the
    extension is (its flags, two-double vectors)."""
    flags = [f for f in fastrhs._FLAGS if f != "-O3"] + ["-O1"]  # the kernels are not called
    path = kinematics.compile_cached(fastrhs.source(2) + HARNESS, "prps_lookup_test", flags)
    if path is None:
        pytest.skip("no C compiler")
    f = ctypes.CDLL(str(path)).prps_test_lookups
    f.restype = None

    def lookups(model, h):
        P, F = parameters.pack(model)
        arrays = [np.ascontiguousarray(P), np.ascontiguousarray(F.astype(np.dtype("l"))),
                  parameters.atmosphere_table(model), parameters.wind_table(model)]
        h = np.ascontiguousarray(h, dtype=float)
        out = np.empty((h.size, 6))
        f(*(a.ctypes.data_as(ctypes.c_void_p) for a in arrays), ctypes.c_long(h.size),
          h.ctypes.data_as(ctypes.c_void_p), out.ctypes.data_as(ctypes.c_void_p))
        return out

    return lookups


@pytest.mark.parametrize("kind", ["isa", "itra", "table", "constant"])
def test_c_density_equals_the_atmosphere_model(c_lookups, kind, tmp_path):
    """The C density and its two derivatives against prps.models.atmosphere, to rounding (the
    tolerances of test_atmosphere_cells_reproduce_the_model, for the same reason)."""
    model = _model(_atmosphere_overrides(kind, tmp_path))
    out = c_lookups(model, np.r_[H, np.nan])
    want = model.atmosphere.density_derivatives(np.r_[H, np.nan])
    if kind == "constant":  # Model.density_jet's convention: no gradient
        want = (want[0], np.zeros_like(want[0]), np.zeros_like(want[0]))
    for k, (w, tol) in enumerate(zip(want, (1e-13, 1e-13, 1e-12), strict=True)):
        np.testing.assert_allclose(out[:-1, k], w[:-1], rtol=tol, atol=0.0)
    assert kind == "constant" or np.all(np.isnan(out[-1, :3]))  # NaN in, NaN out


@pytest.mark.parametrize("levels", [
    {"altitude": [0.0, 400.0, 1200.0, 2500.0], "east": [2.0, 6.0, 9.0, 14.0],
     "north": [-1.0, 1.5, 2.5, 1.0]},
    {"altitude": [150.0, 151.5, 3000.0], "east": [4.0, -7.25, -0.1], "north": [-3.0, 0.3, 12.0]},
    {"altitude": [], "east": [], "north": []},
])
def test_c_wind_equals_the_wind_model(c_lookups, levels):
    """The C wind in N against prps.models.wind (numpy.interp, then turned by psi_L = 35 deg):
    the same operations on the same numbers, so equal to the bit."""
    model = _model({"wind": levels, "environment": {"launch_azimuth_deg": 35.0}})
    h = np.concatenate([np.linspace(-800.0, 3500.0, 4001), levels["altitude"]])
    np.testing.assert_array_equal(c_lookups(model, h)[:, 3:], model.wind.velocity(h))
