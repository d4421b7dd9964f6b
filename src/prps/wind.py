"""Horizontal wind against altitude, rotated into N (Section 3.2).

N has X up and Z at azimuth psi_L from North towards East, so Y = Z x X points to
(cos psi_L) East - (sin psi_L) North. A wind (east, north) has N components
(0, east cos psi_L - north sin psi_L, north cos psi_L + east sin psi_L). Between levels the
profile is linear; outside them it holds the end values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Wind:
    """A wind profile: ``altitude`` (increasing) [m], ``east``, ``north`` [m/s], ``azimuth`` psi_L [rad]."""

    altitude: tuple[float, ...] = ()
    east: tuple[float, ...] = ()
    north: tuple[float, ...] = ()
    azimuth: float = 0.0

    @property
    def calm(self) -> bool:
        return not self.altitude

    def enu(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(east, north) components at altitudes ``h``."""
        if self.calm:
            z = np.zeros(np.shape(h))
            return z, z
        return (np.interp(h, self.altitude, self.east), np.interp(h, self.altitude, self.north))

    def velocity(self, h: np.ndarray) -> np.ndarray:
        """Wind velocity in N at altitudes ``h``, shape ``h.shape + (3,)``."""
        e, n = self.enu(h)
        c, s = math.cos(self.azimuth), math.sin(self.azimuth)
        return np.stack([np.zeros_like(e), e * c - n * s, n * c + e * s], axis=-1)
