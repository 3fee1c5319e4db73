"""fpr.messages (hand-written numpy dtypes) against the Rust messages of fpr_daemon::messages.

The two definitions are independent: the dtypes are written in Python from the documented
layout, the layouts below are what Rust reports (`offset_of!`, `size_of`, `align_of`, the
iceoryx2 type name). A field moved, resized or added on either side fails here.
"""

import enum

import numpy as np
import pytest

import fpr
import fpr._fpr as ext
import fpr.messages as fm

RUST = ext._message_layouts()
CONST = ext._message_constants()
NAMES = ["MocapPose", "ImuSample", "MotorCommand", "ModeRequest", "Setpoint", "DaemonStatus"]


def test_every_rust_message_has_a_dtype():
    assert list(RUST) == NAMES
    assert list(fm.DTYPES) == NAMES
    assert set(fm.TYPE_NAMES) == set(NAMES)
    for n in NAMES:
        assert getattr(fm, n) is fm.DTYPES[n]


def mismatches(name, dt, rust):
    """Every difference between dtype `dt` and the Rust layout `rust` of message `name`."""
    out = []
    if dt.itemsize != rust["size"]:
        out.append(f"size {dt.itemsize} != {rust['size']}")
    align = max(dt.fields[f][0].base.itemsize for f in dt.names)
    if align != rust["align"]:
        out.append(f"align {align} != {rust['align']}")
    rnames = [f["name"] for f in rust["fields"]]
    if list(dt.names) != rnames:
        out.append(f"fields {list(dt.names)} != {rnames}")
    for f in rust["fields"]:
        if f["name"] not in dt.names:
            continue
        sub, offset = dt.fields[f["name"]][:2]
        got = (offset, sub.itemsize, sub.shape, sub.base.str)
        want = (f["offset"], f["size"], tuple(f["shape"]), f["typestr"])
        if got != want:
            out.append(f"{name}.{f['name']}: (offset, size, shape, type) {got} != {want}")
    return out


@pytest.mark.parametrize("name", NAMES)
def test_dtype_matches_rust_layout(name):
    rust = RUST[name]
    assert mismatches(name, fm.DTYPES[name], rust) == []
    version = {"DaemonStatus": 3}.get(name, 1)
    assert fm.TYPE_NAMES[name] == rust["type_name"] == f"fpr::{name}.v{version}"
    # No implicit padding: the fields tile the struct; the timestamp comes first.
    ends = [f["offset"] + f["size"] for f in rust["fields"]]
    assert [f["offset"] for f in rust["fields"]][1:] == ends[:-1]
    assert ends[-1] == rust["size"]
    assert rust["fields"][0]["name"] == "timestamp_ns" and rust["fields"][0]["offset"] == 0


def test_the_comparison_catches_a_moved_or_added_field():
    """The check is not vacuous: a field moved or added on either side is reported."""
    dt = fm.MocapPose
    rust = RUST["MocapPose"]
    names = list(dt.names)
    offsets = {n: dt.fields[n][1] for n in names}
    offsets["timestamp_ns"], offsets["seq"] = 8, 0
    moved = np.dtype(
        {"names": names, "formats": [dt.fields[n][0] for n in names], "offsets": [offsets[n] for n in names], "itemsize": 80}
    )
    assert mismatches("MocapPose", moved, rust)
    grown = np.dtype(
        {
            "names": names + ["extra"],
            "formats": [dt.fields[n][0] for n in names] + ["=u8"],
            "offsets": [dt.fields[n][1] for n in names] + [80],
            "itemsize": 88,
        }
    )
    assert mismatches("MocapPose", grown, rust)
    rust_grown = dict(rust, size=88, fields=[*rust["fields"], dict(name="extra", offset=80, size=8, typestr="<u8", shape=())])
    assert mismatches("MocapPose", dt, rust_grown)
    rust_moved = dict(rust, fields=[dict(f, offset=f["offset"] + 8) if f["name"] == "body" else f for f in rust["fields"]])
    assert mismatches("MocapPose", dt, rust_moved)


def enum_members(cls):
    return {m.name: int(m.value) for m in cls}


def test_enums_match_rust():
    assert enum_members(fm.Mode) == CONST["Mode"]
    assert enum_members(fm.Request) == CONST["Request"]
    assert enum_members(fm.SetpointKind) == CONST["SetpointKind"]
    assert {k: v for k, v in enum_members(fm.Failsafe).items()} == CONST["Failsafe"]
    assert enum_members(fm.Reject) == CONST["Reject"]
    assert enum_members(fm.ObserverFlags) == CONST["ObserverFlags"]
    assert fm.REJECT_COUNT == CONST["REJECT_COUNT"] == len(fm.Reject)
    assert fm.DaemonStatus.fields["rejected_imu"][0].shape == (fm.REJECT_COUNT,)
    assert fm.MAX_DRONES == CONST["MAX_DRONES"]
    assert fm.DRIVER_NODE_PREFIX == CONST["DRIVER_NODE_PREFIX"]
    assert fm.DAEMON_NODE == CONST["DAEMON_NODE"]
    assert fm.ROOT_DIR == CONST["ROOT_DIR"]
    assert fm.BUFFER == CONST["BUFFER"]
    assert set(fm.SERVICES) == set(CONST["services"].values())
    assert issubclass(fm.Mode, enum.IntEnum) and issubclass(fm.Failsafe, enum.IntFlag)
    # The documented bits without Rust constants (DaemonStatus field docs).
    assert fm.Estimator.READY == 0b111
    assert [int(b) for b in fm.Estimator if b != fm.Estimator.READY] == [1, 2, 4, 8]
    assert [int(b) for b in fm.ControllerFlags] == [1, 2, 4, 8, 16]


def sample(name, seed):
    """A record of `name` with every byte of every field set to something distinct."""
    rng = np.random.default_rng(seed)
    dt = fm.DTYPES[name]
    r = np.zeros((), dtype=dt)
    for f in dt.names:
        sub = dt.fields[f][0]
        if sub.base.kind == "f":
            v = rng.normal(size=sub.shape) * 10
        else:
            v = rng.integers(1, np.iinfo(sub.base).max, size=sub.shape, dtype=sub.base, endpoint=True)
        r[f] = v
    return r[()]


@pytest.mark.parametrize("name", NAMES)
def test_bytes_round_trip_through_rust(name):
    for seed in range(5):
        rec = sample(name, seed)
        b = fm.to_bytes(rec)
        assert len(b) == fm.DTYPES[name].itemsize
        # Rust reads the bytes into its struct: the same field values.
        d = ext._message_decode(name, b)
        assert list(d) == list(fm.DTYPES[name].names)
        for f, v in d.items():
            np.testing.assert_array_equal(np.asarray(v, dtype=rec[f].dtype), rec[f], err_msg=f"{name}.{f}")
        # Rust writes them back field by field: the same bytes, and numpy reads them back.
        assert ext._message_encode(name, d) == b
        back = fm.from_bytes(name, b)
        assert back.tobytes() == b
        assert fm.to_bytes(back) == b
        py = fm.to_dict(back)
        for f in fm.DTYPES[name].names:
            np.testing.assert_array_equal(py[f], rec[f])
        # A mapping of fields encodes the same way.
        assert fm.to_bytes(py, name) == b


def test_array_helpers():
    recs = np.stack([sample("ImuSample", s) for s in range(3)])
    b = fm.to_bytes(recs)
    assert len(b) == 3 * 72
    a = fm.array_from_bytes("fpr/imu", b)
    assert a.shape == (3,) and a.dtype == fm.ImuSample
    np.testing.assert_array_equal(a["gyro_rad_s"], recs["gyro_rad_s"])
    assert fm.array_from_bytes("ImuSample", b"").shape == (0,)
    assert fm.zeros("fpr::Setpoint.v1", 4).shape == (4,)
    assert fm.dtype_of(fm.Setpoint) is fm.Setpoint


def test_record_builder_and_errors():
    r = fm.record("Setpoint", kind=fm.SetpointKind.STREAM, seq=3, q_x_m=[-0.45, 0.75, 0.45, 0.75])
    assert r["kind"] == fm.SetpointKind.STREAM and r["q_x_m"][1] == 0.75
    with pytest.raises(fpr.ParameterError) as e:
        fm.record("Setpoint", q_x=[0, 0, 0, 0])
    assert e.value.field == "q_x" and "q_x_m" in str(e.value)
    with pytest.raises(fpr.ParameterError) as e:
        fm.record("Setpoint", q_x_m=[0, 0, 0])
    assert e.value.field == "Setpoint.q_x_m" and "(4,)" in str(e.value)
    with pytest.raises(fpr.ParameterError) as e:
        fm.record("ModeRequest", request=-1)
    assert e.value.field == "ModeRequest.request" and e.value.value == "-1"
    with pytest.raises(fpr.ParameterError) as e:
        fm.record("ModeRequest", request=2**32)
    assert "u32" in str(e.value) or "uint32" in str(e.value)
    with pytest.raises(fpr.ParameterError) as e:
        fm.from_bytes("ModeRequest", b"\0" * 23)
    assert e.value.field == "data" and "24 bytes" in str(e.value)
    with pytest.raises(fpr.ParameterError):
        fm.dtype_of("Nope")
    with pytest.raises(fpr.ParameterError):
        fm.to_bytes(np.zeros(3))
    with pytest.raises(fpr.ParameterError):
        fm.to_bytes(fm.zeros("Setpoint"), "ModeRequest")
    # The Rust codec refuses the same things, naming the field and the value.
    with pytest.raises(fpr.ParameterError) as e:
        ext._message_decode("Setpoint", b"\0" * 119)
    assert e.value.field == "data" and "120" in str(e.value)
    with pytest.raises(fpr.ParameterError) as e:
        ext._message_encode("Setpoint", {"q_x_m": [0.0, 1.0]})
    assert e.value.field == "Setpoint.q_x_m" and "4 values" in str(e.value)
    with pytest.raises(fpr.ParameterError) as e:
        ext._message_encode("ModeRequest", {"request": -3})
    assert e.value.field == "ModeRequest.request" and e.value.value == "-3"
    with pytest.raises(fpr.ParameterError) as e:
        ext._message_encode("ModeRequest", {"bogus": 1})
    assert e.value.field == "bogus"
    with pytest.raises(fpr.ParameterError) as e:
        ext._message_decode("Bogus", b"")
    assert e.value.field == "message"


def test_public_names_exist():
    for n in fm.__all__:
        assert hasattr(fm, n), n
    for n in fpr.daemon.__all__:
        assert hasattr(fpr.daemon, n), n
    assert fpr.daemon.Client is fpr.DaemonClient
    assert issubclass(fpr.DaemonTimeout, fpr.DaemonError) and issubclass(fpr.DaemonError, fpr.FprError)
    assert issubclass(fpr.DaemonTimeout, TimeoutError)
