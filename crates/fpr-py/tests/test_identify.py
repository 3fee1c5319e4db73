"""fpr.identify (thesis §4.2, issue 12): a simulated 60 s Pelican flight with the
experiment's sensors identified from Python, against the plant's parameters as typed
here from T4.1 (robots/pelican_single.toml, × the scenario's kt_scale 1.02) — not
values computed by the code under test — and the typed errors on bad input."""

from pathlib import Path

import numpy as np
import pytest

import fpr

# The plant: T4.1 as written in robots/pelican_single.toml, k_t × kt_scale 1.02.
TRUTH = {"k_t": 1.43e-5 * 1.02, "MX": 9.63e-3, "MY": 2.18e-2, "MZ": -0.160, "XX": 3.65e-2, "YY": 3.25e-2}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("ident") / "identification.mcap"
    run = fpr.simulate("pelican_single", "pelican_identification", out=path)
    assert run.healthy
    return path


def test_identify_recovers_the_plant(flight):
    id = fpr.identify(flight, "pelican_single")
    assert id.drone and id.mass == pytest.approx(1.6758)  # T4.1's reference mass
    assert id.names == ["k_t", "k_d", "MX", "MY", "MZ", "XX", "YY", "ZZ", "XY", "XZ", "YZ"]
    v = dict(zip(id.names, id.values))
    assert abs(v["k_t"] / TRUTH["k_t"] - 1) < 5e-3, v["k_t"]
    # 5 % (the bound; today all within 0.5 %).
    for n, tol in [("MX", 0.05), ("MY", 0.05), ("MZ", 0.05), ("XX", 0.05), ("YY", 0.05)]:
        assert abs(v[n] / TRUTH[n] - 1) < tol, (n, v[n], TRUTH[n])
    # E4.25: no yaw excitation, ZZ and k_d not identified (NaN, a non-"identified" status).
    for n in ("ZZ", "k_d"):
        k = id.names.index(n)
        assert np.isnan(id.values[k]) and id.status[k] != "identified"
        assert id.chi[k] == id.file_values[k]  # kept from the file for flying
    ok = [s == "identified" for s in id.status]
    np.testing.assert_array_equal(np.isfinite(id.values), ok)
    np.testing.assert_array_equal(id.chi[ok], id.values[ok])
    assert np.all(id.sigma[ok] > 0) and np.allclose(id.sigma_percent[ok], 100 * id.sigma[ok] / np.abs(id.values[ok]))
    # The log's truth (the plant's metadata) is the typed truth.
    assert id.truth is not None and id.truth[0] == pytest.approx(TRUTH["k_t"], rel=1e-3)
    # Residuals (T4.1): F_z a few % of the thrust.
    r = id.residuals
    assert r["rms"].shape == (6,) and id.directions[2] == "F_z" and r["relative_pct"][2] < 5.0
    assert id.validation is None and id.windows is None
    t = id.table()
    assert "k_t" in t and f"{v['k_t']:.4e}"[:5] in t.replace("E", "e"), t
    # The identified file loads, with the identified k_t.
    robot = fpr.Robot.loads(id.to_toml())
    (d,) = robot.drones
    assert d.k_t == pytest.approx(v["k_t"], rel=1e-6)
    assert "Identification(" in repr(id)


def test_identify_options_match_the_command_line(flight, tmp_path):
    """The same options through `fpr identify` (the Rust command line, in process) and
    fpr.identify print the same table."""
    import subprocess
    import sys

    id = fpr.identify(flight, "pelican_single", method="wtls", window=10.0)
    w = id.windows
    assert w is not None and len(w["t"]) >= 3
    assert np.all(np.abs(w["k_t"] / w["truth"] - 1) < 0.01)  # within 1 % of the drifting truth
    r = subprocess.run(
        [sys.executable, "-m", "fpr", "identify", str(flight), "--robot", "pelican_single", "--method", "wtls", "--window", "10"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert id.table().strip() in r.stdout, (id.table(), r.stdout)


def test_identify_errors(flight, tmp_path):
    with pytest.raises(fpr.ParameterError) as e:
        fpr.identify(flight, "pelican_single", method="ols")
    assert e.value.field == "method" and e.value.value == "ols"
    with pytest.raises(fpr.ParameterError):
        fpr.identify(flight, "pelican_single", window=-1.0)
    # A log without the sensor channels (a flight logged without `[log] sensors`): refused,
    # naming the channel.
    plain = tmp_path / "plain.mcap"
    fpr.simulate("three_drones", "three_drones_thesis", duration=0.2, out=plain)
    with pytest.raises(fpr.IdentificationError, match="/rotor_commands") as e:
        fpr.identify(plain, "pelican_single")
    assert e.value.kind == "MissingChannel" and e.value.file.endswith("plain.mcap")
    # Damaged: a LogError naming the byte.
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(flight.read_bytes()[:5000])
    with pytest.raises(fpr.LogError, match=r"byte \d+"):
        fpr.identify(bad, "pelican_single")
    # An unknown drone.
    with pytest.raises(fpr.IdentificationError) as e:
        fpr.identify(flight, "pelican_single", drone="D9")
    assert e.value.kind == "NoSuchDrone"


@pytest.fixture(scope="module")
def with_validation(flight, tmp_path_factory):
    """The 60 s flight identified, cross-validated on a second flight (another seed, 30 s)."""
    val = tmp_path_factory.mktemp("ident_val") / "validation.mcap"
    run = fpr.simulate("pelican_single", "pelican_identification", seed=7, duration=30.0, out=val)
    assert run.healthy
    return fpr.identify(flight, "pelican_single", validate=val)


def _rms(x):
    return np.sqrt(np.mean(x**2, axis=0))


def test_series_reproduce_the_table(with_validation):
    """The RMS of measured − predicted, computed here from the series, is the residual of
    the table (computed in Rust on the kept columns, the others moved to the known side:
    another path); the measured side is the table's effort where every rotor coefficient
    is identified (F_x … m_y; m_z's k_d is kept from the file)."""
    id = with_validation
    for series, res, duration in ((id.series, id.residuals, 60.0), (id.validation_series, id.validation, 30.0)):
        t, m, p = series["time"], series["measured"], series["predicted"]
        n = len(t)
        assert n == res["rows"][0] and m.shape == (n, 6) and p.shape == (n, 6)
        assert 0.0 < t[0] and t[-1] < duration and np.allclose(np.diff(t), 0.1, atol=1e-6)  # 10 Hz rows
        np.testing.assert_allclose(_rms(p - m), res["rms"], rtol=1e-9)
        np.testing.assert_allclose(_rms(m)[:5], res["effort_rms"][:5], rtol=1e-9, atol=1e-12)
        # Not a copy: the model explains the thrust row to a few % of it, and not exactly.
        assert 0.0 < res["rms"][2] < 0.05 * _rms(m)[2]
    # predict() at the identified chi is the series.
    again = id.predict(id.chi, validation=True)
    np.testing.assert_array_equal(again["predicted"], id.validation_series["predicted"])


def test_truth_predicts_as_well_as_the_fit(with_validation):
    """The plant's true parameters (its robot file, pelican_single, with the scenario's
    k_t scale) predict the validation flight as well as the identified set, within the
    identified set's own residual plus a margin: the prediction depends on the parameters
    (the series are the model's, not the data's)."""
    import tomllib

    id = with_validation
    repo = Path(__file__).resolve().parents[3]
    with open(repo / "scenarios" / "pelican_identification.toml", "rb") as f:
        scale = tomllib.load(f)["actuators"]["kt_scale"][0]
    truth = fpr.Robot.load(repo / "robots" / "pelican_single.toml")
    (d,) = truth.drones
    chi = np.array(id.file_values)  # the file the identification read is the plant's
    assert chi[0] == pytest.approx(d.k_t)
    chi[0] *= scale
    np.testing.assert_allclose(chi, id.truth, rtol=1e-9)  # the log's truth agrees
    for validation, res in ((False, id.residuals), (True, id.validation)):
        s = id.predict(chi, validation=validation)
        rms_true = _rms(s["predicted"] - s["measured"])
        print("validation" if validation else "identification", "true:", rms_true, "fit:", res["rms"])
        for k in (2, 3, 4):  # F_z, m_x, m_y: the directions the rotors drive
            assert rms_true[k] <= 1.05 * res["rms"][k], (id.directions[k], rms_true[k], res["rms"][k])
    # A wrong set predicts worse: k_t 5 % off doubles the thrust row's residual at least.
    wrong = chi.copy()
    wrong[0] *= 1.05
    s = id.predict(wrong, validation=True)
    assert _rms(s["predicted"] - s["measured"])[2] > 2 * id.validation["rms"][2]
    with pytest.raises(fpr.DimensionError):
        id.predict(chi[:5])


def test_plot_identification(with_validation, flight):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    id = with_validation
    for validation, series, res in ((False, id.series, id.residuals), (True, id.validation_series, id.validation)):
        fig = id.plot(validation=validation)
        assert len(fig.axes) == 6
        for k, ax in enumerate(fig.axes):
            measured, predicted = ax.lines
            np.testing.assert_array_equal(measured.get_xdata(), series["time"])
            np.testing.assert_array_equal(measured.get_ydata(), series["measured"][:, k])
            np.testing.assert_array_equal(predicted.get_ydata(), series["predicted"][:, k])
            title = ax.get_title()
            assert title.startswith(id.directions[k])
            pct = res["relative_pct"][k]
            assert (f"{pct:.2f} %" if np.isfinite(pct) else "(-)") in title, title
    # fpr.plot.plot_identification is what ident.plot() calls; no validate log: refused.
    from fpr.plot import plot_identification

    plain = fpr.identify(flight, "pelican_single")
    assert len(plot_identification(plain).axes) == 6 and plain.validation_series is None
    with pytest.raises(fpr.ParameterError):
        plain.plot(validation=True)
    with pytest.raises(fpr.ParameterError):
        plain.predict(plain.chi, validation=True)


def test_imu_route_estimates_the_accelerometer_bias(flight):
    """The IMU route (issue 12): the log's accelerometer bias (drawn by the sensor model)
    reads as thrust through E4.9; ``accel_bias="estimate"`` (the default) solves it with
    the force rows, ``"none"`` keeps the readings, a given bias is subtracted as it is."""
    kt = lambda i: dict(zip(i.names, i.values))["k_t"]
    est = fpr.identify(flight, "pelican_single", source="imu")
    none = fpr.identify(flight, "pelican_single", source="imu", accel_bias="none")
    zero = fpr.identify(flight, "pelican_single", source="imu", accel_bias=[0.0, 0.0, 0.0])
    assert abs(kt(est) / TRUTH["k_t"] - 1) < 0.01, kt(est)
    assert abs(kt(none) / TRUTH["k_t"] - 1) > 0.02, kt(none)
    assert kt(zero) == kt(none)  # a zero bias given is no bias
    with pytest.raises(fpr.ParameterError):
        fpr.identify(flight, "pelican_single", source="imu", accel_bias="maybe")
    with pytest.raises(fpr.ParameterError):
        fpr.identify(flight, "pelican_single", source="imu", accel_bias=[0.0, float("nan"), 0.0])


# The whole robot: the plant flies robots/two_drones_prototype.toml with k_t × 1.03
# (scenario two_drones_prototype_identification); its base values are the file's, so the
# file's values are the truth of every base parameter, typed here for B1.MX (the
# worst-determined one, T4.5: m·x_G of the first arm, 0.129 kg × 0.2116 m).
B1_MX = 2.73e-2


@pytest.fixture(scope="module")
def whole_flight(tmp_path_factory):
    path = tmp_path_factory.mktemp("whole") / "whole.mcap"
    run = fpr.simulate("two_drones_prototype", "two_drones_prototype_identification", out=path)
    assert run.healthy
    return path


def test_identify_whole_robot(whole_flight):
    w = fpr.identify_whole(whole_flight, "two_drones_prototype")
    assert w.unidentified == "file"
    v, s, st = w.values, w.sigma, w.status
    assert len(w.names) == len(v) == len(s) == len(st) == len(w.file_values)
    names = dict(zip(w.names, range(len(w.names))))
    # Both drones' k_t within 0.5 % of the log's truth (the file's × kt_scale).
    truth_kt = w.truth_kt
    assert truth_kt is not None and truth_kt == pytest.approx([1.42e-5 * 1.03, 1.37e-5 * 1.03])
    for d, kt in zip(["D1", "D2"], truth_kt):
        i = names[f"{d}.k_t"]
        assert st[i] == "identified" and abs(v[i] / kt - 1) < 5e-3, (d, v[i])
    # Every identified base parameter within 5 % of the file's (= the plant's) value.
    n_id = 0
    for i, (name, status) in enumerate(zip(w.names, st)):
        if status == "identified" and not name.endswith("k_t"):
            n_id += 1
            assert abs(v[i] / w.file_values[i] - 1) < 0.05, (name, v[i], w.file_values[i])
        if status == "known":
            assert s[i] == 0 and v[i] == w.file_values[i]
        if status not in ("identified", "known"):
            assert np.isnan(v[i])
    assert n_id >= 7, n_id
    assert w.file_values[names["B1.MX"]] == pytest.approx(B1_MX)
    # Thesis's rule: the non-identified parameters at zero bias B1.MX more (measured on
    # this seed: −5.3 % against −2.3 %).
    z = fpr.identify_whole(whole_flight, "two_drones_prototype", unidentified="zero")
    assert z.unidentified == "zero"
    err = lambda r: abs(r.values[names["B1.MX"]] / B1_MX - 1)  # noqa: E731
    print(f"B1.MX error: held at the file {100 * err(w):.2f} %, zero {100 * err(z):.2f} %")
    assert err(w) < err(z)
    # The series reproduce the table's residuals; the unused rows are the base's noise.
    ser, res = w.series, w.residuals
    n = len(ser["time"])
    assert ser["measured"].shape == ser["predicted"].shape == (n, len(w.coordinates))
    rms = np.sqrt(np.mean((ser["predicted"] - ser["measured"]) ** 2, axis=0))
    np.testing.assert_allclose(rms, res["rms"], rtol=1e-9)
    used = dict(zip(w.coordinates, w.rows_used))
    assert used["z"] and used["q2"] and not used["psi"]
    assert "held at the robot file's values" in w.table()
    # The identified robot file loads, with the identified k_t.
    text = w.to_toml()
    assert "identified by `fpr identify --whole`" in text
    ident = fpr.Robot.loads(text, "identified.toml")
    assert ident.drones[0].k_t == pytest.approx(v[names["D1.k_t"]], rel=1e-12)
    assert "WholeIdentification(robot='two_drones_prototype'" in repr(w)
    # Bad input.
    with pytest.raises(fpr.ParameterError) as e:
        fpr.identify_whole(whole_flight, "two_drones_prototype", unidentified="cad")
    assert e.value.field == "unidentified"
    with pytest.raises(fpr.ParameterError):
        fpr.identify_whole(whole_flight, "two_drones_prototype", assembly="middle")
    with pytest.raises(fpr.IdentificationError) as e:
        fpr.identify_whole(whole_flight, "pelican_single")
    assert e.value.kind == "Robot"
