"""Deployment, inflation and reefing of the parachute (Table 3), as laws of time.

The paper gives the phase durations but no laws; these are the choices (docs/models.md):

* Deployment, 0 <= t < t_stretch: the pack leaves through the hatch and the lines pay out. The
  deployed fraction f(t) follows a smoothstep, f = 3 tau^2 - 2 tau^3 (tau = t / t_stretch), so
  the pack's motion along the lines starts and ends at rest relative to them: line stretch is
  then taken up by the riser's spring, the snatch, rather than by an impulse.
* Inflation over t_inflation from line stretch, to the reefed size; reef cut t_reef_cut_delay
  after line stretch (the cutters start at line stretch); disreef over t_disreef to full size.
  In each, the drag area grows as Knacke's C_D S(t) = C_D S_0 + (C_D S_1 - C_D S_0) (t / t_f)^n
  (Parachute Recovery Systems Design Manual, DTIC ADA247666; n = 1 for ribbon canopies).
* The canopy's linear size is s = sqrt(drag area / full drag area): its radius, height and R_0
  scale with s, so its shape (and alpha_0) stays the same and its included and apparent mass grow
  as s^3. The reefing ratio scales the drag area (the paper's usage) or, as Knacke defines it,
  the diameter (drag-area ratio its square): case key ``reefing_ratio_of``.

Each quantity is a :class:`~prps.jet.Jet` (value, rate, second rate), so the mass rates follow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prps import jet
from prps.jet import Jet

FULL = Jet(1.0)


@dataclass(frozen=True)
class Schedule:
    """Phase times [s] and sizes of a deploying parachute; ``enabled=False``: open throughout."""

    enabled: bool = False
    t_stretch: float = 0.0
    t_inflation: float = 0.0
    t_reef_cut_delay: float = 0.0
    t_disreef: float = 0.0
    reefed_area: float = 1.0
    packed_size: float = 1.0
    exponent: float = 1.0
    alignment_frequency: float = 0.0
    alignment_damping_ratio: float = 0.0

    def __post_init__(self) -> None:
        if self.enabled and not (self.exponent == 1.0 or self.exponent >= 2.0):
            raise ValueError(f"inflation exponent must be 1 or >= 2 (finite second rate), got "
                             f"{self.exponent:g}")

    @staticmethod
    def from_case(dep) -> Schedule:
        if not dep["enabled"]:
            return Schedule()
        if dep["t_reef_cut_delay"] < dep["t_inflation"]:
            raise ValueError("t_reef_cut_delay must not be shorter than t_inflation")
        return Schedule(True, dep["t_stretch"], dep["t_inflation"], dep["t_reef_cut_delay"],
                        dep["t_disreef"],
                        dep["reefing_ratio"] ** (2 if dep["reefing_ratio_of"] == "diameter" else 1),
                        dep["packed_size"],
                        dep["inflation_exponent"], dep["alignment_frequency"],
                        dep["alignment_damping_ratio"])

    @property
    def times(self) -> dict[str, float]:
        """Phase events and their times."""
        if not self.enabled:
            return {}
        ts = self.t_stretch
        cut = ts + self.t_reef_cut_delay
        return {"line_stretch": ts, "reefed_open": ts + self.t_inflation, "reef_cut": cut,
                "full_open": cut + self.t_disreef}

    def breakpoints(self) -> tuple[float, ...]:
        """Times where a law changes (integrators land on them)."""
        return tuple(sorted(self.times.values()))

    def deployed(self, t: np.ndarray | float) -> Jet:
        """Fraction f of the lines deployed (1 from line stretch on); t scalar or array."""
        if not self.enabled:
            return FULL
        T = self.t_stretch
        t = np.asarray(t, dtype=float)
        tau = np.clip(t / T, 0.0, 1.0)
        return Jet(tau * tau * (3.0 - 2.0 * tau), 6.0 * tau * (1.0 - tau) / T,
                   # the second rate's right limit at t = 0, so integrators start on it
                   np.where((t >= 0.0) & (tau < 1.0), (6.0 - 12.0 * tau) / (T * T), 0.0) + 0.0)

    def deploying(self, t: np.ndarray | float) -> np.ndarray | bool:
        """True before line stretch (while the lines pay out)."""
        return np.asarray(t) < self.t_stretch if self.enabled else np.zeros(np.shape(t), bool)

    def _growth(self, t: np.ndarray, t0: float, dur: float, a0: float, a1: float) -> Jet:
        n = self.exponent
        tau = np.clip((t - t0) / dur, 0.0, 1.0)
        d = a1 - a0
        dd = d * n * (n - 1) * tau ** (n - 2) / dur**2 if n >= 2 else 0.0 * tau
        return Jet(a0 + d * tau**n, d * n * tau ** (n - 1) / dur, dd)

    def area(self, t: np.ndarray | float) -> Jet:
        """Drag area over its full value (Knacke's law in each growth phase); t scalar or array."""
        if not self.enabled:
            return FULL
        t = np.asarray(t, dtype=float)
        times = self.times
        a_pack = self.packed_size**2
        grow1 = self._growth(t, self.t_stretch, self.t_inflation, a_pack, self.reefed_area)
        grow2 = self._growth(t, times["reef_cut"], self.t_disreef, self.reefed_area, 1.0)
        phase = self.phase(t)
        parts = [Jet(a_pack + 0.0 * t, 0.0 * t, 0.0 * t), grow1,
                 Jet(self.reefed_area + 0.0 * t, 0.0 * t, 0.0 * t), grow2,
                 Jet(1.0 + 0.0 * t, 0.0 * t, 0.0 * t)]
        pick = lambda attr: np.choose(phase, [getattr(j, attr) * np.ones_like(t) for j in parts])  # noqa: E731
        out = Jet(pick("v"), pick("d"), pick("dd"))
        return Jet(float(out.v), float(out.d), float(out.dd)) if t.ndim == 0 else out

    def size(self, t: np.ndarray | float) -> Jet:
        """Linear size of the canopy over the inflated one, sqrt(area)."""
        a = self.area(t)
        return a if a is FULL else jet.sqrt(a)

    def phase(self, t: np.ndarray | float) -> np.ndarray:
        """Phase index: 0 deploying, 1 inflating, 2 reefed, 3 disreefing, 4 open."""
        if not self.enabled:
            return np.full(np.shape(t), 4)
        return np.searchsorted(np.asarray(self.breakpoints()), np.asarray(t), side="right")
