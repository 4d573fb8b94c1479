"""The README's worked example runs as written."""

import re
from pathlib import Path

import numpy as np


def test_readme_example_runs():
    """Executes the README's Python block and checks what it claims to return."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)  # noqa: S102 - our own documentation
    s = ns["s"]
    assert ns["x"].shape == (s.n_particles, 3) and np.isfinite(ns["T"]).all()
    assert ns["depth"].shape == (8, 8)
    assert abs(ns["ledger"]["balance_error"]) < 1e-3 * abs(ns["ledger"]["heat_emitter"]) + 1e-9
    assert ns["ledger"]["heat_emitter"] > 0
