"""The README examples run (in a scratch directory with the repository's robots/)."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

import fpr

ROOT = Path(__file__).resolve().parents[3]


def python_blocks(path):
    """The Python examples, but the daemon client's (test_daemon.py runs it against live processes)."""
    return [b for b in re.findall(r"```python\n(.*?)```", path.read_text(), re.S) if "fpr.daemon" not in b]


@pytest.mark.parametrize("readme", ["crates/fpr-py/README.md", "README.md"])
def test_readme_example_runs(readme, tmp_path, monkeypatch, capsys):
    blocks = python_blocks(ROOT / readme)
    assert len(blocks) == 1
    code = blocks[0]
    assert len(code.strip().splitlines()) <= 14
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, readme, "exec"), ns)
    out = capsys.readouterr().out
    assert "coordinate  unit" in out and "q1" in out
    assert isinstance(ns["run"], fpr.Run) and ns["run"].healthy
    assert ns["omega"].shape == (3, 4) and np.all(ns["omega"] > 0)
    log = ns["log"]
    assert os.path.getsize(tmp_path / "run.mcap") > 0
    np.testing.assert_allclose(log["/error"]["q1"], ns["run"].errors[9::10, 6], atol=1e-9, rtol=0)
