"""agents/baselines.py and agents/evaluate.py: scripted policies over the public env, evaluation output."""

import ast
import csv
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import icecarve_env  # noqa: F401  (registers IceCarve-v2)
from agents.baselines import POLICY_NAMES, RandomPolicy, TaskGeometry, TracePolicy, make_policy, plan_stops
from agents.evaluate import EPISODE_COLUMNS, SUMMARY_COLUMNS, evaluate, summarise

REPO = Path(__file__).resolve().parents[1]
#: The summary columns the issue documents (the CSV may carry more after them).
DOCUMENTED = ["policy", "target", "episodes", "score_mean", "score_std", "iou_mean", "iou_std", "depth_error_mm_mean",
              "depth_error_mm_std", "energy_kj_mean", "energy_kj_std", "off_target_mm_mean", "off_target_mm_std",
              "steps_mean", "wall_s_mean"]


def test_trace_beats_random_on_fixed_seeds(device):
    """On a fixed seed set and a short episode, the path tracer far outscores random actions, episode by episode."""
    rows = evaluate(["trace", "random"], ["I"], episodes=2, seed=0, max_steps=80, device=device)
    by = {(r["policy"], r["seed"]): r for r in rows}
    for seed in (0, 1):
        trace, rand = by[("trace", seed)], by[("random", seed)]
        assert trace["iou"] > 0.6 and trace["iou"] > rand["iou"] + 0.4, (trace, rand)
        assert trace["score"] > rand["score"] + 0.4, (trace, rand)
        assert trace["off_target_mm"] < 0.1 and not trace["unstable"]


def test_evaluate_and_summarise_have_the_documented_columns(device):
    """evaluate() gives one row per episode and summarise() mean/std rows with the documented columns."""
    rows = evaluate(["idle", "random"], ["A", "O"], episodes=2, seed=3, max_steps=3, device=device)
    assert len(rows) == 2 * 2 * 2
    assert all(list(r) == list(EPISODE_COLUMNS) for r in rows)
    assert {r["seed"] for r in rows} == {3, 4} and all(r["steps"] == 3 and r["truncated"] for r in rows)
    idle = [r for r in rows if r["policy"] == "idle"]
    assert all(r["energy_kj"] == 0 and r["score"] == 0 and r["off_target_mm"] == 0 for r in idle)
    summary = summarise(rows)
    assert [(s["policy"], s["target"]) for s in summary] == [
        ("idle", "A"), ("idle", "O"), ("idle", "all"), ("random", "A"), ("random", "O"), ("random", "all")]
    for s in summary:
        assert list(s)[: len(DOCUMENTED)] == DOCUMENTED and list(s) == list(SUMMARY_COLUMNS)
        assert s["episodes"] == (4 if s["target"] == "all" else 2)
    rand_a = [r["energy_kj"] for r in rows if r["policy"] == "random" and r["target"] == "A"]
    assert summary[3]["energy_kj_mean"] == pytest.approx(np.mean(rand_a))
    assert summary[3]["energy_kj_std"] == pytest.approx(np.std(rand_a))


def test_cli_writes_csv_and_json_with_the_documented_columns(device, tmp_path):
    """`python -m agents.evaluate` prints a table and writes CSV and JSON with the documented columns."""
    out = tmp_path / "res" / "baselines"
    cmd = [sys.executable, "-m", "agents.evaluate", "--policies", "trace", "idle", "--targets", "A", "--episodes", "1",
           "--max-steps", "3", "--device", device, "--out", str(out), "--quiet"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "trace" in proc.stdout and "idle" in proc.stdout
    with open(out.with_suffix(".csv"), newline="") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
    assert reader.fieldnames[: len(DOCUMENTED)] == DOCUMENTED
    assert {"machine", "date", "preset", "device"} <= set(reader.fieldnames)
    assert [(r["policy"], r["target"], r["episodes"], r["steps_mean"]) for r in rows] == [
        ("trace", "A", "1", "3"), ("idle", "A", "1", "3")]
    data = json.loads(out.with_suffix(".json").read_text())
    assert data["meta"]["preset"] == "surface_flux" and data["meta"]["max_steps"] == 3
    assert [list(s) for s in data["summary"]] == [list(SUMMARY_COLUMNS)] * 2
    assert len(data["episodes"]) == 2 and list(data["episodes"][0]) == list(EPISODE_COLUMNS)


def test_policies_give_valid_actions_with_several_emitters_and_flat_observations(device):
    """Every scripted policy returns in-space float32 actions for 2 emitters, on dict and flat observations."""
    for obs_mode in ("dict", "flat"):
        env = gym.make("IceCarve-v2", target="O", n_emitters=2, obs_mode=obs_mode, device=device, horizon=4)
        for name in POLICY_NAMES:
            policy = make_policy(name, env, seed=0)
            obs, _ = env.reset(seed=0)
            done = False
            while not done:
                action = policy(obs)
                assert action.dtype == np.float32 and env.action_space.contains(action), (name, action)
                obs, _, terminated, truncated, _ = env.step(action)
                done = terminated or truncated
        env.close()
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("nope", env)


def test_trace_plan_covers_the_target_and_splits_among_emitters():
    """The tracer's stops cover every target cell exactly once, and several emitters share the path."""
    from icecarve_env.targets import make_target

    mask = make_target("B", (32, 32), np.random.default_rng(0), min_stroke=3.6)[0] >= 0.5
    stops = plan_stops(mask, mask)
    owner = np.zeros(mask.shape, dtype=int)
    for s in stops:
        owner[s.cells] += 1
    np.testing.assert_array_equal(owner, mask.astype(int))
    assert np.mean([len(s.cells[0]) for s in stops]) > 2.5  # mostly 4-cell corner stops, not cell by cell

    geom = TaskGeometry(nx=32, ny=32, n_emitters=3, cells_per_action=2.0)
    policy = TracePolicy(geom)
    obs = {"depth": np.zeros((1, 32, 32), np.float32), "target": mask[None].astype(np.float32),
           "emitters": np.array([0, 0, -1, 0.5, 0.5, -1, -0.5, 0.5, -1], np.float32)}
    action = policy(obs)
    lanes = policy.planned_stops
    assert action.shape == (9,) and len(lanes) == 3 and all(len(lane) > 0 for lane in lanes)
    assert sum(len(lane) for lane in lanes) == len(stops)


def test_random_policy_is_seeded_and_leaves_the_global_rng_alone():
    """The random baseline draws from its own seeded Generator: reproducible, global NumPy RNG untouched."""
    state = np.random.get_state()[1].copy()
    a, b = RandomPolicy(2, seed=5), RandomPolicy(2, seed=5)
    xs = [a(None) for _ in range(3)]
    np.testing.assert_array_equal(xs, [b(None) for _ in range(3)])
    a.reset(seed=5)
    np.testing.assert_array_equal(a(None), xs[0])
    assert not np.array_equal(xs[0], xs[1]) and xs[0].shape == (6,)
    np.testing.assert_array_equal(np.random.get_state()[1], state)


_REFLECTION = ("getattr", "setattr", "hasattr", "delattr")


def _private(name: str) -> bool:
    """A private (not dunder) attribute name."""
    return name.startswith("_") and not name.startswith("__")


def _violations(path: Path) -> list[str]:
    """Imports of sim, `.sim` accesses and private attributes read off an env in one source file."""
    tree = ast.parse(path.read_text(), filename=str(path))
    # names bound to an env (u = env.unwrapped, twin = planning_env(...)): their private attributes count too
    envs = {t.id for node in ast.walk(tree) if isinstance(node, ast.Assign)
            and any(k in ast.unparse(node.value) for k in ("env", "unwrapped"))
            for t in node.targets if isinstance(t, ast.Name)}
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            bad += [f"import {a.name}" for a in node.names if a.name.split(".")[0] == "sim"]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "sim":
            bad.append(f"from {node.module} import ...")
        elif isinstance(node, ast.Attribute):
            base = ast.unparse(node.value)
            if node.attr == "sim":
                bad.append(f"{base}.sim")
            elif _private(node.attr) and ("env" in base or "unwrapped" in base or base in envs):
                bad.append(f"{base}.{node.attr}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _REFLECTION
              and len(node.args) > 1 and isinstance(node.args[1], ast.Constant)):
            name = str(node.args[1].value)
            if name == "sim" or _private(name):
                bad.append(ast.unparse(node))
    return [f"{path.relative_to(REPO)}: {b}" for b in bad]


def test_agents_use_only_the_public_env_interface():
    """Nothing in agents/ imports sim, touches an env's .sim or reads an env's private attributes."""
    files = sorted((REPO / "agents").rglob("*.py"))
    assert {"baselines.py", "evaluate.py"} <= {f.name for f in files}
    bad = [v for f in files for v in _violations(f)]
    assert not bad, bad


def test_stops_policy_is_memoryless_and_carves_like_trace(device):
    """The memoryless tracer's action is a function of the observation alone (a fresh policy and one that has
    played an episode give the same action for the same observation: DAgger's labels are consistent), emitters
    take different stops, and on a letter at the column level it carves about as well as the tracer."""
    env = gym.make("IceCarve-v2", target="A", preset="column", action_mode="goto", horizon="auto", device=device)
    scores = {}
    for name in ("trace", "stops"):
        policy = make_policy(name, env)
        obs, _ = env.reset(seed=0)
        done, seen = False, []
        while not done:
            action = policy(obs)
            seen.append((obs, action))
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        scores[name] = info["score"]
        if name == "stops":
            fresh = make_policy("stops", env)
            for o, a in seen[::7]:
                np.testing.assert_array_equal(fresh(o), a)
    env.close()
    assert scores["stops"] > 0.8 and scores["stops"] > scores["trace"] - 0.03, scores

    from agents.baselines import StopsPolicy

    geom = TaskGeometry(nx=32, ny=32, n_emitters=2, cells_per_action=2.0)
    mask = np.zeros((32, 32), bool)
    mask[10:12, 4:28] = True
    obs = {"depth": np.zeros((1, 32, 32), np.float32), "target": mask[None].astype(np.float32),
           "emitters": np.array([-0.5, -0.3, -1, 0.5, -0.3, -1], np.float32)}
    policy = StopsPolicy(geom)
    policy(obs)
    assert not np.allclose(policy.goals[0], policy.goals[1])
    assert policy.goals[0][0] < 16 < policy.goals[1][0]  # each emitter takes the stops near it
