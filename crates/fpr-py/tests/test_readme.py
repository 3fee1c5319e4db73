"""The README examples run (in a scratch directory with the repository's robots/)."""

import os
import re
from pathlib import Path

import numpy as np
import pytest

import fpr

ROOT = Path(__file__).resolve().parents[3]


def all_blocks(path):
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def python_blocks(path):
    """The Python examples, but the daemon client's (test_daemon.py runs it against live processes)
    and the closed loop on fpr.Plant (test_readme_plant_example_runs)."""
    return [b for b in all_blocks(path) if "fpr.daemon" not in b and "fpr.Plant" not in b]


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


def test_readme_plant_example_runs(tmp_path, monkeypatch, capsys):
    """The closed loop on fpr.Plant + fpr.Controller: the robot climbs 10 cm and holds there."""
    blocks = [b for b in all_blocks(ROOT / "crates/fpr-py/README.md") if "fpr.Plant" in b]
    assert len(blocks) == 1
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), ns)
    plant, robot, q_x = ns["plant"], ns["robot"], ns["q_x"]
    assert isinstance(plant, fpr.Plant) and plant.healthy
    assert abs(plant.t - 8.0) < 1e-9
    # Started 10 cm below the setpoint (z1, z2), overshoots (18 mm, the PID integral) and settles within 3 mm by 8 s.
    start = robot.kinematics(ns["hover"]["q"]).joint_points[:, 1:3].ravel()
    np.testing.assert_allclose(q_x - start, [0, 0.1, 0, 0.1], atol=1e-12)
    assert np.abs(ns["error"]).max() < 3e-3
    assert np.abs(plant.qd).max() < 0.05
    assert float(capsys.readouterr().out.split()[-1]) == pytest.approx(np.abs(ns["error"]).max())
