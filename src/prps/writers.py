"""Results to files: time histories (CSV and .npz), summary.json and the resolved case.

A run's folder is written whole into a sibling temporary folder and renamed into place, so an
interrupted or killed run leaves either the previous complete output or none, never a half
written file; a run that stopped early (numerical failure, Ctrl-C) is written too, marked
``"complete": false`` in summary.json.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from prps import __version__
from prps.case import Case
from prps.outputs import UNITS
from prps.simulation import Result
from prps.state import Q_NAMES, X_NAMES

_STATE_UNITS = {n: ("rad" if i < 8 else "m") for i, n in enumerate(Q_NAMES)}
_STATE_UNITS.update({n: ("rad/s" if i < 8 else "m/s") for i, n in enumerate(X_NAMES[12:])})


def columns(result: Result) -> tuple[list[str], dict[str, np.ndarray], dict[str, str]]:
    """Every time series of a result: names in order, arrays, units."""
    names = ["t"] + list(X_NAMES) + [n for n in UNITS if n != "t" and n in result.series]
    data = {"t": result.t, **{n: result.x[:, i] for i, n in enumerate(X_NAMES)}}
    data.update({n: np.asarray(result.series[n], dtype=float) for n in names if n in result.series})
    units = {"t": "s", **_STATE_UNITS, **{n: UNITS[n] for n in names if n in UNITS}}
    return names, data, units


def _peak(t: np.ndarray, y: np.ndarray) -> dict[str, float] | None:
    if len(y) == 0:
        return None
    i = int(np.nanargmax(y))
    return {"value": float(y[i]), "t_s": float(t[i])}


def summary(result: Result, case: Case, backend: str) -> dict[str, Any]:
    """The run's key figures (summary.json)."""
    s, t = result.series, result.t
    _, _, units = columns(result)
    landing = None
    events = [{"name": n, "t_s": float(te)} for n, te in result.events]
    if result.status == "event" and result.message == "splashdown" and s:
        landing = {"t_s": float(t[-1]), "east_m": float(s["O1_east"][-1]),
                   "north_m": float(s["O1_north"][-1]), "y_m": float(result["y0"][-1]),
                   "z_m": float(result["z0"][-1])}
    v = result.x[-1, [X_NAMES.index(n) for n in ("dx0", "dy0", "dz0")]]
    out = {
        "case": result.case_name,
        "source": case.source,
        "complete": result.status in ("event", "complete"),
        "status": result.status,
        "message": result.message,
        "t_end_s": float(t[-1]),
        "events": events,
        "peak_riser_tension_N": _peak(t, s["riser_tension"]) if s else None,
        "peak_payload_aero_load_N": _peak(t, s["payload_aero_load"]) if s else None,
        "max_alpha_pay_deg": _peak(t, s["alpha_pay_deg"]) if s else None,
        "max_alpha_par_deg": _peak(t, s["alpha_par_deg"]) if s else None,
        "landing": landing,
        "final_velocity_m_s": [float(c) for c in v],
        "final_speed_m_s": float(np.linalg.norm(v)),
        "steps": int(len(t) - 1),
        "rhs_evaluations": int(result.nfev),
        "wall_time_s": float(result.wall_time),
        "backend": backend,
        "prps_version": __version__,
        "series_units": units,
    }
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (int, float)):
        f = float(v)
        return "nan" if math.isnan(f) else ("inf" if f == math.inf else repr(f))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


def resolved_toml(case: Case) -> str:
    """The case with every default filled in, as TOML that :func:`prps.load_case` reads back."""
    res = case.resolved()
    if res.get("wind", {}).get("altitude"):
        res["wind"]["file"] = ""  # the lists hold the file's profile now
    lines = [f"# Resolved from {case.source} by prps {__version__}: every key, defaults filled in."]
    def unset(v: Any) -> bool:  # optional keys left unset hold NaN
        return isinstance(v, float) and math.isnan(v) or (
            isinstance(v, tuple) and any(isinstance(c, float) and math.isnan(c) for c in v))

    for sec, kv in res.items():
        lines.append(f"\n[{sec}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in kv.items() if not unset(v)]
    return "\n".join(lines) + "\n"


def _write_csv(path: Path, names: list[str], data: dict[str, np.ndarray], units: dict[str, str]) -> None:
    header = ",".join(f"{n} [{units.get(n, '-')}]" for n in names)
    table = np.column_stack([data[n] for n in names])
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.10g")


def write_run(outdir: Path, result: Result, case: Case, backend: str) -> Path:
    """Write a run's folder atomically; return it."""
    outdir = Path(outdir)
    outdir.parent.mkdir(parents=True, exist_ok=True)
    tmp = outdir.parent / f".{outdir.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    names, data, units = columns(result)
    _write_csv(tmp / "timeseries.csv", names, data, units)
    np.savez(tmp / "timeseries.npz", **{n: data[n] for n in names})
    (tmp / "case.toml").write_text(resolved_toml(case))
    (tmp / "summary.json").write_text(json.dumps(summary(result, case, backend), indent=2) + "\n")
    old = outdir.parent / f".{outdir.name}.old-{os.getpid()}"
    if outdir.exists():
        os.replace(outdir, old)
    os.replace(tmp, outdir)
    if old.exists():
        shutil.rmtree(old)
    return outdir
