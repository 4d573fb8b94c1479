"""agents/sweep.py: a CI-sized sweep on local Ray at the column level, a killed trial retried, and the sweep
restored; the YAML's checks."""

from __future__ import annotations

import csv

import pytest

pytest.importorskip("ray")

from agents.sweep import check_spec, flags, load_spec, run_sweep  # noqa: E402


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_two_trial_sweep_finishes_retries_a_killed_trial_and_resumes(tmp_path, ray_local):
    """Two evaluation trials (greedy and trace at the column level); each trial's first attempt kills its own
    worker at its report (``_fault_once``): both are retried and finish, the table has both with their scores, and
    restoring the finished sweep keeps them."""
    marks = tmp_path / "faults"
    spec = dict(kind="evaluate", space={"policy": {"grid": ["greedy", "trace"]}},
                fixed={"targets": ["L"], "episodes": 1, "preset": "column", "device": "cpu", "max_steps": 60,
                       "_fault_once": str(marks)},
                metric="score", max_failures=1, resources={"cpu": 1})
    out = run_sweep(spec, tmp_path / "sweeps", "ci", verbose=0)
    rows = {r["policy"]: r for r in out["rows"]}
    assert set(rows) == {"greedy", "trace"} and all(r["status"] == "ok" for r in rows.values())
    assert len(list(marks.iterdir())) == 2  # both first attempts were killed
    assert rows["trace"]["score"] > 0.0 and 0.0 <= rows["greedy"]["score"] <= 1.0
    with open(tmp_path / "sweeps" / "ci" / "sweep_results.csv") as f:
        table = list(csv.DictReader(f))
    assert {r["policy"] for r in table} == {"greedy", "trace"}
    assert (tmp_path / "sweeps" / "ci" / "sweep.png").stat().st_size > 0
    again = run_sweep(spec, tmp_path / "sweeps", "ci", resume=True, verbose=0)
    assert {r["policy"]: r["score"] for r in again["rows"]} == {k: r["score"] for k, r in rows.items()}


def test_spec_checks_and_flags():
    assert flags({"imitate_learning_rate": 0.001, "batched": True, "targets": ["A", "B"], "_threads": 1}) == \
        ["--imitate-learning-rate", "0.001", "--batched", "--targets", "A", "B"]
    with pytest.raises(ValueError, match="unknown key"):
        check_spec({"space": {"seed": {"grid": [0]}}, "spaces": {}})
    with pytest.raises(ValueError, match="space.seed"):
        check_spec({"space": {"seed": [0, 1]}})
    with pytest.raises(ValueError, match="kind"):
        check_spec({"kind": "deploy", "space": {"seed": {"grid": [0]}}})
    with pytest.raises(ValueError, match="scheduler"):
        check_spec({"space": {"seed": {"grid": [0]}}, "scheduler": {"hyperband": {}}})
    spec = load_spec("agents/hyperparams/sweep_carve.yml")
    assert spec["kind"] == "train" and spec["metric"] == "validation_score"
