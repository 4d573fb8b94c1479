"""The trained model shipped in agents/models/: it loads from its sidecar alone and carves a held-out target."""

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MODEL = REPO / "agents" / "models" / "carve_dagger.zip"


def test_the_shipped_model_loads_from_its_sidecar_and_beats_random_on_a_held_out_target(tmp_path):
    """`python -m agents.evaluate --model agents/models/carve_dagger.zip` needs no other flag (algorithm, level,
    action mode and horizon come from the sidecar json); on a held-out target in a full episode at the column level
    the model's final score beats the random policy's by at least 0.3."""
    side = json.loads(MODEL.with_suffix(".json").read_text())
    assert side["env_kwargs"]["preset"] == "column" and side["algo"] == "ppo"
    out = tmp_path / "eval"
    cmd = [sys.executable, "-m", "agents.evaluate", "--model", str(MODEL), "--policies", "random", "--targets", "G",
           "--episodes", "1", "--device", "cpu", "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    data = json.loads(out.with_suffix(".json").read_text())
    score = {r["policy"]: r["score"] for r in data["episodes"]}
    print(f"\nscores on the held-out G: {score}")
    model = score.pop("ppo:carve_dagger")
    assert data["meta"]["preset"] == "column" and data["meta"]["max_steps"] == side["env_kwargs"]["horizon"]
    assert model >= score["random"] + 0.3
