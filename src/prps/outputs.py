"""Diagnostics of a run as named time series (what the paper plots, Figs. 2-8), computed from
the finished states by the same model functions as the right-hand side, never stored by it."""

from __future__ import annotations

import numpy as np

from prps.model import Model
from prps.state import INDEX

#: name -> unit of every series :func:`series` returns
UNITS: dict[str, str] = {
    "t": "s", "phase": "-",
    "theta_pay_N_deg": "deg", "psi_pay_N_deg": "deg", "phi_pay_N_deg": "deg",
    "theta_par_N_deg": "deg", "psi_par_N_deg": "deg", "phi_par_N_deg": "deg",
    "theta_riser_deg": "deg", "psi_riser_deg": "deg",
    "theta_par_deg": "deg", "phi_par_deg": "deg", "psi_par_deg": "deg",
    "O1_x": "m", "O1_y": "m", "O1_z": "m", "O3_x": "m", "O3_y": "m", "O3_z": "m",
    "O1_east": "m", "O1_north": "m", "O3_east": "m", "O3_north": "m",
    "wind_east": "m/s", "wind_north": "m/s",
    "speed": "m/s", "descent_rate": "m/s",
    "alpha_pay_deg": "deg", "alpha_par_deg": "deg",
    "dynamic_pressure_pay": "Pa", "dynamic_pressure_par": "Pa", "wake_factor": "-", "density": "kg/m^3",
    "payload_aero_load": "N", "parachute_aero_load": "N", "riser_tension": "N",
    "riser_length": "m", "canopy_size": "-", "parachute_mass": "kg", "L_cm": "m",
}


def yzx_angles(C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Y-Z-X Euler angles (theta, psi, phi) of a frame from N, from N_C_B (..., 3, 3)."""
    theta = np.arctan2(-C[..., 2, 0], C[..., 0, 0])
    psi = np.arcsin(np.clip(C[..., 1, 0], -1.0, 1.0))
    phi = np.arctan2(-C[..., 1, 2], C[..., 1, 1])
    return theta, psi, phi


def series(model: Model, t: np.ndarray, x: np.ndarray) -> dict[str, np.ndarray]:
    """Every series of :data:`UNITS` at times ``t`` (n,) and states ``x`` (n, 24)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    kin, ms, loads, _ = model.evaluate(t, x)
    out: dict[str, np.ndarray] = {"t": t, "phase": model.schedule.phase(t) * np.ones_like(t)}
    deg = np.degrees
    for k, body in ((0, "pay"), (2, "par")):
        th, ps, ph = yzx_angles(kin.C_NB[:, k])
        out[f"theta_{body}_N_deg"], out[f"psi_{body}_N_deg"], out[f"phi_{body}_N_deg"] = (
            deg(th), deg(ps), deg(ph))
    for name in ("theta_riser", "psi_riser", "theta_par", "phi_par", "psi_par"):
        out[f"{name}_deg"] = deg(x[:, INDEX[name]])
    c, s = np.cos(model.wind.azimuth), np.sin(model.wind.azimuth)
    for i, name in ((0, "O1"), (4, "O3")):
        pos = kin.points[:, i]
        out[f"{name}_x"], out[f"{name}_y"], out[f"{name}_z"] = pos[:, 0], pos[:, 1], pos[:, 2]
        out[f"{name}_east"] = pos[:, 1] * c + pos[:, 2] * s  # Y = c E - s N, Z = s E + c N
        out[f"{name}_north"] = -pos[:, 1] * s + pos[:, 2] * c
    out["wind_east"], out["wind_north"] = model.wind.enu(x[:, INDEX["x0"]])
    v = x[:, [INDEX["dx0"], INDEX["dy0"], INDEX["dz0"]]]
    out["speed"] = np.linalg.norm(v, axis=1)
    out["descent_rate"] = -v[:, 0]
    zero = np.zeros_like(t)
    for body, load in (("pay", loads.payload), ("par", loads.parachute)):
        out[f"alpha_{body}_deg"] = deg(load.alpha) if load is not None else zero
        out[f"dynamic_pressure_{body}"] = load.q if load is not None else zero
    out["wake_factor"] = np.broadcast_to(loads.wake_factor, t.shape).astype(float)
    out["density"] = model.atmosphere.density(x[:, INDEX["x0"]])
    out["payload_aero_load"] = (np.linalg.norm(loads.payload.force, axis=-1)
                                if loads.payload is not None else zero)
    out["parachute_aero_load"] = (np.linalg.norm(loads.parachute.force, axis=-1)
                                  if loads.parachute is not None else zero)
    out["riser_tension"] = loads.tension
    out["riser_length"] = x[:, INDEX["L_riser"]]
    out["canopy_size"] = np.broadcast_to(ms.size.v, t.shape).astype(float)
    out["parachute_mass"] = ms.mass[:, 2]
    out["L_cm"] = ms.p[:, 3]
    return out
