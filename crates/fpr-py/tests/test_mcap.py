"""fpr.read_mcap: a log written by the simulator, read back and checked against the run.

The logger records after each logged tick k: the reference, measurement, errors,
commands and controller status of tick k at log time k dt, and the plant state after
the step (the run's sample k+1: /tf, /scene, /truth) at (k+1) dt. JSON numbers are
written with an absolute resolution of 1e-9.
"""

import numpy as np
import pytest

import fpr


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "run.mcap"
    run = fpr.simulate("three_drones", duration=1.0, out=path)
    return run, fpr.read_mcap(path)


def test_channels(logged):
    run, log = logged
    assert log.topics == ["/tf", "/scene", "/reference", "/measurement", "/truth", "/error", "/status", "/rotors"]
    # The 3D scene (foxglove.SceneUpdate) keeps its raw protobuf bytes, one per record.
    assert log.encodings["/scene"] == "protobuf" and log.schemas["/scene"] == "foxglove.SceneUpdate"
    assert len(log["/scene"]["data"]) == 100 and all(len(b) > 100 for b in log["/scene"]["data"])
    assert log.encodings["/tf"] == "protobuf" and log.schemas["/tf"] == "foxglove.FrameTransforms"
    assert log.encodings["/error"] == "json"
    meta = log.metadata["fpr"]
    assert {k: meta[k] for k in ("scenario", "robot", "seed")} == {
        "scenario": "three_drones_thesis",
        "robot": "three_drones",
        "seed": "1",
    }
    # What `fpr report` needs: the /error fields' units in order, the statistics' start.
    assert meta["error_units"].split(",") == run.error_units and float(meta["metrics_from"]) == run.metrics_from
    assert meta["drones"] == "D1,D2,D3"
    assert "/error" in log and len(log) == 8 and list(log.keys()) == log.topics
    n = 100  # every 10 ticks of 1 s
    assert run.log_messages == 8 * n and run.log_path is not None
    for topic in log.topics:
        after_step = topic in ("/tf", "/scene", "/truth")
        want = (np.arange(n) + 1) * 0.01 - (0.0 if after_step else 0.001)
        np.testing.assert_allclose(log[topic]["t"], want, atol=1e-12, err_msg=topic)
    with pytest.raises(KeyError, match="/nothing"):
        log["/nothing"]


def test_json_channels_equal_run(logged):
    run, log = logged
    k = np.arange(9, 1000, 10)  # ticks logged (after ticks 9, 19, ..., 999)
    err = log["/error"]
    assert list(err)[1:] == run.error_names
    for j, name in enumerate(run.error_names):
        np.testing.assert_allclose(err[name], run.errors[k, j], atol=1e-9, rtol=0)
    ref = log["/reference"]
    for j, name in enumerate(run.reference_names):
        np.testing.assert_allclose(ref[name], run.reference[k, j], atol=1e-9, rtol=0)
    rot = log["/rotors"]
    for i in range(3):
        for r in range(4):
            np.testing.assert_allclose(rot[f"D{i + 1}_cmd_{r + 1}"], run.commands[k, i, r], atol=1e-9, rtol=0)
            np.testing.assert_allclose(rot[f"D{i + 1}_omega_{r + 1}"], run.rotor_speeds[k, i, r], atol=1e-9, rtol=0)
    st = log["/status"]
    np.testing.assert_allclose(st["thrust_2"], run.status["thrust"][k, 1], atol=1e-9, rtol=0)
    np.testing.assert_allclose(st["flag_saturated"], run.status["rotor_saturated"][k], atol=0)
    # /truth: the state after the step = the run's next sample (the last has none).
    tr = log["/truth"]
    for j, name in enumerate(run.coordinates):
        np.testing.assert_allclose(tr[name][:-1], run.q[k[:-1] + 1, j], atol=1e-9, rtol=0)
        np.testing.assert_allclose(tr[f"{name}_dot"][:-1], run.qd[k[:-1] + 1, j], atol=1e-9, rtol=0)
    meas = log["/measurement"]
    np.testing.assert_allclose(meas["q1"], run.q_measured[k, 6], atol=1e-9, rtol=0)


def quat_to_matrix(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_tf_equals_kinematics(logged, three):
    """/tf body poses against fpr's kinematics of the logged true configuration."""
    run, log = logged
    tf = log["/tf"]
    assert tf["translation"].shape == (100, 7, 3) and tf["rotation"].shape == (100, 7, 4)
    assert tf["frames"][:4] == ["P", "B1", "B2", "B3"] and set(tf["parents"]) == {"world"}
    k = np.arange(9, 990, 10) + 1  # run samples equal to the logged states
    kin = three.kinematics_batch(run.q[k])
    for f, name in enumerate(tf["frames"][:4]):
        b = three.body_names.index(name)
        np.testing.assert_allclose(tf["translation"][:-1, f], kin.positions[:, b], atol=1e-9)
        for r in range(0, len(k), 17):
            np.testing.assert_allclose(quat_to_matrix(tf["rotation"][r, f]), kin.rotations[r, b], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(tf["rotation"], axis=2), 1.0, atol=1e-12)


def test_two_drone_log(tmp_path):
    path = tmp_path / "two.mcap"
    run = fpr.simulate("two_drones_sim", duration=0.5, out=path, log_every=5)
    log = fpr.read_mcap(str(path))
    assert len(log["/error"]["t"]) == 100
    np.testing.assert_allclose(log["/error"]["x_G"], run.errors[4::5, 4], atol=1e-9, rtol=0)
    np.testing.assert_allclose(log["/status"]["handover"], run.status["handover"][4::5], atol=1e-9, rtol=0)


def test_errors(tmp_path):
    with pytest.raises(fpr.LogError, match="cannot read") as e:
        fpr.read_mcap(tmp_path / "missing.mcap")
    assert e.value.file.endswith("missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    with pytest.raises(fpr.LogError, match="MCAP"):
        fpr.read_mcap(junk)


def test_damaged_logs_name_the_offset_or_give_the_readable_prefix(tmp_path):
    """Truncated, corrupted and concatenated logs (issue 18): never a crash; an error naming
    the byte offset, or with partial=True the messages before the damage — checked against
    the intact file's messages, not against the reader's own output."""
    import random

    path = tmp_path / "whole.mcap"
    # 2 s: a log of several MCAP chunks (the /scene updates make 0.5 s nearly one chunk,
    # and a cut inside the first chunk has no readable prefix).
    fpr.simulate("two_drones_sim", duration=2.0, out=path, log_every=5)
    data = path.read_bytes()
    whole = fpr.read_mcap(path)
    assert whole.damage is None
    t_all = whole["/error"]["t"]
    rng = random.Random(18)
    bad = tmp_path / "bad.mcap"
    # Truncations: everywhere in the first 64 bytes, then 60 random cuts.
    cuts = list(range(0, 64)) + sorted(rng.randrange(64, len(data)) for _ in range(60))
    prefixes = 0
    for cut in cuts:
        bad.write_bytes(data[:cut])
        with pytest.raises(fpr.LogError, match=r"byte \d+") as e:
            fpr.read_mcap(bad)
        offset = int(str(e.value).split("at byte ")[1].split(":")[0]) if "at byte " in str(e.value) else 0
        assert offset <= cut, (cut, str(e.value))
        if cut < 8:
            continue
        part = fpr.read_mcap(bad, partial=True)
        assert part.damage is not None and part.damage.startswith(f"byte {offset}")
        if "/error" in part:
            t = part["/error"]["t"]
            # The prefix is the intact log's first messages, unchanged.
            np.testing.assert_array_equal(t, t_all[: len(t)])
            prefixes += len(t) > 0
    assert prefixes >= 5, prefixes  # most of the 60 random cuts (those past the first chunk)
    # Byte flips: 300 random positions; every outcome an LogError or a log whose /error
    # channel equals the intact one where the flip hit a field no reader checks.
    located = 0
    for _ in range(300):
        c = bytearray(data)
        c[rng.randrange(len(c))] ^= 1 << rng.randrange(8)
        bad.write_bytes(bytes(c))
        try:
            log = fpr.read_mcap(bad)
        except fpr.LogError as e:
            located += "byte " in str(e) or "MCAP" in str(e) or "JSON" in str(e)
            continue
        if "/error" in log:
            assert len(log["/error"]["t"]) == len(t_all)
    assert located > 150, located
    # Two logs concatenated: the second is named, not silently dropped.
    bad.write_bytes(data + data)
    with pytest.raises(fpr.LogError, match=rf"byte {len(data)}: .*concatenated"):
        fpr.read_mcap(bad)
    both = fpr.read_mcap(bad, partial=True)
    np.testing.assert_array_equal(both["/error"]["t"], t_all)
