"""fpr.plot (needs the optional matplotlib extra)."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import ETA3, Q2, Q3


def test_import_fpr_does_not_import_matplotlib():
    code = "import sys, fpr; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_draw(three, two):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from fpr.plot import draw

    ax = draw(three, Q3, ETA3)
    assert len(ax.lines) > 0
    ax = draw(two, Q2, color="k")
    assert len(ax.lines) > 0
    with pytest.raises(ValueError):
        draw(three, np.zeros(3))


@pytest.fixture(scope="module")
def runs():
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import fpr

    return fpr.simulate("three_drones", duration=0.5, every=5), fpr.simulate("two_drones_sim", duration=0.5, every=5)


def test_plot_errors(runs):
    run, _ = runs
    fig = run.plot("errors")
    ax_m, ax_rad = fig.axes
    assert [ln.get_label() for ln in ax_m.lines] == ["x", "y", "z"]
    assert [ln.get_label() for ln in ax_rad.lines] == run.error_names[3:]
    for ln in ax_m.lines:
        k = run.error_names.index(ln.get_label())
        np.testing.assert_array_equal(ln.get_xdata(), run.t)
        np.testing.assert_array_equal(ln.get_ydata(), run.errors[:, k])
    assert ax_m.get_ylabel() == "error (m)" and "three_drones_thesis" in fig._suptitle.get_text()


def test_plot_trajectory(runs):
    for run in runs:
        fig = run.plot("trajectory")
        assert len(fig.axes) == len(run.reference_names)
        for k, ax in enumerate(fig.axes):
            ref, flown = ax.lines
            name = run.reference_names[k]
            unit = run.error_units[run.error_names.index(name)]
            assert ax.get_ylabel() == f"{name} ({unit})" and unit in ("m", "rad")
            np.testing.assert_array_equal(ref.get_ydata(), run.reference[:, k])
            name = run.reference_names[k]
            if name in run.coordinates:
                np.testing.assert_array_equal(flown.get_ydata(), run.q[:, run.coordinates.index(name)])
            else:
                np.testing.assert_allclose(flown.get_ydata(), run.reference[:, k] + run.errors[:, k])


def test_plot_rotors_attitude_thrust(runs):
    run, run2 = runs
    fig = run.plot("rotors")
    assert len(fig.axes) == 3
    np.testing.assert_array_equal(fig.axes[1].lines[0].get_ydata(), run.rotor_speeds[:, 1, 0])
    np.testing.assert_array_equal(fig.axes[1].lines[1].get_ydata(), run.commands[:, 1, 0])
    fig = run.plot("attitude")
    np.testing.assert_array_equal(fig.axes[2].lines[2].get_ydata(), run.eta[:, 7])
    np.testing.assert_array_equal(fig.axes[2].lines[3].get_ydata(), run.status["qa_desired"][:, 7])
    fig = run2.plot("attitude")
    assert [ax.get_ylabel() for ax in fig.axes] == [f"{n} (rad)" for n in run2.error_names[6:]]
    fig = run2.plot("thrust")
    np.testing.assert_array_equal(fig.axes[1].lines[1].get_ydata(), run2.status["alpha_hat"][:, 1])
    import fpr

    with pytest.raises(fpr.ParameterError, match="unknown plot kind"):
        run.plot("spaghetti")


def test_plot_without_matplotlib(runs, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"fpr\[plot\]"):
        runs[0].plot("errors")


def test_plot_crossing():
    """Fig. 5.11-5.14 layout for the crossing law through the T5.2 singularity: every line
    is the run's own array (errors, thrusts, blend factors), and the shaded zone is where
    the law's blend factors are below 1 — which must include the crossing of q2 = 0 on
    the plant (the singular configuration of the two-drone robot, §5.3)."""
    import matplotlib

    matplotlib.use("Agg")
    import fpr

    run = fpr.simulate("two_drones_sim", "singularity_two_drones", duration=26.0, every=10)
    assert run.controller == "crossing" and run.healthy
    fig = run.plot("crossing")
    ax_m, ax_rad, ax_f, ax_s = fig.axes
    m = [k for k, u in enumerate(run.error_units) if u == "m"]
    assert [ln.get_label() for ln in ax_m.lines] == [run.error_names[k] for k in m]
    for ln, k in zip(ax_m.lines, m):
        np.testing.assert_array_equal(ln.get_ydata(), run.errors[:, k])
    np.testing.assert_array_equal(ax_f.lines[0].get_ydata(), run.status["thrust"][:, 0])
    np.testing.assert_array_equal(ax_f.lines[1].get_ydata(), run.status["thrust_desired"][:, 0])
    np.testing.assert_array_equal(ax_s.lines[1].get_ydata(), run.status["blend_projection"])
    zone = np.minimum(run.status["blend_projection"], run.status["blend_kinematics"]) < 1.0
    q2 = run.q[:, run.coordinates.index("q2")]
    cross = np.flatnonzero(np.diff(np.sign(q2)) != 0)
    assert len(cross) >= 1, "the plant crosses q2 = 0"
    assert zone[cross].all(), "the crossing is inside the law's singular zone"
    assert 0 < zone.mean() < 0.5  # a zone around the crossing, not the whole flight
    assert len(ax_s.collections) >= 1  # the shading
    with pytest.raises(fpr.ParameterError, match="crossing"):
        fpr.simulate("two_drones_sim", "two_drones_thesis", duration=0.2).plot("crossing")


def test_every_robot_files_error_figure_is_written_as_png(tmp_path):
    """Issue 19 §3: the error figure of each robot file's default flight, written as PNG
    (what a person opens): a PNG file, with the axes labelled with their units, time in s,
    and one line per coordinate of that unit named after it."""
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import fpr
    from conftest import robot_path

    for name in ["three_drones", "two_drones_sim", "two_drones_prototype", "two_drones_nopivot", "pelican_single"]:
        run = fpr.simulate(fpr.Robot.load(robot_path(name)), duration=0.3, every=5)
        fig = run.plot("errors")
        out = tmp_path / f"{name}_errors.png"
        fig.savefig(out, dpi=60)
        head = out.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000, name
        units = [u for u in ("m", "rad") if u in run.error_units]
        assert [ax.get_ylabel() for ax in fig.axes] == [f"error ({u})" for u in units], name
        assert fig.axes[-1].get_xlabel() == "t (s)"
        for ax, u in zip(fig.axes, units):
            want = [n for n, uu in zip(run.error_names, run.error_units) if uu == u]
            assert [ln.get_label() for ln in ax.lines] == want, name
