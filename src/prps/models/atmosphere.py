"""Atmosphere models: density, pressure, temperature and speed of sound.

Every model maps *geometric* altitude ``h`` [m] above mean sea level to air
properties in SI units.  Four kinds are available (see :func:`make_atmosphere`):

``"isa"``
    The ICAO standard atmosphere (ICAO Doc 7488/3, 1993), tabulated once from
    the PyPI library ``ambiance`` (imported lazily, only when this model is
    built) and interpolated.
``"itra"``
    The International Tropical Reference Atmosphere (Ananthasayanam and
    Narasimha, Adv. Space Res. 7(10) 117-131, 1987), built here from its
    temperature nodes by integrating the hydrostatic equation exactly.
``"constant"``
    Constant density, zero gradient (for tests and quick estimates).
``"table"``
    A user CSV table ``altitude_m,density_kg_m3[,temperature_K][,pressure_Pa]``.

Interpolation of the ISA and ITRA models
----------------------------------------
Both are tabulated on a uniform grid in *geopotential* altitude ``H`` with
spacing ``dH = 10 m`` and evaluated by cubic Hermite interpolation of
``ln(rho)`` and ``ln(p)`` using the exact slopes ``d ln p/dH = -g0/(R T)`` and
``d ln rho/dH = -g0/(R T) - (dT/dH)/T``; ``T`` is linear in ``H`` inside each
cell, so its linear interpolation is exact.  The spacing is chosen because

* every layer base of ISA (multiples of 1 km) and every ITRA node (multiples
  of 1 km and 84.69 km) falls on a grid node, so no cell straddles a kink of
  the temperature profile;
* the Hermite error bound ``dH**4/384 * max|F''''|``, with
  ``|F''''| <= 6 |g0/(R beta) + 1| beta**4 / T**4 <= 3e-17 m**-4`` (largest
  for the -6.5 K/km layers near 200 K), is below ``1e-15`` relative: the
  table reproduces its source to rounding.  Measured against ``ambiance`` at
  20 000 random altitudes plus every node, the maximum relative error is
  ``8e-15`` (density), ``9e-15`` (pressure) and ``6e-16`` (temperature,
  speed of sound); ``test_isa_interpolation_error_vs_ambiance`` asserts
  ``< 1e-10``;
* the table stays small: 8 500 cells, built once in about 20 ms and cached.

``ambiance`` evaluates each ICAO layer from the base pressure printed in the
standard (6 significant figures), so its pressure and density jump by up to
4.1e-6 relative at the layer boundaries (largest at 47 km).  The table
reproduces these jumps (each cell uses the values of the layer it lies in)
rather than hiding a 4e-6 deviation from the reference library.

Evaluation cost, measured on the 2-core development machine (Python 3.11,
numpy 2.4; the ranges reflect machine load).  A Python ``float`` takes a
pure-Python path (``math``, ``bisect``): ``density`` 0.5-0.85 us,
``density_and_gradient`` 0.7-1.1 us, ``density_derivatives`` about 1.05 us,
``properties`` 1.4-2.3 us.  An array of 4096 altitudes takes 70-110, 75-110,
about 120 and 135-210 us respectively (17-50 ns per altitude).  The
``ambiance`` call this replaces costs 220-370 us for a single altitude.

Outside the tabulated range
---------------------------
No model raises for an out-of-range altitude (an integrator may probe one).
ISA/ITRA: ``ln rho`` and ``ln p`` continue linearly in ``H`` with their end
slopes (exponential extrapolation with the end scale heights; value and slope
are continuous) and ``T = p/(rho R)``.  CSV tables: ``ln rho`` (and ``ln p``)
continue with the slope of the first/last segment, ``T`` is held at its end
value.  ``valid_range`` gives the tabulated geometric range.

Shapes and types
----------------
A Python ``int`` or ``float`` (including ``numpy.float64``) returns Python
floats; anything else is converted with ``numpy.asarray(h, dtype=float)`` and
returns arrays of the same shape, including ``()``.  NaN altitudes give NaN.
"""

from __future__ import annotations

import bisect
import math
import os
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cache
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "EARTH_RADIUS_M",
    "G0_M_S2",
    "GAMMA_AIR",
    "GRID_SPACING_M",
    "ITRA_SEA_LEVEL_PRESSURE_PA",
    "ITRA_SURFACE_GRAVITY_M_S2",
    "KINDS",
    "R_AIR_J_KG_K",
    "Atmosphere",
    "AtmosphereProperties",
    "ConstantAtmosphere",
    "GridAtmosphere",
    "TableAtmosphere",
    "constant",
    "from_table",
    "hydrostatic",
    "isa",
    "itra",
    "make_atmosphere",
]

# ICAO Doc 7488/3 (1993), Table A: standard acceleration of free fall [m/s^2].
G0_M_S2 = 9.80665
# ICAO Doc 7488/3, Table A: specific gas constant of dry air [J/(kg K)].
R_AIR_J_KG_K = 287.05287
# ICAO Doc 7488/3, Table A: ratio of specific heats of air [-].
GAMMA_AIR = 1.4
# ICAO Doc 7488/3: nominal Earth radius used for geopotential altitude [m].
EARTH_RADIUS_M = 6_356_766.0
# ICAO Doc 7488/3: sea-level temperature [K] (used by constant()).
_T0_ISA_K = 288.15
# Ananthasayanam and Narasimha (1987): gravity at the Tropic of Cancer [m/s^2].
ITRA_SURFACE_GRAVITY_M_S2 = 9.78852
# Geopotential grid spacing of the ISA and ITRA tables [m] (see module notes).
GRID_SPACING_M = 10.0

#: Accepted ``kind`` values of :func:`make_atmosphere`.
KINDS = ("isa", "itra", "constant", "table")

_REQUIRED_COLUMNS = ("altitude_m", "density_kg_m3")
_OPTIONAL_COLUMNS = ("temperature_K", "pressure_Pa")

# Offset [m] used to read each ambiance layer's one-sided value at a node.
_ONE_SIDED_OFFSET_M = 1e-6


class AtmosphereProperties(NamedTuple):
    """Air properties at one or more altitudes (SI units).

    Attributes
    ----------
    temperature_K : float or numpy.ndarray or None
        Static temperature [K]; ``None`` when a CSV table gives neither
        temperature nor pressure.
    pressure_Pa : float or numpy.ndarray or None
        Static pressure [Pa]; ``None`` as for ``temperature_K``.
    density_kg_m3 : float or numpy.ndarray
        Air density [kg/m^3].
    speed_of_sound_m_s : float or numpy.ndarray or None
        Speed of sound ``sqrt(gamma R T)`` [m/s]; ``None`` without temperature.
    """

    temperature_K: Any
    pressure_Pa: Any
    density_kg_m3: Any
    speed_of_sound_m_s: Any


def _is_scalar(h: object) -> bool:
    """Return True for a Python int/float (numpy.float64 is a float)."""
    return isinstance(h, (float, int)) and not isinstance(h, bool)


def _at(h: Any, scalar, array) -> Any:
    """``scalar(float(h))`` for a Python number, else ``array`` of h as an array of ndim >= 1;
    a 0-d h gives 0-d results (an array, or each member of a tuple or named tuple)."""
    if _is_scalar(h):
        return scalar(float(h))
    a = np.asarray(h, dtype=float)
    if a.ndim:
        return array(a)
    out = array(a.reshape(1))
    if isinstance(out, np.ndarray):
        return out.reshape(())
    vals = [None if v is None else v.reshape(()) for v in out]
    return type(out)(*vals) if hasattr(out, "_fields") else tuple(vals)


@dataclass(frozen=True, eq=False)
class Atmosphere(ABC):
    """Common interface of all atmosphere models (immutable, thread-safe).

    Parameters
    ----------
    name : str
        Short label of the model, e.g. ``"isa"`` or a CSV path.

    Notes
    -----
    All methods take geometric altitude ``h`` [m].  A Python ``float`` or
    ``int`` gives Python floats (fast path); any array-like gives ``ndarray``
    results of the same shape as ``numpy.asarray(h)``.
    """

    name: str

    @property
    @abstractmethod
    def valid_range(self) -> tuple[float, float]:
        """Geometric altitude range [m] covered by data; outside: extrapolated."""

    def density(self, h: Any) -> Any:
        """Air density [kg/m^3] at geometric altitude ``h`` [m].

        Parameters
        ----------
        h : float or array_like
            Geometric altitude [m].

        Returns
        -------
        float or numpy.ndarray
            Density, a Python float for a Python scalar, else an array of the
            shape of ``h``.
        """
        return _at(h, self._density_scalar, self._density_array)

    def density_and_gradient(self, h: Any) -> tuple[Any, Any]:
        """Density and its altitude derivative.

        The gradient serves chain-rule mass rates,
        ``d(rho)/dt = d(rho)/dh * dh/dt``.

        Parameters
        ----------
        h : float or array_like
            Geometric altitude [m].

        Returns
        -------
        rho : float or numpy.ndarray
            Density [kg/m^3], shaped like ``h``.
        drho_dh : float or numpy.ndarray
            ``d(rho)/dh`` [kg/m^4], shaped like ``h``.
        """
        return _at(h, self._gradient_scalar, self._gradient_array)

    def density_derivatives(self, h: Any) -> tuple[Any, Any, Any]:
        """Density with its first and second altitude derivatives.

        For second-order mass rates:
        ``d2(rho)/dt2 = d2rho_dh2 * (dh/dt)**2 + drho_dh * d2h/dt2``.

        Parameters
        ----------
        h : float or array_like
            Geometric altitude [m].

        Returns
        -------
        rho : float or numpy.ndarray
            Density [kg/m^3], shaped like ``h``.
        drho_dh : float or numpy.ndarray
            ``d(rho)/dh`` [kg/m^4].
        d2rho_dh2 : float or numpy.ndarray
            ``d2(rho)/dh2`` [kg/m^5] of the interpolant: for CSV tables
            ``rho s**2`` within a segment (log-linear), for ISA/ITRA the
            Hermite curvature (not equal to ``drho_dh**2/rho`` there).
        """
        return _at(h, self._derivatives_scalar, self._derivatives_array)

    def properties(self, h: Any) -> AtmosphereProperties:
        """Temperature, pressure, density and speed of sound at ``h``.

        Parameters
        ----------
        h : float or array_like
            Geometric altitude [m].

        Returns
        -------
        AtmosphereProperties
            Named tuple of floats (Python scalar ``h``) or arrays shaped like
            ``h``; see the class for fields that may be ``None``.
        """
        return _at(h, self._properties_scalar, self._properties_array)

    # Each model implements the scalar (Python float) and array (ndim >= 1) paths.
    @abstractmethod
    def _density_scalar(self, h: float) -> float:
        """Density at a Python-float altitude."""

    @abstractmethod
    def _density_array(self, h: np.ndarray) -> np.ndarray:
        """Density at an array of altitudes (ndim >= 1)."""

    @abstractmethod
    def _gradient_scalar(self, h: float) -> tuple[float, float]:
        """Density and ``d(rho)/dh`` at a Python-float altitude."""

    @abstractmethod
    def _gradient_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Density and ``d(rho)/dh`` at an array of altitudes (ndim >= 1)."""

    @abstractmethod
    def _derivatives_scalar(self, h: float) -> tuple[float, float, float]:
        """Density and its first two derivatives at a Python-float altitude."""

    @abstractmethod
    def _derivatives_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Density and its first two derivatives at an array of altitudes (ndim >= 1)."""

    @abstractmethod
    def _properties_scalar(self, h: float) -> AtmosphereProperties:
        """All properties at a Python-float altitude."""

    @abstractmethod
    def _properties_array(self, h: np.ndarray) -> AtmosphereProperties:
        """All properties at an array of altitudes (ndim >= 1)."""


# ---------------------------------------------------------------------------
# Constant density
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ConstantAtmosphere(Atmosphere):
    """Constant density with zero gradient.

    Parameters
    ----------
    name : str
        Label.
    rho : float
        Density [kg/m^3], finite and > 0.
    temperature_K : float
        Temperature reported by :meth:`properties` [K]; the pressure is then
        ``rho R T`` so that the ideal-gas law holds.

    Notes
    -----
    Not hydrostatic (``dp/dh = 0``): use it for tests and order-of-magnitude
    runs only.
    """

    rho: float = 1.225
    temperature_K: float = _T0_ISA_K

    def __post_init__(self) -> None:
        """Validate and normalise the density and temperature to floats."""
        for key, label in (("rho", "density"), ("temperature_K", "temperature_K")):
            value = getattr(self, key)
            v = float(value)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"constant atmosphere: {label} must be finite and > 0, got {value!r}")
            object.__setattr__(self, key, v)

    @property
    def valid_range(self) -> tuple[float, float]:
        """Unbounded: ``(-inf, inf)``."""
        return (-math.inf, math.inf)

    def _density_scalar(self, h: float) -> float:
        """Constant density."""
        return self.rho

    def _density_array(self, h: np.ndarray) -> np.ndarray:
        """Constant density, shaped like ``h``."""
        return np.full(h.shape, self.rho)

    def _gradient_scalar(self, h: float) -> tuple[float, float]:
        """Constant density, zero gradient."""
        return self.rho, 0.0

    def _gradient_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Constant density, zero gradient, shaped like ``h``."""
        return np.full(h.shape, self.rho), np.zeros(h.shape)

    def _derivatives_scalar(self, h: float) -> tuple[float, float, float]:
        """Constant density, zero derivatives."""
        return self.rho, 0.0, 0.0

    def _derivatives_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Constant density, zero derivatives, shaped like ``h``."""
        return np.full(h.shape, self.rho), np.zeros(h.shape), np.zeros(h.shape)

    def _constants(self) -> tuple[float, float, float, float]:
        """``(T, p, rho, a)`` of this model."""
        T = self.temperature_K
        # Ideal-gas law p = rho R T (ICAO Doc 7488/3).
        p = self.rho * R_AIR_J_KG_K * T
        # Speed of sound a = sqrt(gamma R T) (ICAO Doc 7488/3).
        a = math.sqrt(GAMMA_AIR * R_AIR_J_KG_K * T)
        return T, p, self.rho, a

    def _properties_scalar(self, h: float) -> AtmosphereProperties:
        """Constant properties."""
        return AtmosphereProperties(*self._constants())

    def _properties_array(self, h: np.ndarray) -> AtmosphereProperties:
        """Constant properties, shaped like ``h``."""
        return AtmosphereProperties(*(np.full(h.shape, v) for v in self._constants()))


# ---------------------------------------------------------------------------
# Uniform geopotential grid, cubic Hermite in ln(rho), ln(p) (ISA, ITRA)
# ---------------------------------------------------------------------------


def _hermite_coefficients(
    fL: np.ndarray, fR: np.ndarray, mL: np.ndarray, mR: np.ndarray, dH: float
) -> np.ndarray:
    """Power-basis coefficients of the cubic Hermite interpolant per cell.

    Parameters
    ----------
    fL, fR : numpy.ndarray
        Function values at the left/right end of each cell.
    mL, mR : numpy.ndarray
        Derivatives (per metre) at the left/right end of each cell.
    dH : float
        Cell width [m].

    Returns
    -------
    numpy.ndarray
        Shape ``(ncell, 4)``: ``F(t) = c0 + t (c1 + t (c2 + t c3))`` with
        ``t = (H - H_i)/dH`` in ``[0, 1]``.
    """
    # Cubic Hermite basis in power form (e.g. Burden & Faires, Numerical Analysis, sec. 3.4).
    c0 = fL
    c1 = dH * mL
    c2 = 3.0 * (fR - fL) - dH * (2.0 * mL + mR)
    c3 = 2.0 * (fL - fR) + dH * (mL + mR)
    return np.stack([c0, c1, c2, c3], axis=1)


def _cubic_scalar(cells: list, n: int, u: float) -> tuple[float, float]:
    """Evaluate a cell-wise cubic and its t-derivative at grid position ``u``.

    Parameters
    ----------
    cells : list of tuple
        ``(c0, c1, c2, c3)`` per cell.
    n : int
        Number of cells.
    u : float
        ``(H - H0)/dH``; outside ``[0, n]`` the end value and slope continue
        linearly.

    Returns
    -------
    (float, float)
        ``F`` and ``dF/dt``.
    """
    if u >= 0.0:
        if u < n:
            i = int(u)
            t = u - i
            c0, c1, c2, c3 = cells[i]
            # Horner form of F(t) and F'(t).
            return c0 + t * (c1 + t * (c2 + t * c3)), c1 + t * (2.0 * c2 + 3.0 * t * c3)
        c0, c1, c2, c3 = cells[n - 1]
        s = c1 + 2.0 * c2 + 3.0 * c3
        # Linear continuation above the table: F(1) + F'(1) (u - n).
        return c0 + c1 + c2 + c3 + s * (u - n), s
    if u != u:  # NaN
        return math.nan, math.nan
    c0, c1 = cells[0][0], cells[0][1]
    # Linear continuation below the table: F(0) + F'(0) u.
    return c0 + c1 * u, c1


def _cell_positions(u: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clamp grid positions to the table and split them into cell and offset.

    Parameters
    ----------
    u : numpy.ndarray
        Grid positions ``(H - H0)/dH``, any shape (NaN allowed).
    n : int
        Number of cells.

    Returns
    -------
    uc : numpy.ndarray
        ``u`` clamped to ``[0, n]`` (NaN stays NaN).
    i : numpy.ndarray
        Cell index in ``[0, n - 1]`` (0 for NaN, so no invalid cast).
    t : numpy.ndarray
        Offset ``uc - i`` in ``[0, 1]`` (NaN for NaN).
    """
    uc = np.clip(u, 0.0, float(n))
    # fmax maps NaN to 0, so the integer cast below never sees a NaN.
    i = np.minimum(np.fmax(uc, 0.0).astype(np.intp), n - 1)
    return uc, i, uc - i


def _cubic_array(
    coef: np.ndarray, u: np.ndarray, uc: np.ndarray, i: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised counterpart of :func:`_cubic_scalar`.

    Parameters
    ----------
    coef : numpy.ndarray
        ``(ncell, 4)`` coefficients.
    u, uc, i, t : numpy.ndarray
        Grid positions and their split from :func:`_cell_positions`.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``F`` and ``dF/dt`` shaped like ``u``.
    """
    c = coef.take(i, axis=0)
    c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    # Horner form of F(t) and F'(t).
    F = c0 + t * (c1 + t * (c2 + t * c3))
    dF = c1 + t * (2.0 * c2 + 3.0 * t * c3)
    # Linear continuation outside [0, n] with the end slope.
    F += dF * (u - uc)
    return F, dF


@dataclass(frozen=True, eq=False)
class GridAtmosphere(Atmosphere):
    """Atmosphere tabulated on a uniform geopotential grid (ISA, ITRA).

    Built by :func:`isa`, :func:`itra` or :func:`hydrostatic`; not meant to be
    constructed directly.

    Parameters
    ----------
    name : str
        Label.
    H0_m : float
        Geopotential altitude of the first node [m].
    dH_m : float
        Grid spacing [m].
    earth_radius_m : float
        Radius ``r`` of the geopotential conversion [m].
    gravity_ratio : float
        ``g_s/g0``; geopotential altitude ``H = (g_s/g0) r h/(r + h)``.
    gas_constant : float
        Specific gas constant ``R`` [J/(kg K)].
    gamma : float
        Ratio of specific heats.
    rho_coef, p_coef : numpy.ndarray
        ``(ncell, 4)`` Hermite coefficients of ``ln(rho)`` and ``ln(p)``.
    T_ends : numpy.ndarray
        ``(ncell, 2)`` temperatures at the left/right end of each cell [K].
    """

    H0_m: float = 0.0
    dH_m: float = GRID_SPACING_M
    earth_radius_m: float = EARTH_RADIUS_M
    gravity_ratio: float = 1.0
    gas_constant: float = R_AIR_J_KG_K
    gamma: float = GAMMA_AIR
    rho_coef: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)
    p_coef: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)), repr=False)
    T_ends: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)), repr=False)

    def __post_init__(self) -> None:
        """Freeze the tables and precompute the pure-Python scalar lookup lists."""
        n = self.rho_coef.shape[0]
        if n < 1 or self.p_coef.shape != (n, 4) or self.T_ends.shape != (n, 2):
            raise ValueError(f"{self.name}: inconsistent grid tables")
        set_ = object.__setattr__
        for key in ("rho_coef", "p_coef", "T_ends"):
            arr = np.ascontiguousarray(getattr(self, key), dtype=float)
            arr.setflags(write=False)
            set_(self, key, arr)
        set_(self, "_n", n)
        set_(self, "_inv_dH", 1.0 / self.dH_m)
        set_(self, "_kr", self.gravity_ratio * self.earth_radius_m)
        set_(self, "_rho_cells", [tuple(r) for r in self.rho_coef.tolist()])
        set_(self, "_p_cells", [tuple(r) for r in self.p_coef.tolist()])
        set_(self, "_T_cells", [tuple(r) for r in self.T_ends.tolist()])
        # Tabulated ends [m]: geometric h = r H/(k r - H) inverts H(h).
        Hlo, Hhi = self.H0_m, self.H0_m + n * self.dH_m
        kr = self._kr
        set_(
            self,
            "_range",
            (self.earth_radius_m * Hlo / (kr - Hlo), self.earth_radius_m * Hhi / (kr - Hhi)),
        )

    @property
    def valid_range(self) -> tuple[float, float]:
        """Geometric altitudes [m] of the first and last grid node."""
        return self._range

    # -- scalar helpers -----------------------------------------------------
    def _u_scalar(self, h: float) -> tuple[float, float]:
        """Grid position and ``dH/dh`` for a scalar geometric altitude."""
        r = self.earth_radius_m
        q = r / (r + h)
        # Geopotential altitude H = (g_s/g0) r h/(r + h) (ICAO Doc 7488/3 with g_s = g0).
        H = self._kr * h / (r + h)
        # dH/dh = (g_s/g0) (r/(r + h))^2, i.e. g(h)/g0.
        return (H - self.H0_m) * self._inv_dH, self.gravity_ratio * q * q

    def _u_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Array version of :meth:`_u_scalar`."""
        r = self.earth_radius_m
        rh = r + h
        # Geopotential altitude H = (g_s/g0) r h/(r + h) (same rounding as the scalar path).
        H = self._kr * h / rh
        q = r / rh
        # dH/dh = (g_s/g0) (r/(r + h))^2, i.e. g(h)/g0.
        return (H - self.H0_m) * self._inv_dH, self.gravity_ratio * q * q

    def _density_scalar(self, h: float) -> float:
        """Density at a Python-float altitude."""
        r = self.earth_radius_m
        # Grid position of H = (g_s/g0) r h/(r + h).
        u = (self._kr * h / (r + h) - self.H0_m) * self._inv_dH
        return math.exp(_cubic_scalar(self._rho_cells, self._n, u)[0])

    def _density_array(self, h: np.ndarray) -> np.ndarray:
        """Density at an array of altitudes."""
        u, _ = self._u_array(h)
        F, _ = _cubic_array(self.rho_coef, u, *_cell_positions(u, self._n))
        return np.exp(F)

    def _gradient_scalar(self, h: float) -> tuple[float, float]:
        """Density and ``d(rho)/dh`` at a Python-float altitude."""
        u, dHdh = self._u_scalar(h)
        F, dF = _cubic_scalar(self._rho_cells, self._n, u)
        rho = math.exp(F)
        # d rho/dh = rho (d ln rho/dt) (dt/dH) (dH/dh).
        return rho, rho * dF * self._inv_dH * dHdh

    def _gradient_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Density and ``d(rho)/dh`` at an array of altitudes."""
        u, dHdh = self._u_array(h)
        F, dF = _cubic_array(self.rho_coef, u, *_cell_positions(u, self._n))
        rho = np.exp(F)
        # d rho/dh = rho (d ln rho/dt) (dt/dH) (dH/dh).
        return rho, rho * dF * (self._inv_dH * dHdh)

    def _derivatives_scalar(self, h: float) -> tuple[float, float, float]:
        """Density and its first two derivatives at a Python-float altitude."""
        u, dHdh = self._u_scalar(h)
        n = self._n
        F, dF = _cubic_scalar(self._rho_cells, n, u)
        if 0.0 <= u < n:
            i = int(u)
            _, _, c2, c3 = self._rho_cells[i]
            # F''(t) = 2 c2 + 6 c3 t of the cubic; zero where F is continued linearly.
            d2F = 2.0 * c2 + 6.0 * c3 * (u - i)
        else:
            d2F = 0.0
        return self._chain(F, dF, d2F, h, dHdh, math.exp)

    def _derivatives_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Density and its first two derivatives at an array of altitudes."""
        u, dHdh = self._u_array(h)
        uc, i, t = _cell_positions(u, self._n)
        F, dF = _cubic_array(self.rho_coef, u, uc, i, t)
        c = self.rho_coef.take(i, axis=0)
        # F''(t) = 2 c2 + 6 c3 t of the cubic; zero where F is continued linearly.
        d2F = np.where(u == uc, 2.0 * c[..., 2] + 6.0 * c[..., 3] * t, 0.0)
        return self._chain(F, dF, d2F, h, dHdh, np.exp)

    def _chain(self, F: Any, dF: Any, d2F: Any, h: Any, dHdh: Any, exp: Any) -> tuple[Any, Any, Any]:
        """Convert ``ln rho`` and its t-derivatives to ``rho``, ``rho'``, ``rho''`` in ``h``."""
        inv = self._inv_dH
        rho = exp(F)
        # First derivative of ln rho in h: F_h = F_t (dt/dH) (dH/dh).
        Fh = dF * inv * dHdh
        # d2H/dh2 = -2 (g_s/g0) r^2/(r + h)^3 = -2 (dH/dh)/(r + h).
        H2 = -2.0 * dHdh / (self.earth_radius_m + h)
        # Second derivative of ln rho in h: F_hh = F_tt (dt/dH)^2 (dH/dh)^2 + F_t (dt/dH) H''.
        Fhh = d2F * (inv * dHdh) ** 2 + dF * inv * H2
        # rho' = rho F_h and rho'' = rho (F_h^2 + F_hh) for rho = exp(F).
        return rho, rho * Fh, rho * (Fh * Fh + Fhh)

    def _properties_scalar(self, h: float) -> AtmosphereProperties:
        """All properties at a Python-float altitude."""
        R = self.gas_constant
        u, _ = self._u_scalar(h)
        n = self._n
        rho = math.exp(_cubic_scalar(self._rho_cells, n, u)[0])
        p = math.exp(_cubic_scalar(self._p_cells, n, u)[0])
        if 0.0 <= u < n:
            i = int(u)
            TL, TR = self._T_cells[i]
            # Linear temperature inside a cell (exact: T is linear in H per layer).
            T = TL + (u - i) * (TR - TL)
        else:
            # Ideal-gas law T = p/(rho R) outside the table (NaN stays NaN).
            T = p / (rho * R)
        # Speed of sound a = sqrt(gamma R T) (ICAO Doc 7488/3).
        return AtmosphereProperties(T, p, rho, math.sqrt(self.gamma * R * T))

    def _properties_array(self, h: np.ndarray) -> AtmosphereProperties:
        """All properties at an array of altitudes."""
        R = self.gas_constant
        u, _ = self._u_array(h)
        uc, i, t = _cell_positions(u, self._n)
        rho = np.exp(_cubic_array(self.rho_coef, u, uc, i, t)[0])
        p = np.exp(_cubic_array(self.p_coef, u, uc, i, t)[0])
        TLR = self.T_ends.take(i, axis=0)
        TL = TLR[..., 0]
        # Linear temperature inside a cell (exact: T is linear in H per layer).
        T = TL + t * (TLR[..., 1] - TL)
        outside = u != uc
        if np.any(outside):
            # Ideal-gas law T = p/(rho R) outside the table.
            T = np.where(outside, p / (rho * R), T)
        # Speed of sound a = sqrt(gamma R T) (ICAO Doc 7488/3).
        return AtmosphereProperties(T, p, rho, np.sqrt(self.gamma * R * T))


def _import_ambiance() -> Any:
    """Import ``ambiance`` or raise an ImportError that says how to install it."""
    try:
        import ambiance  # lazy on purpose: only the ISA model needs it
    except ImportError as exc:
        raise ImportError(
            "the ISA atmosphere model (kind 'isa') needs the 'ambiance' package: pip install ambiance"
        ) from exc
    return ambiance


def _grid_nodes(H_lo: float, H_hi: float, dH: float, breaks: Any, what: str) -> np.ndarray:
    """Uniform node vector from ``H_lo`` to ``H_hi``; every break on a node.

    Parameters
    ----------
    H_lo, H_hi : float
        Geopotential range [m].
    dH : float
        Spacing [m].
    breaks : iterable of float
        Altitudes [m] that must coincide with nodes (temperature kinks).
    what : str
        Label for error messages.

    Returns
    -------
    numpy.ndarray
        Node altitudes ``H_lo + k dH``.
    """
    if not (math.isfinite(dH) and dH > 0.0):
        raise ValueError(f"{what}: spacing must be finite and > 0, got {dH!r}")
    n_float = (H_hi - H_lo) / dH
    n = round(n_float)
    if n < 1 or abs(n_float - n) > 1e-9 * max(1.0, n):
        raise ValueError(f"{what}: range {H_lo}..{H_hi} m is not a whole number of {dH} m cells")
    for b in breaks:
        k = (float(b) - H_lo) / dH
        if abs(k - round(k)) > 1e-9 * max(1.0, abs(k)):
            raise ValueError(f"{what}: temperature node at {b} m is not on the {dH} m grid")
    return H_lo + dH * np.arange(n + 1, dtype=float)


def _build_isa(spacing_m: float = GRID_SPACING_M) -> GridAtmosphere:
    """Tabulate ``ambiance.Atmosphere`` over its valid range (uncached).

    Parameters
    ----------
    spacing_m : float
        Geopotential grid spacing [m]; must put every ICAO layer base on a node.

    Returns
    -------
    GridAtmosphere
        The tabulated ISA.
    """
    amb = _import_ambiance()
    C = amb.CONST
    g0, R, r = float(C.g_0), float(C.R), float(C.r)
    breaks = [row[0] for row in C.LAYER_SPEC_PROP]
    H = _grid_nodes(float(C.H_min), float(C.H_max), spacing_m, breaks, "isa")
    d = _ONE_SIDED_OFFSET_M
    # Read each cell's end values just inside the cell, so a cell only sees its
    # own layer (ambiance's pressure jumps by <= 4.1e-6 at layer bases).
    Hs = np.concatenate([H[:-1] + d, H[1:] - d])
    # Geometric altitude h = r H/(r - H) (inverse of ICAO H = r h/(r + h)).
    a = amb.Atmosphere(r * Hs / (r - Hs))
    n = H.size - 1
    T, lnp, lnrho = a.temperature, np.log(a.pressure), np.log(a.density)
    TLs, TRs = T[:n], T[n:]
    # Lapse rate per cell: T is linear in H inside a layer (ICAO Doc 7488/3, Table D).
    beta = (TRs - TLs) / (spacing_m - 2.0 * d)
    TL, TR = TLs - beta * d, TRs + beta * d
    # Hydrostatics with ideal gas in geopotential altitude: d ln p/dH = -g0/(R T).
    mpL, mpR = -g0 / (R * TL), -g0 / (R * TR)
    # ln rho = ln p - ln(R T)  =>  d ln rho/dH = d ln p/dH - beta/T.
    mrL, mrR = mpL - beta / TL, mpR - beta / TR
    # First-order shift of the one-sided samples back to the nodes.
    fpL, fpR = lnp[:n] - d * mpL, lnp[n:] + d * mpR
    frL, frR = lnrho[:n] - d * mrL, lnrho[n:] + d * mrR
    return GridAtmosphere(
        name="isa",
        H0_m=float(H[0]),
        dH_m=spacing_m,
        earth_radius_m=r,
        gravity_ratio=1.0,
        gas_constant=R,
        gamma=float(C.kappa),
        rho_coef=_hermite_coefficients(frL, frR, mrL, mrR, spacing_m),
        p_coef=_hermite_coefficients(fpL, fpR, mpL, mpR, spacing_m),
        T_ends=np.stack([TL, TR], axis=1),
    )


@cache
def isa() -> GridAtmosphere:
    """ICAO standard atmosphere (Doc 7488/3, 1993) tabulated from ``ambiance``.

    Returns
    -------
    GridAtmosphere
        Cached, immutable model; tabulated for geometric altitudes
        -4996 m .. 81 020 m (geopotential -5 km .. 80 km), extrapolated
        beyond (see module notes).

    Raises
    ------
    ImportError
        If ``ambiance`` is not installed (message says ``pip install ambiance``).
    """
    return _build_isa()


def hydrostatic(
    name: str,
    altitudes_m: Any,
    temperatures_K: Any,
    *,
    sea_level_pressure_Pa: float,
    surface_gravity_m_s2: float = G0_M_S2,
    earth_radius_m: float = EARTH_RADIUS_M,
    gas_constant: float = R_AIR_J_KG_K,
    gamma: float = GAMMA_AIR,
    spacing_m: float = GRID_SPACING_M,
) -> GridAtmosphere:
    """Atmosphere from a piecewise-linear temperature profile in geopotential altitude.

    The hydrostatic equation ``dp/dH = -rho g0`` with ``p = rho R T`` is
    integrated exactly layer by layer and tabulated (cubic Hermite, exact
    slopes).  Geometric and geopotential altitude are related by
    ``g0 dH = g(h) dh`` with ``g(h) = g_s (r/(r + h))**2``.

    Parameters
    ----------
    name : str
        Label.
    altitudes_m : array_like
        Geopotential altitudes of the temperature nodes [m], strictly
        increasing, containing 0 in their range, each a multiple of
        ``spacing_m`` away from the first.
    temperatures_K : array_like
        Temperatures at the nodes [K], > 0.
    sea_level_pressure_Pa : float
        Pressure at ``H = 0`` [Pa].
    surface_gravity_m_s2 : float, optional
        Sea-level gravity ``g_s`` of the geometric/geopotential conversion.
    earth_radius_m : float, optional
        Earth radius ``r`` of that conversion [m].
    gas_constant : float, optional
        Specific gas constant [J/(kg K)].
    gamma : float, optional
        Ratio of specific heats.
    spacing_m : float, optional
        Grid spacing [m].

    Returns
    -------
    GridAtmosphere
        Tabulated over the node range, extrapolated beyond it.

    Raises
    ------
    ValueError
        On non-increasing or misaligned nodes, non-positive temperatures or
        pressure, or a range not containing ``H = 0``.
    """
    Hn = np.asarray(altitudes_m, dtype=float).ravel()
    Tn = np.asarray(temperatures_K, dtype=float).ravel()
    if Hn.size < 2 or Hn.shape != Tn.shape:
        raise ValueError(f"{name}: need >= 2 (altitude, temperature) nodes of equal length")
    if not (np.all(np.isfinite(Hn)) and np.all(np.diff(Hn) > 0.0)):
        raise ValueError(f"{name}: node altitudes must be finite and strictly increasing")
    if not (np.all(np.isfinite(Tn)) and np.all(Tn > 0.0)):
        raise ValueError(f"{name}: node temperatures must be finite and > 0")
    if not (Hn[0] <= 0.0 <= Hn[-1]):
        raise ValueError(f"{name}: node range {Hn[0]}..{Hn[-1]} m must contain sea level (0 m)")
    p0 = float(sea_level_pressure_Pa)
    if not (math.isfinite(p0) and p0 > 0.0):
        raise ValueError(f"{name}: sea_level_pressure_Pa must be finite and > 0, got {p0!r}")
    g0, R = G0_M_S2, float(gas_constant)

    seg_beta = np.diff(Tn) / np.diff(Hn)

    def ln_p_rel(H: np.ndarray, k: np.ndarray, lnp_nodes: np.ndarray) -> np.ndarray:
        """Return ln p relative to the first node, inside segment ``k``."""
        b = seg_beta[k]
        T = Tn[k] + b * (H - Hn[k])
        safe_b = np.where(b == 0.0, 1.0, b)
        # beta != 0: p = p_k (T/T_k)^(-g0/(R beta)) (ICAO Doc 7488/3 layer formula).
        grad = -g0 / (R * safe_b) * np.log(T / Tn[k])
        # beta == 0: p = p_k exp(-g0 (H - H_k)/(R T_k)) (isothermal layer).
        iso = -g0 * (H - Hn[k]) / (R * Tn[k])
        return lnp_nodes[k] + np.where(b == 0.0, iso, grad)

    # ln p at the nodes, integrated upward from the first node (ln p = 0 there).
    lnp_nodes = np.zeros_like(Hn)
    for k in range(Hn.size - 1):
        lnp_nodes[k + 1] = ln_p_rel(np.array([Hn[k + 1]]), np.array([k]), lnp_nodes)[0]
    k0 = np.array([min(int(np.searchsorted(Hn, 0.0, side="right")) - 1, Hn.size - 2)])
    shift = math.log(p0) - ln_p_rel(np.array([0.0]), k0, lnp_nodes)[0]

    H = _grid_nodes(float(Hn[0]), float(Hn[-1]), float(spacing_m), Hn, name)
    k = np.clip(np.searchsorted(Hn, H, side="right") - 1, 0, Hn.size - 2)
    T = Tn[k] + seg_beta[k] * (H - Hn[k])
    lnp = ln_p_rel(H, k, lnp_nodes) + shift
    # ln rho = ln p - ln(R T) (ideal-gas law).
    lnrho = lnp - np.log(R * T)
    beta = np.diff(T) / spacing_m
    TL, TR = T[:-1], T[1:]
    # Hydrostatics with ideal gas in geopotential altitude: d ln p/dH = -g0/(R T).
    mpL, mpR = -g0 / (R * TL), -g0 / (R * TR)
    # d ln rho/dH = d ln p/dH - beta/T.
    mrL, mrR = mpL - beta / TL, mpR - beta / TR
    return GridAtmosphere(
        name=name,
        H0_m=float(H[0]),
        dH_m=float(spacing_m),
        earth_radius_m=float(earth_radius_m),
        gravity_ratio=float(surface_gravity_m_s2) / g0,
        gas_constant=R,
        gamma=float(gamma),
        rho_coef=_hermite_coefficients(lnrho[:-1], lnrho[1:], mrL, mrR, float(spacing_m)),
        p_coef=_hermite_coefficients(lnp[:-1], lnp[1:], mpL, mpR, float(spacing_m)),
        T_ends=np.stack([TL, TR], axis=1),
    )


# ITRA temperature nodes: Ananthasayanam & Narasimha (1987), geopotential km and deg C;
# the -5 km node extends the first lapse rate (-6 K/km) below sea level, as ISA does.
_ITRA_NODES_KM = (-5.0, 0.0, 6.0, 16.0, 46.0, 51.0, 74.0, 84.69)
_ITRA_NODES_C = (57.0, 27.0, -9.0, -74.0, -5.0, -5.0, -74.0, -80.4)
# Ananthasayanam & Narasimha (1987): sea-level pressure 1010 mb [Pa].
ITRA_SEA_LEVEL_PRESSURE_PA = 101_000.0


@cache
def itra() -> GridAtmosphere:
    """International Tropical Reference Atmosphere (ITRA), 0-84.69 km geopotential.

    Temperature nodes 27, -9, -74, -5, -5, -74, -80.4 deg C at geopotential
    0, 6, 16, 46, 51, 74, 84.69 km (Ananthasayanam and Narasimha, Adv. Space
    Res. 7(10) 117-131, 1987), sea-level pressure 1010 hPa (as in the paper),
    ``g_s = 9.78852 m/s^2`` (Tropic of Cancer, as in the paper),
    ``R = 287.05287 J/(kg K)`` and ``r = 6 356 766 m`` (ICAO).  The first
    lapse rate is extended down to -5 km.  With these, 86 km geometric maps
    to 84.696 km geopotential, matching the paper's "84.69 km (= 86 km
    geometric)".

    Returns
    -------
    GridAtmosphere
        Cached, immutable model; sea-level density 1.1723 kg/m^3.
    """
    return hydrostatic(
        "itra",
        [1000.0 * z for z in _ITRA_NODES_KM],
        # Kelvin from Celsius: T = t + 273.15 (ICAO Doc 7488/3, Table A).
        [t + 273.15 for t in _ITRA_NODES_C],
        sea_level_pressure_Pa=ITRA_SEA_LEVEL_PRESSURE_PA,
        surface_gravity_m_s2=ITRA_SURFACE_GRAVITY_M_S2,
    )


# ---------------------------------------------------------------------------
# User CSV table: linear interpolation of ln(rho) in geometric altitude
# ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TableAtmosphere(Atmosphere):
    """Atmosphere interpolated from a user table (see :func:`from_table`).

    Parameters
    ----------
    name : str
        Label (the CSV path for :func:`from_table`).
    altitude_m : numpy.ndarray
        Geometric altitudes [m], strictly increasing, >= 2 entries.
    density_kg_m3 : numpy.ndarray
        Densities [kg/m^3], > 0.
    temperature_K : numpy.ndarray or None
        Temperatures [K], > 0, or None.
    pressure_Pa : numpy.ndarray or None
        Pressures [Pa], > 0, or None.

    Notes
    -----
    ``ln(rho)`` and ``ln(p)`` are linear between rows (density stays > 0; the
    gradient is piecewise constant and, at a row, that of the segment above)
    and continue outside the table with the slope of the end segment
    (exponential extrapolation with its scale height); temperature is linear
    between rows and held at the end values outside.  A missing temperature
    or pressure column is derived from the other by ``p = rho R T``;
    without both, they and the speed of sound are ``None``.
    """

    altitude_m: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    density_kg_m3: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    temperature_K: np.ndarray | None = field(default=None, repr=False)
    pressure_Pa: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        """Validate the columns and precompute segment slopes and lookup lists."""
        set_ = object.__setattr__
        h = np.array(self.altitude_m, dtype=float).ravel()
        rho = np.array(self.density_kg_m3, dtype=float).ravel()
        if h.size < 2 or rho.shape != h.shape:
            raise ValueError(f"{self.name}: need >= 2 rows of altitude and density of equal length")
        if not (np.all(np.isfinite(h)) and np.all(np.diff(h) > 0.0)):
            raise ValueError(f"{self.name}: altitude_m must be finite and strictly increasing")
        cols: dict[str, np.ndarray | None] = {"altitude_m": h, "density_kg_m3": rho}
        for key in ("temperature_K", "pressure_Pa"):
            v = getattr(self, key)
            if v is not None:
                v = np.array(v, dtype=float).ravel()
                if v.shape != h.shape:
                    raise ValueError(f"{self.name}: {key} must have one value per altitude")
            cols[key] = v
        for key, v in cols.items():
            if v is None:
                continue
            if key != "altitude_m" and not (np.all(np.isfinite(v)) and np.all(v > 0.0)):
                raise ValueError(f"{self.name}: {key} must be finite and > 0")
            v.setflags(write=False)
            set_(self, key, v)
        dh = np.diff(h)
        lnrho = np.log(rho)
        # Log-linear segments: ln rho(h) = ln rho_i + s_i (h - h_i), s_i = d(ln rho)/d(h).
        s_rho = np.diff(lnrho) / dh
        set_(self, "_h_list", h.tolist())
        set_(self, "_lnrho", lnrho)
        set_(self, "_s_rho", s_rho)
        set_(
            self,
            "_rho_cells",
            list(zip(h[:-1].tolist(), lnrho[:-1].tolist(), s_rho.tolist(), strict=True)),
        )
        T, p = self.temperature_K, self.pressure_Pa
        if T is not None:
            # Linear temperature segments: T(h) = T_i + b_i (h - h_i).
            b_T = np.diff(T) / dh
            set_(self, "_T_cells", list(zip(T[:-1].tolist(), b_T.tolist(), strict=True)))
            set_(self, "_b_T", b_T)
        if p is not None:
            lnp = np.log(p)
            # Log-linear pressure segments, as for density.
            s_p = np.diff(lnp) / dh
            set_(self, "_lnp", lnp)
            set_(self, "_s_p", s_p)
            set_(self, "_p_cells", list(zip(lnp[:-1].tolist(), s_p.tolist(), strict=True)))

    @property
    def valid_range(self) -> tuple[float, float]:
        """First and last table altitude [m]."""
        return (self._h_list[0], self._h_list[-1])

    def _index_scalar(self, h: float) -> int:
        """Segment index for a scalar altitude (end segments outside)."""
        hl = self._h_list
        i = bisect.bisect_right(hl, h) - 1
        if i < 0:
            return 0
        n = len(hl) - 2
        return n if i > n else i

    def _index_array(self, h: np.ndarray) -> np.ndarray:
        """Segment indices for an array of altitudes (end segments outside)."""
        i = np.searchsorted(self.altitude_m, h, side="right") - 1
        return np.clip(i, 0, self.altitude_m.size - 2)

    def _density_scalar(self, h: float) -> float:
        """Density at a Python-float altitude (NaN propagates through bisect)."""
        h0, f0, s = self._rho_cells[self._index_scalar(h)]
        # rho = exp(ln rho_i + s_i (h - h_i)).
        return math.exp(f0 + s * (h - h0))

    def _density_array(self, h: np.ndarray) -> np.ndarray:
        """Density at an array of altitudes."""
        i = self._index_array(h)
        # rho = exp(ln rho_i + s_i (h - h_i)).
        return np.exp(self._lnrho[i] + self._s_rho[i] * (h - self.altitude_m[i]))

    def _gradient_scalar(self, h: float) -> tuple[float, float]:
        """Density and ``d(rho)/dh`` at a Python-float altitude."""
        h0, f0, s = self._rho_cells[self._index_scalar(h)]
        # rho = exp(ln rho_i + s_i (h - h_i)).
        rho = math.exp(f0 + s * (h - h0))
        # d rho/dh = rho d(ln rho)/dh = rho s_i.
        return rho, rho * s

    def _gradient_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Density and ``d(rho)/dh`` at an array of altitudes."""
        i = self._index_array(h)
        s = self._s_rho[i]
        # rho = exp(ln rho_i + s_i (h - h_i)).
        rho = np.exp(self._lnrho[i] + s * (h - self.altitude_m[i]))
        # d rho/dh = rho d(ln rho)/dh = rho s_i (NaN h gives NaN via rho).
        return rho, rho * s

    def _derivatives_scalar(self, h: float) -> tuple[float, float, float]:
        """Density and its first two derivatives at a Python-float altitude."""
        rho, grad = self._gradient_scalar(h)
        # Within a log-linear segment rho'' = rho s^2 = rho'^2/rho.
        return rho, grad, grad * grad / rho

    def _derivatives_array(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Density and its first two derivatives at an array of altitudes."""
        rho, grad = self._gradient_array(h)
        # Within a log-linear segment rho'' = rho s^2 = rho'^2/rho.
        return rho, grad, grad * grad / rho

    def _properties_scalar(self, h: float) -> AtmosphereProperties:
        """All properties at a Python-float altitude."""
        i = self._index_scalar(h)
        h0, f0, s = self._rho_cells[i]
        # rho = exp(ln rho_i + s_i (h - h_i)).
        rho = math.exp(f0 + s * (h - h0))
        T = p = None
        if self.temperature_K is not None:
            T0, b = self._T_cells[i]
            hc = min(max(h, self._h_list[0]), self._h_list[-1])
            # Linear temperature, held at the end values outside.
            T = T0 + b * (hc - h0)
        if self.pressure_Pa is not None:
            g0, sp = self._p_cells[i]
            # p = exp(ln p_i + s_i (h - h_i)).
            p = math.exp(g0 + sp * (h - h0))
        return self._complete(T, p, rho, math.sqrt)

    def _properties_array(self, h: np.ndarray) -> AtmosphereProperties:
        """All properties at an array of altitudes."""
        i = self._index_array(h)
        hi = self.altitude_m[i]
        # rho = exp(ln rho_i + s_i (h - h_i)).
        rho = np.exp(self._lnrho[i] + self._s_rho[i] * (h - hi))
        T = p = None
        if self.temperature_K is not None:
            hc = np.clip(h, self.altitude_m[0], self.altitude_m[-1])
            # Linear temperature, held at the end values outside.
            T = self.temperature_K[i] + self._b_T[i] * (hc - hi)
        if self.pressure_Pa is not None:
            # p = exp(ln p_i + s_i (h - h_i)).
            p = np.exp(self._lnp[i] + self._s_p[i] * (h - hi))
        return self._complete(T, p, rho, np.sqrt)

    @staticmethod
    def _complete(T: Any, p: Any, rho: Any, sqrt: Any) -> AtmosphereProperties:
        """Fill a missing temperature or pressure from the other; add ``a``."""
        R = R_AIR_J_KG_K
        if T is not None and p is None:
            # Ideal-gas law p = rho R T.
            p = rho * R * T
        elif p is not None and T is None:
            # Ideal-gas law T = p/(rho R).
            T = p / (rho * R)
        # Speed of sound a = sqrt(gamma R T) (ICAO Doc 7488/3).
        a = None if T is None else sqrt(GAMMA_AIR * R * T)
        return AtmosphereProperties(T, p, rho, a)


def _table_error(name: str, msg: str) -> ValueError:
    """One-line table error ``"<file>: <msg>"``."""
    return ValueError(f"{name}: {msg}")


def _read_table_lines(name: str) -> list[tuple[int, list[str]]]:
    """Read a CSV file into ``(line number, stripped fields)``, skipping blanks and comments.

    Parameters
    ----------
    name : str
        File path.

    Returns
    -------
    list of (int, list of str)
        Non-empty, non-comment lines with their 1-based line numbers.

    Raises
    ------
    ValueError
        If the file is missing, unreadable or not UTF-8 text.
    """
    try:
        with open(name, encoding="utf-8-sig", newline="") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise _table_error(name, "file not found") from None
    except UnicodeDecodeError as exc:
        where = f"byte {exc.object[exc.start]:#04x} at offset {exc.start}"
        raise _table_error(name, f"not UTF-8 text ({where})") from None
    except OSError as exc:
        raise _table_error(name, f"cannot read file ({exc.strerror or type(exc).__name__})") from None
    lines = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            lines.append((lineno, [f.strip() for f in stripped.split(",")]))
    return lines


def _check_table_header(name: str, lineno: int, cols: list[str]) -> None:
    """Validate the header columns of a CSV atmosphere table.

    Parameters
    ----------
    name : str
        File path (for messages).
    lineno : int
        Line number of the header.
    cols : list of str
        Header fields.

    Raises
    ------
    ValueError
        On a wrong start, an unknown or a duplicate column.
    """
    expected = ",".join(_REQUIRED_COLUMNS)
    if tuple(cols[:2]) != _REQUIRED_COLUMNS:
        got = ",".join(cols)
        raise _table_error(name, f"row {lineno}: header must start with '{expected}', got {got!r}")
    for j, c in enumerate(cols[2:], start=3):
        if c not in _OPTIONAL_COLUMNS:
            allowed = ", ".join(_OPTIONAL_COLUMNS)
            raise _table_error(
                name,
                f"row {lineno}: column {j}: unknown column {c!r} (allowed after '{expected}': {allowed})",
            )
        if c in cols[2 : j - 1]:
            raise _table_error(name, f"row {lineno}: column {j}: duplicate column {c!r}")


def _table_value(name: str, lineno: int, col: str, raw: str) -> float:
    """Parse one table cell: a finite number, and > 0 unless it is an altitude.

    Parameters
    ----------
    name : str
        File path (for messages).
    lineno : int
        Line number.
    col : str
        Column name.
    raw : str
        Cell text.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If the cell is not a number, not finite, or not > 0 where required.
    """
    try:
        v = float(raw)
    except ValueError:
        raise _table_error(name, f"row {lineno}: {col} must be a number, got {raw!r}") from None
    if not math.isfinite(v):
        raise _table_error(name, f"row {lineno}: {col} must be finite, got {raw}")
    if col != "altitude_m" and not v > 0.0:
        raise _table_error(name, f"row {lineno}: {col} must be > 0, got {raw}")
    return v


def _parse_table(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read and validate a CSV atmosphere table.

    Parameters
    ----------
    path : str or os.PathLike
        CSV file.

    Returns
    -------
    dict
        Column name -> values.

    Raises
    ------
    ValueError
        One-line message ``"<file>: row N: ..."`` (N = line number in the file).
    """
    name = os.fspath(path)
    lines = _read_table_lines(name)
    if not lines:
        raise _table_error(name, f"no header, expected '{','.join(_REQUIRED_COLUMNS)}'")
    (hline, cols), rows = lines[0], lines[1:]
    _check_table_header(name, hline, cols)
    values: dict[str, list[float]] = {c: [] for c in cols}
    prev: tuple[int, float] | None = None
    for lineno, fields in rows:
        if len(fields) != len(cols):
            expected = f"{len(cols)} values ({','.join(cols)})"
            raise _table_error(name, f"row {lineno}: expected {expected}, got {len(fields)}")
        for c, raw in zip(cols, fields, strict=True):
            values[c].append(_table_value(name, lineno, c, raw))
        h = values["altitude_m"][-1]
        if prev is not None and not h > prev[1]:
            raise _table_error(
                name,
                f"row {lineno}: altitude_m must be strictly increasing, "
                f"got {fields[0]} after {prev[1]!r} (row {prev[0]})",
            )
        prev = (lineno, h)
    if len(rows) < 2:
        raise _table_error(name, f"need at least 2 data rows, got {len(rows)}")
    return {c: np.array(v, dtype=float) for c, v in values.items()}


def from_table(path: str | os.PathLike[str]) -> TableAtmosphere:
    """Load a user atmosphere table from CSV.

    Format: optional ``#`` comment lines and blank lines anywhere; a header
    ``altitude_m,density_kg_m3`` optionally followed by ``temperature_K``
    and/or ``pressure_Pa`` (any order); then one row per altitude, geometric
    altitude in metres, strictly increasing, at least 2 rows; densities,
    temperatures and pressures finite and > 0.  Fields are comma-separated,
    unquoted; surrounding spaces are ignored.

    Parameters
    ----------
    path : str or os.PathLike
        CSV file.

    Returns
    -------
    TableAtmosphere
        Log-linear interpolation, exponential extrapolation with the end
        segment's scale height (see :class:`TableAtmosphere`).

    Raises
    ------
    ValueError
        With a one-line message naming the file, the row (its line number in
        the file, header = its own line) and column, and the offending value,
        e.g. ``atm.csv: row 4: density_kg_m3 must be > 0, got -1.2``.
    """
    cols = _parse_table(path)
    return TableAtmosphere(
        name=os.fspath(path),
        altitude_m=cols["altitude_m"],
        density_kg_m3=cols["density_kg_m3"],
        temperature_K=cols.get("temperature_K"),
        pressure_Pa=cols.get("pressure_Pa"),
    )


def constant(rho: float, *, temperature_K: float = _T0_ISA_K) -> ConstantAtmosphere:
    """Constant-density atmosphere (gradient zero).

    Parameters
    ----------
    rho : float
        Density [kg/m^3], finite and > 0.
    temperature_K : float, optional
        Temperature reported by ``properties`` (default ISA sea level,
        288.15 K); pressure is ``rho R T``, speed of sound ``sqrt(gamma R T)``.

    Returns
    -------
    ConstantAtmosphere
        The model.

    Raises
    ------
    ValueError
        If ``rho`` or ``temperature_K`` is not finite and > 0.
    """
    return ConstantAtmosphere(name="constant", rho=rho, temperature_K=temperature_K)


def make_atmosphere(
    kind: str, *, density: float | None = None, table: str | os.PathLike[str] | None = None
) -> Atmosphere:
    """Build an atmosphere model by name.

    Parameters
    ----------
    kind : str
        One of ``"isa"`` (default choice; needs ``ambiance``), ``"itra"``,
        ``"constant"`` (needs ``density``) or ``"table"`` (needs ``table``).
    density : float, optional
        Density [kg/m^3] for ``kind="constant"``; rejected for other kinds.
    table : str or os.PathLike, optional
        CSV path for ``kind="table"``; rejected for other kinds.

    Returns
    -------
    Atmosphere
        The model (``isa``/``itra`` are cached, shared instances).

    Raises
    ------
    ValueError
        Unknown ``kind`` (named in the message), a missing or superfluous
        argument, or an invalid table.
    ImportError
        ``kind="isa"`` without ``ambiance`` installed.
    """
    k = kind.strip().lower() if isinstance(kind, str) else kind
    if k not in KINDS:
        raise ValueError(f"unknown atmosphere kind {kind!r}; expected one of {', '.join(KINDS)}")
    if density is not None and k != "constant":
        raise ValueError(f"atmosphere kind {k!r} takes no density= (only 'constant' does)")
    if table is not None and k != "table":
        raise ValueError(f"atmosphere kind {k!r} takes no table= (only 'table' does)")
    if k == "isa":
        return isa()
    if k == "itra":
        return itra()
    if k == "constant":
        if density is None:
            raise ValueError("atmosphere kind 'constant' needs density= [kg/m^3]")
        return constant(density)
    if table is None:
        raise ValueError("atmosphere kind 'table' needs table= (path to a CSV file)")
    return from_table(table)
