"""The C backend against "today": the code of commit e32c387, the last commit on ``main`` before
the generated force and mass models and the state-driven deployment.

That commit's ``src`` is extracted from this repository's history (``git archive``) into a
temporary folder, and two workers (``benchmarks/cworker.py``) are started, one with that tree's
prps on ``PYTHONPATH`` and one with this tree's. Each compiles its own C on first use into the
kernel cache (``$PRPS_CACHE_DIR``, default ``~/.cache/prps``, keyed by the source's hash, so the
two builds never collide) with the same compiler (``$CC``, else cc, gcc, clang). The workers
set up the same states of both bundled cases (``cworker.PHASES``, ``cworker.state``) and are
timed in interleaved rounds: per round and per measurement, one worker then the other (the order
alternating), so a slow spell of the shared machine falls on both alike. A ratio is the median
over the rounds of that round's new/old time per evaluation; a case's ratio sums the time per
evaluation over the case's phases (one evaluation in each) before dividing.

Without that commit (a shallow clone, an export without ``.git``) the section says "baseline
unavailable" and why.
"""

from __future__ import annotations

import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

TODAY = "e32c387"
WORKER = Path(__file__).with_name("cworker.py")
ROOT = Path(__file__).resolve().parents[1]


def extract(root: Path, commit: str, dest: Path) -> str | None:
    """Extract ``commit``'s ``src`` folder into ``dest``; None, or why it cannot be had."""
    git = ["git", "-C", str(root)]
    try:
        repo = subprocess.run(git + ["rev-parse", "--git-dir"], capture_output=True, text=True)
    except OSError as e:
        return f"git not available ({e})"
    if repo.returncode != 0:
        return f"{root} is not a git repository"
    ok = subprocess.run(git + ["rev-parse", "--verify", "--quiet", f"{commit}^{{commit}}"],
                        capture_output=True, text=True)
    if ok.returncode != 0:
        shallow = subprocess.run(git + ["rev-parse", "--is-shallow-repository"],
                                 capture_output=True, text=True).stdout.strip()
        why = "a shallow clone" if shallow == "true" else "not in this repository's history"
        return f"commit {commit} not found ({why})"
    arc = subprocess.run(git + ["archive", "--format=tar", commit, "src"], capture_output=True)
    if arc.returncode != 0:
        return f"git archive {commit} failed: {arc.stderr.decode(errors='replace').strip()}"
    with tarfile.open(fileobj=io.BytesIO(arc.stdout)) as tf:
        if hasattr(tarfile, "data_filter"):
            tf.extractall(dest, filter="data")
        else:  # Python < 3.11.4
            tf.extractall(dest)  # noqa: S202 - our own repository's archive
    return None


class Worker:
    """A cworker.py subprocess with ``src`` on its PYTHONPATH."""

    def __init__(self, src: Path, n_batch: int) -> None:
        env = dict(os.environ, PYTHONPATH=str(src), OPENBLAS_NUM_THREADS="1")
        self.proc = subprocess.Popen([sys.executable, str(WORKER)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=env, cwd=str(src))
        self.setup = self.ask({"cmd": "setup", "n_batch": n_batch})

    def ask(self, cmd: dict) -> dict:
        self.proc.stdin.write(json.dumps(cmd) + "\n")
        self.proc.stdin.flush()
        for line in self.proc.stdout:
            if line.startswith("@@ "):
                ans = json.loads(line[3:])
                if "error" in ans:
                    raise RuntimeError(ans["error"])
                return ans
        err = self.proc.stderr.read()
        raise RuntimeError(f"worker exited ({self.proc.wait()}): {err[-1500:]}")

    def close(self) -> None:
        try:
            self.ask({"cmd": "quit"})
        except (RuntimeError, OSError, ValueError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def _states(key: str, n_batch: int) -> int:
    """States per call of a measurement."""
    return n_batch if key.rsplit("/", 1)[1].startswith("batch") else 1


def _median_ratio(new: list[float], old: list[float]) -> float:
    """Median over the rounds of new time / old time (rates: old / new)."""
    return float(statistics.median(o / n for n, o in zip(new, old, strict=True)))


def _time_rounds(workers: dict, rounds: int, seconds: float, n_batch: int) -> dict:
    """old/new -> key -> states per second in each round: every measurement both have, one
    worker then the other (the order alternating); then those only the new one has."""
    paired = sorted(set(workers["old"].setup["keys"]) & set(workers["new"].setup["keys"]))
    new_only = sorted(set(workers["new"].setup["keys"]) - set(paired))
    rates: dict[str, dict[str, list[float]]] = {"old": {}, "new": {}}
    for r in range(rounds):
        plan = [(("old", "new") if (r + i) % 2 == 0 else ("new", "old"), key)
                for i, key in enumerate(paired)] + [(("new",), key) for key in new_only]
        for order, key in plan:
            for which in order:
                got = workers[which].ask({"cmd": "rate", "key": key, "seconds": seconds})
                rates[which].setdefault(key, []).append(got["rate"] * _states(key, n_batch))
    return rates


def _per_phase(rates: dict) -> dict:
    out = {}
    for key, new in rates["new"].items():
        if key in rates["old"]:
            old = rates["old"][key]
            out[key] = {"new_per_s": float(statistics.median(new)),
                        "old_per_s": float(statistics.median(old)),
                        "ratio_new_over_old_time": _median_ratio(new, old)}
        else:  # Model.rhs(t, x, mode) now, against the old compiled Model.rhs
            old = rates["old"][key.rsplit("/", 1)[0] + "/one"]
            out[key] = {"new_per_s": float(statistics.median(new)),
                        "old_per_s (its Model.rhs)": float(statistics.median(old)),
                        "ratio_new_over_old_time": _median_ratio(new, old)}
    return out


def _weighted(rates: dict, keys: list, base: list, w: list, rounds: int) -> tuple:
    """Per round, sum w / rate over the phases, new and old; (new us, old us, median ratio)."""
    t_new = [sum(wi / rates["new"][k][r] for wi, k in zip(w, keys, strict=True))
             for r in range(rounds)]
    t_old = [sum(wi / rates["old"][k][r] for wi, k in zip(w, base, strict=True))
             for r in range(rounds)]
    return (float(statistics.median(t_new)) * 1e6, float(statistics.median(t_old)) * 1e6,
            float(statistics.median(n / o for n, o in zip(t_new, t_old, strict=True))))


def _per_case(rates: dict, weights: dict, rounds: int, n_batch: int) -> tuple[dict, dict]:
    from benchmarks.cworker import PHASES

    cases, used = {}, {}
    for name, phases in PHASES.items():
        labels = [p[0] for p in phases]
        w = weights.get(name) or dict.fromkeys(labels, 1.0)
        w = [w.get(lab, 0.0) / sum(w.values()) for lab in labels]
        used[name] = dict(zip(labels, w, strict=True))
        for what in ("one", "batch", "batch_1thread", "one_via_Model.rhs"):
            keys = [f"{name}/{lab}/{what}" for lab in labels]
            if not all(k in rates["new"] for k in keys):
                continue
            base = [f"{name}/{lab}/one" for lab in labels] if what == "one_via_Model.rhs" else keys
            row = {}
            for label, wt in (("", w), ("_equal_weights", [1.0 / len(labels)] * len(labels))):
                new, old, ratio = _weighted(rates, keys, base, wt, rounds)
                row[f"new_us_per_state{label}"] = new
                row[f"old_us_per_state{label}"] = old
                row[f"ratio_new_over_old_time{label}"] = ratio
            row["phases"] = len(keys)
            row["states_per_call"] = _states(keys[0], n_batch)
            cases[f"{name}/{what}"] = row
    return cases, used


def _start(tmp: Path, n_batch: int) -> tuple[dict, str | None]:
    """The old and the new worker, or why not."""
    why = extract(ROOT, TODAY, tmp)
    if why:
        return {}, why
    workers: dict = {}
    try:
        workers["old"] = Worker(tmp / "src", n_batch)
        workers["new"] = Worker(ROOT / "src", n_batch)
    except (RuntimeError, OSError) as e:
        for w in workers.values():
            w.close()
        return {}, str(e)
    return workers, None


def compare(seconds: float, rounds: int, n_batch: int = 4096,
            weights: dict[str, dict[str, float]] | None = None) -> dict:
    """The C backend now and at e32c387, interleaved (module doc). ``seconds``: per
    measurement and round. ``weights``: per case, each phase's share of a run (its time per
    evaluation is weighted so in the case's ratio; default: equal)."""
    out: dict = {"today": TODAY, "rounds": rounds, "batch": n_batch,
                 "states": "cworker.state: the same states in both, per case and phase; the "
                           "deploying phases in the deployment representation now"}
    with tempfile.TemporaryDirectory(prefix="prps_today_") as tmp:
        workers, why = _start(Path(tmp), n_batch)
        if why:
            out["baseline"] = f"baseline unavailable: {why}"
            return out
        try:
            for which, w in workers.items():
                out[f"prps_{which}"] = w.setup["prps"]
                out[f"api_{which}"] = w.setup["api"]
            out["phases"] = {k: {"new": v, "old": workers["old"].setup["info"][k]}
                             for k, v in workers["new"].setup["info"].items()}
            rates = _time_rounds(workers, rounds, seconds, n_batch)
        finally:
            for w in workers.values():
                w.close()
    out["per_phase"] = _per_phase(rates)
    out["per_case"], out["phase_weights"] = _per_case(rates, weights or {}, rounds, n_batch)
    return out
