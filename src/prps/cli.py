"""Command line: ``prps run CASE.toml`` (and ``python -m prps``)."""

from __future__ import annotations

import argparse
import sys
from importlib import resources
from pathlib import Path

import numpy as np

from prps.case import CaseError, load_case
from prps.model import Model
from prps.simulation import simulate
from prps.state import INDEX


def bundled_cases() -> dict[str, Path]:
    """Cases shipped with the package (``cases/`` beside ``src/`` in a checkout)."""
    root = Path(__file__).resolve().parents[2] / "cases"
    out = {p.stem: p for p in sorted(root.glob("*.toml"))} if root.is_dir() else {}
    try:
        pkg = resources.files("prps").joinpath("cases")
        for p in pkg.iterdir():
            if p.name.endswith(".toml"):
                out.setdefault(p.name[:-5], Path(str(p)))
    except (FileNotFoundError, NotADirectoryError):
        pass
    return out


def resolve_case_path(name: str) -> Path:
    p = Path(name)
    if p.suffix == ".toml" or p.exists():
        return p
    cases = bundled_cases()
    if name in cases:
        return cases[name]
    raise CaseError(f"{name}: no such case file or bundled case (prps cases lists them)")


def _summary(result, model) -> str:
    t, x = result.t, result.x
    speed = np.linalg.norm(x[:, [INDEX["dx0"], INDEX["dy0"], INDEX["dz0"]]], axis=1)
    T = model.riser_tension(x)
    i = int(np.argmax(T))
    lines = [
        f"case        {result.case_name}",
        f"status      {result.status}{': ' + result.message if result.message else ''}",
        f"simulated   0 .. {t[-1]:.3f} s in {len(t) - 1} steps, {result.nfev} rhs evaluations, "
        f"{result.wall_time:.2f} s wall",
        f"altitude    {x[0, INDEX['x0']]:.1f} m -> {x[-1, INDEX['x0']]:.1f} m",
        f"speed       {speed[0]:.2f} m/s -> {speed[-1]:.2f} m/s",
        f"riser       peak tension {T[i] / 1e3:.1f} kN at t = {t[i]:.3f} s",
        f"theta_pay   {np.degrees(x[-1, INDEX['theta_pay']]):+.3f} deg at the end "
        f"(range {np.degrees(x[:, INDEX['theta_pay']].min()):+.2f} .. "
        f"{np.degrees(x[:, INDEX['theta_pay']].max()):+.2f})",
    ]
    lines += [f"event       {n} at t = {te:.3f} s" for n, te in result.events]
    return "\n".join(lines)


def cmd_run(args: argparse.Namespace) -> int:
    case = load_case(resolve_case_path(args.case))
    model = Model(case, backend=args.backend)
    result = simulate(model)
    print(_summary(result, model))
    return 0 if result.status != "failed" else 1


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="prps", description="Parachute-riser-payload simulation "
                                 "(12 DoF, Kane's equations).",
                                 epilog="example: prps run cases/validation_ibrahim_engdahl.toml")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="simulate a case and print a summary",
                         epilog="example: prps run cases/validation_ibrahim_engdahl.toml")
    run.add_argument("case", help="case file (.toml) or bundled case name")
    run.add_argument("--backend", choices=("numpy", "c"), default="numpy")
    run.set_defaults(func=cmd_run)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CaseError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
