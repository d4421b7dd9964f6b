"""Evaluation-rate measurement for ``rhs_udot(q, u, params)`` callables.

Run ``python -m benchmarks.baselines.timing`` from the repository root to
print derivation/build times and the rates of both baselines.
"""
from __future__ import annotations

import statistics
import time

import numpy as np

__all__ = ["time_rhs", "reference_state"]


def time_rhs(fn, q, u, params, seconds: float = 1.0, repeats: int = 7) -> float:
    """Return evaluations per second of ``fn(q, u, params)``.

    The callable is warmed up, the number of calls per repeat is calibrated so
    that ``repeats`` repeats fill about ``seconds`` of wall time, and the median
    of the per-repeat rates (``time.perf_counter``) is returned.
    """
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    params = np.asarray(params, dtype=float)
    perf = time.perf_counter

    for _ in range(3):  # warm-up (first calls may build caches)
        fn(q, u, params)

    # Calibrate: grow the batch until it takes >= 10 ms.
    n = 1
    while True:
        t0 = perf()
        for _ in range(n):
            fn(q, u, params)
        dt = perf() - t0
        if dt >= 0.01:
            break
        n *= 2
    per_call = dt / n
    repeats = max(int(repeats), 1)
    number = max(int(seconds / repeats / per_call), 1)

    rates = []
    for _ in range(repeats):
        t0 = perf()
        for _ in range(number):
            fn(q, u, params)
        rates.append(number / (perf() - t0))
    return float(statistics.median(rates))


def reference_state(seed: int = 0):
    """A generic (non-degenerate) state and parameter vector for timing."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-0.6, 0.6, 8), rng.uniform(-50, 50, 3),
                        [rng.uniform(9.0, 11.0)]])
    u = rng.uniform(-0.5, 0.5, 12)
    params = np.array([
        9.81,                   # g
        1000.0, 120.0, 900.0, 950.0,   # m1, I1xx, I1yy, I1zz
        2.0,                    # m2
        150.0, 400.0, 300.0, 310.0,    # m3, I3xx, I3yy, I3zz
        1.2, 0.1, -0.15,        # rJ1_x, rJ1_y, rJ1_z
        6.0,                    # L_cm
        2.0e4, 10.0, 300.0,     # K, L0, zeta
    ])
    return q, u, params


def main() -> None:  # pragma: no cover - manual benchmark
    import os
    import sys

    import numpy
    import sympy

    from . import usual
    from .model import build_kane

    m = build_kane()
    print(f"python {sys.version.split()[0]}, sympy {sympy.__version__}, "
          f"numpy {numpy.__version__}, cores {os.cpu_count()}")
    print(f"KanesMethod derivation: {m.derivation_seconds:.2f} s")
    q, u, p = reference_state()

    t0 = time.perf_counter()
    f_usual = usual.make_usual()
    print(f"usual: lambdify {time.perf_counter() - t0:.2f} s")
    print(f"usual:       {time_rhs(f_usual, q, u, p):12,.0f} evaluations/s")

    try:
        import Cython
        import pydy

        from . import pydy_cython
    except ImportError as exc:
        print(f"pydy/cython not available: {exc}")
        return
    t0 = time.perf_counter()
    f_pydy = pydy_cython.make_pydy()
    print(f"pydy {pydy.__version__} / Cython {Cython.__version__}: "
          f"generate + build {time.perf_counter() - t0:.2f} s")
    print(f"pydy-cython: {time_rhs(f_pydy, q, u, p):12,.0f} evaluations/s")
    d = f_usual(q, u, p) - f_pydy(q, u, p)
    print(f"max |udot_usual - udot_pydy| = {np.max(np.abs(d)):.3e}")


if __name__ == "__main__":  # pragma: no cover
    main()
