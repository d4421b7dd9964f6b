"""Tests of :mod:`prps.jet` (second-order Taylor jets in time).

Reference: exact derivatives by SymPy of the same expression along a known curve x(t), and
central finite differences; random expressions are drawn from a seeded generator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from prps import jet
from prps.jet import Jet

sp = pytest.importorskip("sympy")
T = sp.Symbol("t", real=True)

# Leaves: smooth curves of time with their exact derivatives (SymPy).
LEAVES = [sp.sin(T) + 2, sp.exp(T / 3), T**2 - T + sp.Rational(1, 2), sp.cos(2 * T) / 3]


LEAF_FUNCS = [[sp.lambdify(T, sp.diff(e, T, k), "numpy") for k in range(3)] for e in LEAVES]


class SymOps:
    sqrt, asin, cos = staticmethod(sp.sqrt), staticmethod(sp.asin), staticmethod(sp.cos)


class JetOps:
    sqrt, asin, cos = staticmethod(jet.sqrt), staticmethod(jet.asin), staticmethod(jet.cos)


def random_expression(rng: np.random.Generator, depth: int, top: bool = True):
    """A random function of the leaves built only from the jet's operations, each kept on its
    domain (positive under sqrt and non-integer powers, |.| < 1 under asin, nonzero divisors).
    Returns a callable ``f(leaves, ops)`` usable with SymPy or Jet arguments."""
    if depth == 0 or (not top and rng.random() < 0.15):  # the root is always an operation
        if rng.random() < 0.8:
            k = int(rng.integers(len(LEAVES)))
            return lambda xs, ops: xs[k]
        c = float(rng.uniform(-2, 2))
        return lambda xs, ops: c + 0.0 * xs[0]
    kind = int(rng.integers(12))
    a = random_expression(rng, depth - 1, top=False)
    b = random_expression(rng, depth - 1, top=False)
    c = float(rng.uniform(0.3, 2.0))
    p = float(rng.choice([-1.5, -1.0, 0.5, 1.7, 2.0, 3.0]))
    table = [
        lambda xs, o: a(xs, o) + b(xs, o),
        lambda xs, o: a(xs, o) - b(xs, o),
        lambda xs, o: a(xs, o) * b(xs, o),
        lambda xs, o: a(xs, o) / (b(xs, o) * b(xs, o) + c),
        lambda xs, o: (a(xs, o) * a(xs, o) + c) ** p,
        lambda xs, o: o.sqrt(a(xs, o) * a(xs, o) + c),
        lambda xs, o: o.asin(0.9 * a(xs, o) / o.sqrt(a(xs, o) * a(xs, o) + 1.0)),
        lambda xs, o: o.cos(a(xs, o)),
        lambda xs, o: c - a(xs, o),                     # __rsub__
        lambda xs, o: c / (a(xs, o) * a(xs, o) + 0.5),  # __rtruediv__
        lambda xs, o: c * a(xs, o) + 1.0,               # __rmul__, __add__ of a number
        lambda xs, o: -a(xs, o) + c,                    # __neg__
    ]
    return table[kind]


def nontrivial_expression(rng, depth):
    """Draw until the expression depends on time through at least 4 operations."""
    while True:
        f = random_expression(rng, depth)
        expr = f(LEAVES, SymOps)
        if sp.count_ops(expr) >= 4 and expr.has(T):
            return f, expr


def leaf_jets(t0):
    """Jets of the leaves at t0 (values or arrays), from their exact SymPy derivatives."""
    out = []
    for f in LEAF_FUNCS:
        out.append(Jet(*(np.asarray(g(t0), dtype=float) + 0.0 * np.asarray(t0, dtype=float)
                         for g in f)))
    return out


@pytest.mark.parametrize("seed", range(40))
def test_random_expressions_against_sympy(seed):
    # Value, first and second derivative against SymPy's exact derivatives at three times.
    # Both are float64 evaluations of the same function (SymPy's via lambdify); for nests of
    # depth 3-4 the roundoff is ~1e-14 relative, so 1e-10 relative (and 1e-12 absolute for values
    # that cancel to ~0) has ample margin, while any wrong chain/product rule gives O(1).
    rng = np.random.default_rng(seed)
    f, expr = nontrivial_expression(rng, depth=3 + seed % 2)
    fs = [sp.lambdify(T, sp.diff(expr, T, k), "numpy") for k in range(3)]
    for t0 in (-0.7, 0.4, 1.3):
        j = f(leaf_jets(t0), JetOps)
        for got, g in zip((j.v, j.d, j.dd), fs, strict=True):
            want = float(g(t0))
            assert float(got) == pytest.approx(want, rel=1e-10, abs=1e-12)


def test_against_central_differences():
    # A fixed composite, h(t) = sqrt(x^3 + 1) / asin(x/3) + cos(x)^2 - 1/(3 - x) along
    # x(t) = 1 + t/2 + t^2/5 (|h| ~ 3, its higher derivatives O(1-10)). Central differences:
    # dt = 1e-4 for the first (truncation dt^2 |h'''|/6 ~ 1e-8, roundoff 1e-16 |h|/dt ~ 1e-12),
    # dt = 2e-4 for the second (truncation dt^2 |h''''|/12 ~ 1e-7, roundoff 1e-16 |h|/dt^2 ~
    # 1e-8). Tolerance 1e-6 relative or 1e-6 absolute (h' is nearly 0 at t = 1.1).
    def x_of(t):
        return Jet(1 + t / 2 + t * t / 5, 0.5 + 2 * t / 5, 2 / 5)

    def h(x):
        return jet.sqrt(x**3 + 1.0) / jet.asin(x / 3.0) + jet.cos(x) * jet.cos(x) - 1.0 / (3.0 - x)

    for t in (0.0, 0.6, 1.1):
        j = h(x_of(t))
        v = lambda s: h(x_of(s)).v  # noqa: E731
        d1, d2 = 1e-4, 2e-4
        assert j.d == pytest.approx((v(t + d1) - v(t - d1)) / (2 * d1), rel=1e-6, abs=1e-6)
        assert j.dd == pytest.approx((v(t + d2) - 2 * v(t) + v(t - d2)) / d2**2, rel=1e-6,
                                     abs=1e-6)


def test_known_rules():
    # Product and quotient rules on simple jets, by hand.
    f, g = Jet(2.0, 3.0, 5.0), Jet(7.0, -1.0, 4.0)
    p = f * g
    assert (p.v, p.d, p.dd) == (14.0, 3 * 7 + 2 * -1, 5 * 7 + 2 * 3 * -1 + 2 * 4)
    q = 1.0 / g  # (1/g)' = -g'/g^2, (1/g)'' = 2 g'^2/g^3 - g''/g^2
    assert q.d == pytest.approx(1 / 49)
    assert q.dd == pytest.approx(2 / 343 - 4 / 49)
    assert Jet.of(f) is f
    c = Jet.of(2.5)
    assert (c.v, c.d, c.dd) == (2.5, 0.0, 0.0)
    s = 3.0 - f
    assert (s.v, s.d, s.dd) == (1.0, -3.0, -5.0)


def test_broadcasting_matches_scalar_evaluation():
    # The same random expressions on array jets (a (5,) grid of times) equal the scalar
    # evaluations element by element (same operations, so to roundoff: 1e-13 relative).
    rng = np.random.default_rng(1234)
    ts = np.linspace(-0.5, 1.5, 5)
    for _ in range(10):
        f, _expr = nontrivial_expression(rng, depth=3)
        ja = f(leaf_jets(ts), JetOps)
        for k, t0 in enumerate(ts):
            js = f(leaf_jets(float(t0)), JetOps)
            for a, s in ((ja.v, js.v), (ja.d, js.d), (ja.dd, js.dd)):
                a = np.broadcast_to(a, ts.shape)
                assert a[k] == pytest.approx(float(s), rel=1e-13, abs=1e-15)


def test_broadcasting_shapes_and_mixed_operands():
    # (4, 1) with (3,) broadcasts to (4, 3); scalar jets and plain numbers mix with array jets.
    a = Jet(np.arange(1.0, 5.0)[:, None], np.ones((4, 1)), np.zeros((4, 1)))
    b = Jet(np.array([0.5, 1.0, 2.0]), np.array([1.0, -1.0, 0.5]), np.array([0.1, 0.2, 0.3]))
    c = a * b + Jet(1.0, 2.0, 3.0) - 2.0 / b + jet.sqrt(a) * jet.cos(b)
    assert np.shape(c.v) == np.shape(c.d) == np.shape(c.dd) == (4, 3)
    for i in range(4):
        for k in range(3):
            ai = Jet(float(a.v[i, 0]), float(a.d[i, 0]), float(a.dd[i, 0]))
            bk = Jet(float(b.v[k]), float(b.d[k]), float(b.dd[k]))
            ck = ai * bk + Jet(1.0, 2.0, 3.0) - 2.0 / bk + jet.sqrt(ai) * jet.cos(bk)
            assert c.v[i, k] == pytest.approx(ck.v, rel=1e-14)
            assert c.d[i, k] == pytest.approx(ck.d, rel=1e-14)
            assert c.dd[i, k] == pytest.approx(ck.dd, rel=1e-14)


def test_asin_and_sqrt_chain_rule_closed_forms():
    # d/dt asin(x) = x'/sqrt(1-x^2), d2 = x'' / sqrt(1-x^2) + x x'^2 / (1-x^2)^(3/2);
    # d/dt sqrt(x) = x'/(2 sqrt x), d2 = x''/(2 sqrt x) - x'^2/(4 x^(3/2)). Exact formulas:
    # 1e-14 relative for the floating-point evaluation order.
    x = Jet(0.3, 0.7, -1.1)
    a = jet.asin(x)
    c = math.sqrt(1 - 0.09)
    assert a.v == pytest.approx(math.asin(0.3), rel=1e-15)
    assert a.d == pytest.approx(0.7 / c, rel=1e-14)
    assert a.dd == pytest.approx(-1.1 / c + 0.3 * 0.49 / c**3, rel=1e-14)
    s = jet.sqrt(x)
    assert s.d == pytest.approx(0.7 / (2 * math.sqrt(0.3)), rel=1e-14)
    assert s.dd == pytest.approx(-1.1 / (2 * math.sqrt(0.3)) - 0.49 / (4 * 0.3**1.5), rel=1e-14)
