"""Second-order Taylor jets in time: a value with its first and second time derivatives.

Mass properties that depend on density (through altitude) and on the canopy's size (through
inflation) need their rates for [m_dot], [I_dot] (Eq. 3) and the moving parachute mass centre
(docs/derivation.md). Evaluating the formulas once on jets gives value, rate and second rate
exactly, by the product and chain rules, with no hand-differentiated copy of any formula.
Components may be NumPy arrays (batched states).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Jet:
    """``f, f', f''`` of a quantity in time. Supports +, -, *, /, ** (number), sqrt, asin, cos."""

    v: Any
    d: Any = 0.0
    dd: Any = 0.0

    @staticmethod
    def of(x: Any) -> Jet:
        return x if isinstance(x, Jet) else Jet(x, 0.0, 0.0)

    def __add__(self, o: Any) -> Jet:
        o = Jet.of(o)
        return Jet(self.v + o.v, self.d + o.d, self.dd + o.dd)

    __radd__ = __add__

    def __neg__(self) -> Jet:
        return Jet(-self.v, -self.d, -self.dd)

    def __sub__(self, o: Any) -> Jet:
        return self + (-Jet.of(o))

    def __rsub__(self, o: Any) -> Jet:
        return Jet.of(o) - self

    def __mul__(self, o: Any) -> Jet:
        o = Jet.of(o)  # (fg)'' = f''g + 2f'g' + fg''
        return Jet(self.v * o.v, self.d * o.v + self.v * o.d,
                   self.dd * o.v + 2.0 * self.d * o.d + self.v * o.dd)

    __rmul__ = __mul__

    def _apply(self, f0: Any, f1: Any, f2: Any) -> Jet:
        """Chain rule for g(f): g' = g1 f', g'' = g2 f'^2 + g1 f''."""
        return Jet(f0, f1 * self.d, f2 * self.d * self.d + f1 * self.dd)

    def reciprocal(self) -> Jet:
        inv = 1.0 / self.v
        return self._apply(inv, -inv * inv, 2.0 * inv * inv * inv)

    def __truediv__(self, o: Any) -> Jet:
        return self * Jet.of(o).reciprocal()

    def __rtruediv__(self, o: Any) -> Jet:
        return Jet.of(o) * self.reciprocal()

    def __pow__(self, n: float) -> Jet:
        return self._apply(self.v ** n, n * self.v ** (n - 1), n * (n - 1) * self.v ** (n - 2))


def sqrt(x: Jet) -> Jet:
    s = np.sqrt(x.v)
    return x._apply(s, 0.5 / s, -0.25 / (s * s * s))


def asin(x: Jet) -> Jet:
    c = np.sqrt(1.0 - x.v * x.v)
    return x._apply(np.arcsin(x.v), 1.0 / c, x.v / (c * c * c))


def cos(x: Jet) -> Jet:
    return x._apply(np.cos(x.v), -np.sin(x.v), -np.cos(x.v))


PI = math.pi
