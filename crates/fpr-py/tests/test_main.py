"""``python -m fpr``: the ``fpr`` command line from Python (the same Rust code as the binary)."""

import subprocess
import sys
from pathlib import Path

import fpr


def run(args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "fpr", *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def test_fly_writes_the_table_and_the_log_outside_the_checkout(tmp_path):
    # tmp_path has none of the repository's files: the scenario, robot and trajectory are
    # the ones embedded in the extension.
    r = run(["fly", "--duration", "0.5", "--out", "run.mcap", "--seed", "3"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "three_drones_thesis" in r.stdout and "mean |e|" in r.stdout and "theta_D3" in r.stdout
    log = fpr.read_mcap(tmp_path / "run.mcap")
    assert len(log["/error"]["q1"]) > 0
    # The default log name is the scenario's.
    r = run(["fly", "two_drones_prototype", "--duration", "0.3"], tmp_path)
    assert r.returncode == 0, r.stderr
    assert "estimation errors" in r.stdout and (tmp_path / "experiment_54s_low.mcap").stat().st_size > 0


def test_usage_errors_and_listings(tmp_path):
    r = run(["fly", "--sed", "3"], tmp_path)
    assert r.returncode == 2
    assert "--seed" in r.stderr and "--metrics-from" in r.stderr and "python -m fpr fly" in r.stderr
    r = run(["fly", "--scenario", "nowhere"], tmp_path)
    assert r.returncode == 1 and "experiment_54s_high" in r.stderr
    r = run(["scenarios"], tmp_path)
    assert r.returncode == 0 and "two_drones_thesis" in r.stdout
    r = run(["robots"], tmp_path)
    assert r.returncode == 0 and "two_drones_nopivot" in r.stdout
    r = run(["--help"], tmp_path)
    assert r.returncode == 0 and "fly" in r.stdout and "scenarios" in r.stdout
    r = run(["--version"], tmp_path)
    assert r.returncode == 0 and fpr.__version__ in r.stdout


def test_main_function_returns_the_exit_code(tmp_path, monkeypatch, capfd):
    from fpr.__main__ import main

    monkeypatch.chdir(tmp_path)
    assert main(["fly", "--duration", "0.2", "--no-log", "--quiet"]) == 0
    out = capfd.readouterr().out
    assert "q1" in out and not list(Path(tmp_path).iterdir())
    assert main(["jump"]) == 2
