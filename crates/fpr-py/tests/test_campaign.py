"""fpr.campaign: the rows of `fpr campaign` (same Rust code), the same table for 1 and 2
workers, on Ray and after a kill and a resume, invalid dispersions refused before any run."""

import csv
import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import fpr

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

DISPERSIONS = {"k_t": "normal:0:0.05", "mass.D2": "uniform:-0.1:0.1", "noise": "truncnormal:0.01:0.005:0:0.02"}


def test_one_and_two_workers_and_the_cli_give_the_same_rows(tmp_path):
    kw = dict(runs=4, dispersions=DISPERSIONS, seed=3, duration=0.3, progress=False)
    t1 = fpr.campaign("two_drones_thesis", out=tmp_path / "one.parquet", jobs=1, **kw)
    t2 = fpr.campaign("two_drones_thesis", out=tmp_path / "two.parquet", jobs=2, **kw)
    assert t1.equals(t2)
    assert pq.read_table(tmp_path / "one.parquet").equals(t1)
    assert not (tmp_path / "one.parquet.parts").exists()
    assert t1.column("run").to_pylist() == [0, 1, 2, 3]
    assert t1.column_names[:6] == ["run", "seed", "fpr_version", "k_t", "mass.D2", "noise"]
    assert set(t1.column("fpr_version").to_pylist()) == {fpr.__version__}
    # The command line's CSV: the same values, bit for bit.
    args = ["fpr", "campaign", "two_drones_thesis", "--runs", "4", "--seed", "3", "--duration", "0.3", "--jobs", "2"]
    for k, v in DISPERSIONS.items():
        args += ["--dispersion", f"{k}={v}"]
    args += ["--quiet", "--out", str(tmp_path / "cli.csv")]
    assert fpr._fpr._cli(args) == 0
    with open(tmp_path / "cli.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == t1.column_names
    for r, (k, col) in ((r, kc) for r in range(4) for kc in enumerate(t1.columns)):
        v, s = col[r].as_py(), rows[r + 1][k]
        if isinstance(v, bool):
            assert s == str(v).lower()
        elif v is None:
            assert s == ""
        elif isinstance(v, float):
            assert float(s) == v, (t1.column_names[k], s, v)
        else:
            assert s == str(v)


def test_a_killed_campaign_resumes_to_the_same_table(tmp_path):
    kw = dict(runs=8, dispersions=DISPERSIONS, seed=5, duration=8.0, progress=False)
    whole = fpr.campaign("two_drones_thesis", out=tmp_path / "whole.parquet", jobs=1, **kw)
    out = tmp_path / "cut.parquet"
    script = textwrap.dedent(
        f"""
        import fpr
        fpr.campaign("two_drones_thesis", out={str(out)!r}, jobs=1, **{kw!r})
        """
    )
    p = subprocess.Popen([sys.executable, "-c", script])
    parts = tmp_path / "cut.parquet.parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and p.poll() is None:
        if parts.exists() and len(list(parts.glob("*.parquet"))) >= 2:
            break
        time.sleep(0.005)
    assert p.poll() is None, "the campaign ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    kept = len(list(parts.glob("*.parquet")))
    assert 2 <= kept < 8 and not out.exists(), kept
    with pytest.raises(FileExistsError):
        fpr.campaign("two_drones_thesis", out=out, jobs=2, **kw)
    resumed = fpr.campaign("two_drones_thesis", out=out, jobs=2, resume=True, **kw)
    assert resumed.equals(whole)
    assert pq.read_table(out).equals(whole)
    # Another seed's rows are refused, naming the run.
    with pytest.raises(ValueError, match="seed"):
        fpr.campaign("two_drones_thesis", out=out, resume=True, **{**kw, "seed": 6})


def test_invalid_dispersions_are_refused_before_any_run(tmp_path):
    out = tmp_path / "x.parquet"
    for d, names in [
        ({"k_t": "normal:0:-0.05"}, ["-0.05"]),
        ({"foo": "normal:0:1"}, ["foo"]),
        ({"mass": "fixed:-2"}, ["mass", "-2"]),
        ({"mass.D7": "fixed:0.1"}, ["D7"]),
        ({"motor_delay": "fixed:3"}, ["actuators.motor_delay", "3"]),
    ]:
        with pytest.raises(fpr.ParameterError) as e:
            fpr.campaign("two_drones_thesis", runs=3, dispersions=d, out=out, duration=0.1)
        for n in names:
            assert n in str(e.value), (d, str(e.value))
        assert not out.exists() and not (tmp_path / "x.parquet.parts").exists()
    with pytest.raises(fpr.ScenarioError, match="nope"):
        fpr.campaign("nope", runs=1, out=out)
    # On Ray too, before Ray is imported or started.
    with pytest.raises(fpr.ParameterError, match="foo"):
        fpr.campaign("two_drones_thesis", runs=3, dispersions={"foo": "normal:0:1"}, backend="ray", out=out)
    with pytest.raises(ValueError, match="'local' or 'ray'"):
        fpr.campaign("two_drones_thesis", runs=1, backend="dask", out=out)
    with pytest.raises(ValueError, match="backend='ray'"):
        fpr.campaign("two_drones_thesis", runs=1, address="auto", out=out)
    assert not out.exists() and not (tmp_path / "x.parquet.parts").exists()


def test_the_runner_pickles_and_gives_the_same_row():
    r = fpr.CampaignRunner("two_drones_thesis", 2, ["k_t=normal:0:0.05"], 9, 0.2)
    back = pickle.loads(pickle.dumps(r))
    assert back.columns == r.columns and back.dispersions == r.dispersions
    assert back.run(1) == r.run(1)
    assert r.run(1)[1] == r.run_seed(1) and list(r.run(1)[3:4]) == r.draws(1)
    with pytest.raises(ValueError, match="2 runs"):
        r.run(2)


def test_campaign_figures(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from fpr.plot import plot_campaign

    t = fpr.campaign(
        "two_drones_thesis", runs=6, dispersions=DISPERSIONS, seed=1, duration=0.3, out=tmp_path / "c.parquet", progress=False
    )
    n_max = sum(1 for c in t.column_names if c.startswith("max_"))
    fig = plot_campaign(t)
    assert sum(ax.get_visible() for ax in fig.axes) == n_max
    fig = plot_campaign(t, "scatter", metrics=["max_y1", "max_z1"], against="mass.D2")
    assert [ax.get_xlabel() for ax in fig.axes] == ["mass.D2", "mass.D2"]
    fig = plot_campaign(t, "failures")
    assert len(fig.axes[0].patches) == 4
    # A dict of columns (e.g. the CLI's CSV read by the csv module: strings) draws too.
    cols = {c: [str(v).lower() if isinstance(v, bool) else v for v in t.column(c).to_pylist()] for c in t.column_names}
    plot_campaign(cols, "scatter", metrics=["max_y1"])
    with pytest.raises(fpr.ParameterError, match="against"):
        plot_campaign(t, "scatter", against="nope")
    with pytest.raises(fpr.ParameterError, match="kind"):
        plot_campaign(t, "pie")


def _ray():
    """Ray, or a visible skip without it; CI (CI=true) installs it and fails without."""
    if os.environ.get("CI") == "true":
        import ray  # scripts/test-all.sh installs Ray in the test venv

        return ray
    return pytest.importorskip("ray", reason="backend='ray' needs Ray (pip install 'fpr[ray]'); CI runs this test")


def _same_values(a, b):
    assert a.schema.equals(b.schema)
    for c in a.column_names:
        assert a.column(c).to_pylist() == b.column(c).to_pylist(), c
    assert a.equals(b)


def test_ray_gives_the_rows_of_one_local_worker(tmp_path, capfd):
    ray = _ray()
    kw = dict(runs=4, dispersions=DISPERSIONS, seed=3, duration=0.3)
    local = fpr.campaign("two_drones_thesis", out=tmp_path / "local.parquet", jobs=1, progress=False, **kw)
    # fpr.campaign starts a local Ray cluster of 2 CPUs, flies 2 runs at a time, stops it.
    on_ray = fpr.campaign(
        "two_drones_thesis",
        backend="ray",
        ray_init_kwargs={"num_cpus": 2, "include_dashboard": False},
        out=tmp_path / "ray.parquet",
        progress=True,
        **kw,
    )
    assert not ray.is_initialized()
    _same_values(local, on_ray)
    assert pq.read_table(tmp_path / "ray.parquet").equals(local)
    assert not (tmp_path / "ray.parquet.parts").exists()
    assert "4/4 runs, 0 failed" in capfd.readouterr().err


def test_ray_resumes_local_parts_on_a_running_cluster(tmp_path):
    ray = _ray()
    kw = dict(runs=6, dispersions=DISPERSIONS, seed=4, duration=0.3, progress=False)
    whole = fpr.campaign("two_drones_thesis", out=tmp_path / "whole.parquet", jobs=2, **kw)
    # A campaign cut after runs 0 and 3 (its parts, as fpr.campaign writes them).
    out = tmp_path / "cut.parquet"
    parts = tmp_path / "cut.parquet.parts"
    parts.mkdir()
    for i in (0, 3):
        pq.write_table(whole.slice(i, 1), parts / f"run-{i:08d}.parquet")
    ray.init(num_cpus=2, include_dashboard=False)
    try:
        # A cluster already up is used as it is (and left running); its options cannot change.
        with pytest.raises(ValueError, match="already initialised"):
            fpr.campaign("two_drones_thesis", out=out, backend="ray", resume=True, address="auto", **kw)
        resumed = fpr.campaign("two_drones_thesis", out=out, backend="ray", resume=True, **kw)
        assert ray.is_initialized()
    finally:
        ray.shutdown()
    _same_values(whole, resumed)
    assert pq.read_table(out).equals(whole)
