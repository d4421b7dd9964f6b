"""Gravity on each body's material mass, flat earth (paper Eq. 22)."""

from __future__ import annotations

import numpy as np


def gravity_forces(material_mass: np.ndarray, g: float) -> np.ndarray:
    """Eq. 22: F_G = (-m_i g, 0, 0) in N for each body.

    Parameters
    ----------
    material_mass : (..., nb) masses that weigh (apparent and included air do not).
    g : gravitational acceleration [m/s^2].

    Returns
    -------
    (..., nb, 3) forces in N.
    """
    f = np.zeros(np.shape(material_mass) + (3,))
    f[..., 0] = -g * np.asarray(material_mass)
    return f
