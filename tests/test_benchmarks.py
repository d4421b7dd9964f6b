"""`make bench` runs (its smoke mode, tiny sizes) and reports every section. Timings are never
asserted here; that is `make bench`'s job."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import ROOT


@pytest.mark.slow
def test_benchmark_smoke_run_reports_every_section(tmp_path):
    out = tmp_path / "results.json"
    r = subprocess.run([sys.executable, "-m", "benchmarks", "--quick", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(out.read_text())
    for section in ("single_state_evals_per_s", "batched_state_evals_per_s", "end_to_end",
                    "flops_per_evaluation", "breakdown_single_state", "breakdown_c_per_state",
                    "many_trajectories_one_batch"):
        assert section in res
    assert "against the targets" in r.stdout
    for phase in res["breakdown_c_per_state"].values():  # every stage timed, the sum positive
        assert phase["total"] > 0 and all(v >= 0 for v in phase.values())
    s = res["single_state_evals_per_s"]
    # the baselines agree with prps on u_dot (the same check as tests/test_baselines.py)
    for key in ("usual_max_rel_diff", "pydy_max_rel_diff"):
        if key in s:
            assert s[key] < 1e-9, (key, s[key])
