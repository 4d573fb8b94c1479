"""The README's worked example runs as written."""

import re
from pathlib import Path

import numpy as np


def _blocks() -> list[str]:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, re.S)


def test_readme_env_example_runs(device):
    """Executes the README's IceCarve-v2 block: make, reset, step and render work as shown."""
    code = next(b for b in _blocks() if "IceCarve-v2" in b)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - our own documentation
    assert ns["frame"].shape == (384, 384, 3) and ns["env"].observation_space.contains(ns["obs"])


def test_readme_example_runs():
    """Executes the README's simulator block and checks what it claims to return."""
    code = next(b for b in _blocks() if b.startswith("import sim"))
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - our own documentation
    s = ns["s"]
    assert ns["x"].shape == (s.n_particles, 3) and np.isfinite(ns["T"]).all()
    assert ns["depth"].shape == (8, 8)
    assert abs(ns["ledger"]["balance_error"]) < 1e-3 * abs(ns["ledger"]["heat_emitter"]) + 1e-9
    assert ns["ledger"]["heat_emitter"] > 0
