"""The shared-memory messages of ``fpr-daemon`` as numpy structured dtypes.

One dtype per message type of the Rust module ``fpr_daemon::messages`` (the one place
the messages are defined: daemon, simulator driver and Python share it). The dtypes
below are written by hand from the documented ``#[repr(C)]`` layouts — field order,
offsets, sizes, array shapes, native byte order — and are *not* generated from Rust:
the tests compare them with the layouts Rust reports (``core::mem::offset_of!``,
``size_of``, ``align_of``), so that a field moved or added on either side fails.

Every message starts with ``timestamp_ns`` (u64). Sensor timestamps (:data:`MocapPose`,
:data:`ImuSample`) are in the driver's *sensor clock* (``CLOCK_MONOTONIC`` of the
machine for hardware and real-time SITL, the simulated time for lock-step SITL); the
others are the sender's ``CLOCK_MONOTONIC`` (informative).

Frames: ``F_o`` world frame, ``z`` up (gravity ``[0, 0, -g]``); ``F_d`` rotor frame of a
drone (origin ``D``, ``z_d`` along the thrust), the frame of the IMU and the frame motion
capture tracks. ``q_x = [y_1 z_1 y_2 z_2]``: the joint points ``O_1``, ``O_3`` of the
two-drone robot, m, in the vertical plane ``x = 0`` of ``F_o``.

>>> import fpr.messages as fm
>>> r = fm.record("ModeRequest", request=fm.Request.ARM)
>>> fm.from_bytes("ModeRequest", fm.to_bytes(r))["request"] == fm.Request.ARM
True
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "BUFFER",
    "ControllerFlags",
    "DAEMON_NODE",
    "DRIVER_NODE_PREFIX",
    "DTYPES",
    "DaemonStatus",
    "Estimator",
    "Failsafe",
    "ImuSample",
    "MAX_DRONES",
    "MocapPose",
    "Mode",
    "ModeRequest",
    "MotorCommand",
    "ObserverFlags",
    "REJECT_COUNT",
    "ROOT_DIR",
    "Reject",
    "Request",
    "SERVICES",
    "Setpoint",
    "SetpointKind",
    "TYPE_NAMES",
    "array_from_bytes",
    "dtype_of",
    "from_bytes",
    "record",
    "to_bytes",
    "to_dict",
    "zeros",
]

#: Largest number of drones (tracked bodies) a message can address.
MAX_DRONES = 4
#: Number of rejection reasons (:class:`Reject`), the length of ``rejected_imu`` / ``rejected_mocap``.
REJECT_COUNT = 5
#: Node names of sensor drivers start with this (a client must not use it).
DRIVER_NODE_PREFIX = "fpr-driver"
#: Node name of the daemon.
DAEMON_NODE = "fpr-daemon"
#: Directory under which every iceoryx2 root lives (``ROOT_DIR/<root>/``, shared memory ``/dev/shm/<root>_*``).
ROOT_DIR = "/tmp/iceoryx2/fpr"
#: Samples a subscriber buffers (older ones are overwritten).
BUFFER = 256


def _dtype(fields: list[tuple[str, Any, int]], itemsize: int) -> np.dtype:
    names = [f[0] for f in fields]
    formats = [f[1] for f in fields]
    offsets = [f[2] for f in fields]
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": itemsize})


_I4, _U4, _U8, _F8 = "=i4", "=u4", "=u8", "=f8"

#: ``fpr::MocapPose.v1`` — pose of one tracked body (a drone's rotor frame) from motion
#: capture (250 Hz on the prototype), 80 bytes.
#:
#: * ``timestamp_ns`` u64: instant the pose was true, ns, sensor clock (not the delivery time);
#: * ``seq`` u64: sequence number of the publisher, per body, +1 per sample;
#: * ``body`` u32: tracked body = drone index (0-based, ``< MAX_DRONES``);
#: * ``reserved`` u32: 0;
#: * ``position_m`` f64[3]: position of the rotor-frame origin ``D``, m, in ``F_o``;
#: * ``orientation_xyzw`` f64[4]: attitude ``oR_d`` as a unit quaternion ``[x, y, z, w]``
#:   (rotates ``F_d`` vectors into ``F_o``).
MocapPose = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("body", _U4, 16),
        ("reserved", _U4, 20),
        ("position_m", (_F8, (3,)), 24),
        ("orientation_xyzw", (_F8, (4,)), 48),
    ],
    80,
)

#: ``fpr::ImuSample.v1`` — one IMU sample of a drone (1 kHz), axes of ``F_d``, 72 bytes.
#:
#: * ``timestamp_ns`` u64: instant of the sample, ns, sensor clock;
#: * ``seq`` u64: sequence number of the publisher, per drone;
#: * ``drone`` u32: drone index (0-based); ``reserved`` u32: 0;
#: * ``gyro_rad_s`` f64[3]: angular velocity of ``F_d`` relative to ``F_o``, rad/s, in ``F_d``;
#: * ``accel_m_s2`` f64[3]: specific force ``R_d^T (a - g)``, m/s², in ``F_d`` (at rest
#:   about ``[0, 0, +g]`` for a level drone).
ImuSample = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("drone", _U4, 16),
        ("reserved", _U4, 20),
        ("gyro_rad_s", (_F8, (3,)), 24),
        ("accel_m_s2", (_F8, (3,)), 48),
    ],
    72,
)

#: ``fpr::MotorCommand.v1`` — rotor speed command of one drone, published by the daemon
#: once per tick, 72 bytes.
#:
#: * ``timestamp_ns`` u64: publication instant, ns, the daemon's ``CLOCK_MONOTONIC``;
#: * ``seq`` u64: daemon tick number (the same for every drone of one tick);
#: * ``sample_seq`` u64: ``seq`` of the newest IMU sample the command was computed from (0: none);
#: * ``sample_timestamp_ns`` u64: ``timestamp_ns`` of that sample, ns, sensor clock;
#: * ``drone`` u32: drone index; ``mode`` u32: the daemon's :class:`Mode`;
#: * ``rotor_rad_s`` f64[4]: commanded speed of each rotor, rad/s, >= 0 (0 when disarmed).
MotorCommand = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("sample_seq", _U8, 16),
        ("sample_timestamp_ns", _U8, 24),
        ("drone", _U4, 32),
        ("mode", _U4, 36),
        ("rotor_rad_s", (_F8, (4,)), 40),
    ],
    72,
)

#: ``fpr::ModeRequest.v1`` — a pilot's arming / mode request, 24 bytes.
#:
#: * ``timestamp_ns`` u64: sending instant, ns, the sender's ``CLOCK_MONOTONIC`` (informative);
#: * ``seq`` u64: sequence number of the sender (informative);
#: * ``request`` u32: :class:`Request`; ``reserved`` u32: 0.
ModeRequest = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("request", _U4, 16),
        ("reserved", _U4, 20),
    ],
    24,
)

#: ``fpr::Setpoint.v1`` — setpoint or trajectory selection for the tracking mode, 120 bytes.
#:
#: * ``timestamp_ns`` u64: sending instant, ns, sender's ``CLOCK_MONOTONIC`` (informative);
#: * ``seq`` u64: sequence number of the sender; must increase (duplicates are rejected);
#: * ``kind`` u32: :class:`SetpointKind`; ``reserved`` u32: 0;
#: * ``q_x_m`` f64[4]: reference ``q_x = [y_1 z_1 y_2 z_2]``, m, plane ``x = 0`` of ``F_o``;
#: * ``qd_x_m_s`` f64[4]: its rate, m/s; ``qdd_x_m_s2`` f64[4]: its acceleration, m/s².
Setpoint = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("kind", _U4, 16),
        ("reserved", _U4, 20),
        ("q_x_m", (_F8, (4,)), 24),
        ("qd_x_m_s", (_F8, (4,)), 56),
        ("qdd_x_m_s2", (_F8, (4,)), 88),
    ],
    120,
)

#: ``fpr::DaemonStatus.v3`` — daemon status / heartbeat, published every tick, 472 bytes.
#:
#: * ``timestamp_ns`` u64: publication instant, ns, the daemon's ``CLOCK_MONOTONIC``;
#: * ``seq`` u64: tick number;
#: * ``time_s`` f64: daemon time, s (ticks x period since start);
#: * ``sensor_time_s`` f64: sensor clock, s (newest accepted IMU stamp since the first one;
#:   the simulated time in lock-step SITL);
#: * ``mode`` u32: :class:`Mode`; ``failsafe`` u32: latched :class:`Failsafe` bits;
#: * ``estimator`` u32: :class:`Estimator` health bits; ``controller`` u32: :class:`ControllerFlags`;
#: * ``reference_time_s`` f64: time along the tracked reference, s;
#: * ``q_x_m`` f64[4]: estimated ``q_x``, m, ``F_o``; ``reference_q_x_m`` f64[4]: reference ``q_x``, m;
#: * ``loop_last_ns``, ``loop_max_ns`` u64: compute time of the last tick / largest, ns;
#: * ``jitter_last_ns``, ``jitter_max_ns`` u64: loop jitter of the last tick / largest, ns;
#: * ``overruns`` u64: ticks over the period; ``imu_missed_ticks`` u64: ticks without a fresh IMU set;
#: * ``accepted_imu``, ``accepted_mocap`` u64: samples accepted;
#: * ``rejected_imu``, ``rejected_mocap`` u64[5]: samples rejected per :class:`Reject` reason;
#: * ``rejected_requests`` u64: setpoints and mode requests rejected (malformed, duplicate,
#:   not allowed now);
#: * ``log_dropped`` u64: log records dropped; ``driver_reattached`` u64: driver comebacks;
#: * ``estimator_rejections`` u64: motion-capture corrections rejected by the estimator's gate;
#: * ``assembly`` i32: the estimator's assembly mode, +1 the branch ``q_2 > 0`` ("low"), -1
#:   ``q_2 < 0`` ("high"), 0 before the first tick; ``reserved`` u32: 0 (v2);
#: * ``mode_switches`` u64: assembly-mode switches of the estimator's tracking since start (v2);
#: * ``external_tau`` f64[12]: the wrench observer's external generalized forces (config
#:   ``[observer]``), N or N·m per coordinate (``"full"``: every coordinate of ``q`` in the
#:   robot file's order; ``"decoupled"``: the passive ones), the first ``external_len`` used;
#:   ``external_len`` u32 (0: observer off); ``observer`` u32: bit 0 running, bit 1 estimate
#:   valid, bit 2 the point's wrench valid (v3);
#: * ``external_force_n`` f64[3], ``external_moment_nm`` f64[3]: the estimate as a force (N)
#:   at ``[observer] point`` and the moment about it (N·m), world frame ``F_o`` (v3);
#: * ``observer_refused`` u64: ticks the observer refused (v3).
DaemonStatus = _dtype(
    [
        ("timestamp_ns", _U8, 0),
        ("seq", _U8, 8),
        ("time_s", _F8, 16),
        ("sensor_time_s", _F8, 24),
        ("mode", _U4, 32),
        ("failsafe", _U4, 36),
        ("estimator", _U4, 40),
        ("controller", _U4, 44),
        ("reference_time_s", _F8, 48),
        ("q_x_m", (_F8, (4,)), 56),
        ("reference_q_x_m", (_F8, (4,)), 88),
        ("loop_last_ns", _U8, 120),
        ("loop_max_ns", _U8, 128),
        ("jitter_last_ns", _U8, 136),
        ("jitter_max_ns", _U8, 144),
        ("overruns", _U8, 152),
        ("imu_missed_ticks", _U8, 160),
        ("accepted_imu", _U8, 168),
        ("accepted_mocap", _U8, 176),
        ("rejected_imu", (_U8, (5,)), 184),
        ("rejected_mocap", (_U8, (5,)), 224),
        ("rejected_requests", _U8, 264),
        ("log_dropped", _U8, 272),
        ("driver_reattached", _U8, 280),
        ("estimator_rejections", _U8, 288),
        ("assembly", _I4, 296),
        ("reserved", _U4, 300),
        ("mode_switches", _U8, 304),
        ("external_tau", (_F8, (12,)), 312),
        ("external_len", _U4, 408),
        ("observer", _U4, 412),
        ("external_force_n", (_F8, (3,)), 416),
        ("external_moment_nm", (_F8, (3,)), 440),
        ("observer_refused", _U8, 464),
    ],
    472,
)

#: Every message dtype by (Rust) type name.
DTYPES: dict[str, np.dtype] = {
    "MocapPose": MocapPose,
    "ImuSample": ImuSample,
    "MotorCommand": MotorCommand,
    "ModeRequest": ModeRequest,
    "Setpoint": Setpoint,
    "DaemonStatus": DaemonStatus,
}

#: The versioned iceoryx2 type names (a layout change bumps the version; iceoryx2 refuses
#: to connect ports of different versions).
TYPE_NAMES: dict[str, str] = {
    "MocapPose": "fpr::MocapPose.v1",
    "ImuSample": "fpr::ImuSample.v1",
    "MotorCommand": "fpr::MotorCommand.v1",
    "ModeRequest": "fpr::ModeRequest.v1",
    "Setpoint": "fpr::Setpoint.v1",
    "DaemonStatus": "fpr::DaemonStatus.v3",
}

#: The iceoryx2 services and their payload type (publisher → subscribers).
SERVICES: dict[str, str] = {
    "fpr/mocap": "MocapPose",  # driver → daemon
    "fpr/imu": "ImuSample",  # driver → daemon
    "fpr/motor_command": "MotorCommand",  # daemon → driver
    "fpr/mode_request": "ModeRequest",  # pilot → daemon
    "fpr/setpoint": "Setpoint",  # pilot → daemon
    "fpr/status": "DaemonStatus",  # daemon → pilot, driver, tools
}


class Mode(enum.IntEnum):
    """Flight mode of the daemon (``DaemonStatus.mode``, ``MotorCommand.mode``).

    disarmed → armed → take-off → tracking → landing → disarmed; hold on a failsafe or a
    setpoint loss.
    """

    DISARMED = 0
    """Motors stopped (0 rad/s)."""
    ARMED = 1
    """On the ground, rotors at idle speed."""
    TAKE_OFF = 2
    """Climbing to the start of the reference."""
    TRACKING = 3
    """Following the trajectory or the setpoint stream."""
    HOLD = 4
    """Holding the reference still (failsafe or setpoint loss)."""
    LANDING = 5
    """Descending to the ground, then disarming."""


class Request(enum.IntEnum):
    """What a :data:`ModeRequest` asks for (``ModeRequest.request``)."""

    ARM = 1
    """Disarmed → armed (refused unless the estimator is healthy)."""
    DISARM = 2
    """Armed → disarmed (refused in flight: land first)."""
    TAKE_OFF = 3
    """Armed → take-off."""
    LAND = 4
    """Any flight mode → landing."""


class SetpointKind(enum.IntEnum):
    """Kind of a :data:`Setpoint` (``Setpoint.kind``)."""

    TRAJECTORY = 1
    """Fly the daemon's configured trajectory (other fields ignored; before tracking starts)."""
    STREAM = 2
    """Streamed reference ``q_x``, rates, accelerations; must keep coming (``setpoint_timeout``)."""


class Failsafe(enum.IntFlag):
    """Failsafe reasons, bits of ``DaemonStatus.failsafe`` (latched until the next arming,
    except :attr:`SETPOINT_LOST`)."""

    MOCAP_STALE = 1
    """Motion capture stale beyond ``mocap_timeout``."""
    ESTIMATOR_DIVERGED = 1 << 1
    """Estimator diverged (non-finite or implausible estimate, coordinates not computable)."""
    DRIVER_LOST = 1 << 2
    """Sensor driver lost (its node died, or no IMU sample within ``driver_timeout``)."""
    SHUTDOWN = 1 << 3
    """SIGINT/SIGTERM received: landing before exit."""
    SETPOINT_LOST = 1 << 4
    """Setpoint stream lost (holding position; not latched)."""
    TILTED = 1 << 5
    """A drone's estimated tilt beyond ``failsafe.max_tilt`` for ``failsafe.tilt_time``:
    crashed or flipping; disarmed at once, in any mode."""


class Reject(enum.IntEnum):
    """Index of each rejection reason in ``DaemonStatus.rejected_imu`` / ``rejected_mocap``."""

    NON_FINITE = 0
    """A value is NaN or infinite."""
    OUT_OF_RANGE = 1
    """A value is beyond the plausible range or the index is unknown."""
    OUT_OF_ORDER = 2
    """Older than the last accepted sample of the stream."""
    DUPLICATE = 3
    """Same timestamp as the last accepted sample."""
    STALE = 4
    """Too old (mocap) or too far ahead (both) of the IMU clock."""


class Estimator(enum.IntFlag):
    """Estimator health bits of ``DaemonStatus.estimator`` (documented in the Rust field
    doc; no Rust constants)."""

    INITIALIZED = 1
    """Every EKF initialized."""
    COORDINATES = 1 << 1
    """Coordinates computed this tick."""
    MOCAP_FRESH = 1 << 2
    """Motion capture fresh."""
    DRIVER_CONNECTED = 1 << 3
    """Sensor driver connected."""
    READY = INITIALIZED | COORDINATES | MOCAP_FRESH
    """What arming needs (as the daemon's ``--auto`` checks)."""


class ControllerFlags(enum.IntFlag):
    """Controller flags of the last tick, ``DaemonStatus.controller`` (documented in the
    Rust field doc; no Rust constants)."""

    INVALID_INPUT = 1
    SETPOINT_CLAMPED = 1 << 1
    VERTICAL_THRUST_CLAMPED = 1 << 2
    ROTOR_SATURATED = 1 << 3
    NEAR_SINGULAR = 1 << 4


class ObserverFlags(enum.IntFlag):
    """External-wrench observer bits of ``DaemonStatus.observer`` (``fpr_msg::messages::observer``)."""

    RUNNING = 1
    """The observer runs (``[observer] model`` is not ``"off"``)."""
    VALID = 1 << 1
    """``external_tau`` is this tick's estimate."""
    POINT = 1 << 2
    """``external_force_n`` / ``external_moment_nm`` are this tick's wrench at the point."""


def _parameter_error(field: str, value: Any, why: str) -> Exception:
    from . import ParameterError

    v = None if value is None else repr(value)
    msg = f"`{field}` = {v}: {why}" if v is not None else f"`{field}`: {why}"
    e = ParameterError(msg)
    e.field = field
    e.value = v
    return e


def dtype_of(message: str | np.dtype) -> np.dtype:
    """The dtype of ``message``: a type name (``"MocapPose"``), a versioned type name
    (``"fpr::MocapPose.v1"``), a service name (``"fpr/mocap"``) or one of the dtypes."""
    if isinstance(message, np.dtype):
        for d in DTYPES.values():
            if message == d:
                return d
        raise _parameter_error("message", str(message), "not the dtype of a message of fpr.messages")
    if isinstance(message, str):
        name = SERVICES.get(message, message)
        for k, v in TYPE_NAMES.items():
            if name == v:
                name = k
        if name in DTYPES:
            return DTYPES[name]
    raise _parameter_error("message", message, f"not a message type (types: {', '.join(DTYPES)})")


def _name_of(dtype: np.dtype) -> str:
    return next(k for k, v in DTYPES.items() if v == dtype)


def zeros(message: str | np.dtype, n: int | None = None) -> Any:
    """A zeroed record (``n`` None: a ``numpy.void`` scalar) or array of ``n`` records."""
    dt = dtype_of(message)
    if n is None:
        return np.zeros((), dtype=dt)[()]
    return np.zeros(n, dtype=dt)


def record(message: str | np.dtype, **fields: Any) -> np.void:
    """A record of ``message`` with the given fields set (the others 0), e.g.
    ``record("Setpoint", kind=SetpointKind.STREAM, q_x_m=[-0.45, 0.75, 0.45, 0.75])``.
    Unknown fields, wrong shapes and values that do not fit raise :class:`fpr.ParameterError`."""
    dt = dtype_of(message)
    r = np.zeros((), dtype=dt)
    for k, v in fields.items():
        if k not in dt.names:
            raise _parameter_error(k, v, f"{_name_of(dt)} has no such field (fields: {', '.join(dt.names)})")
        sub = dt.fields[k][0]
        a = np.asarray(v)
        if a.shape != sub.shape:
            raise _parameter_error(f"{_name_of(dt)}.{k}", v, f"expected shape {sub.shape}, got {a.shape}")
        base = sub.base
        try:
            a.astype(float)
        except (TypeError, ValueError, OverflowError):
            raise _parameter_error(f"{_name_of(dt)}.{k}", v, f"expected numbers ({base.name})") from None
        if base.kind == "u":
            if not np.all(np.isfinite(a.astype(float))) or np.any(a != np.round(a)) or np.any(a < 0):
                raise _parameter_error(f"{_name_of(dt)}.{k}", v, f"expected an integer >= 0 ({base.name})")
            if np.any(a.astype(float) > float(np.iinfo(base).max)):
                raise _parameter_error(f"{_name_of(dt)}.{k}", v, f"does not fit in {base.name}")
            r[k] = a.astype(base)
        else:
            r[k] = a.astype(base)
    return r[()]


def to_bytes(rec: Any, message: str | np.dtype | None = None) -> bytes:
    """The wire bytes of a record (``numpy.void``, a 0-d or 1-d structured array of a
    message dtype: the records one after the other) or of a mapping of fields (then
    ``message`` names the type)."""
    if isinstance(rec, Mapping):
        if message is None:
            raise _parameter_error("message", None, "needed to encode a mapping of fields")
        return record(message, **rec).tobytes()
    dt = getattr(rec, "dtype", None)
    if dt is None or not any(dt == d for d in DTYPES.values()):
        raise _parameter_error("record", type(rec).__name__, "not a record of a message dtype of fpr.messages")
    if message is not None and dtype_of(message) != dt:
        raise _parameter_error("record", str(dt), f"not a {message} record")
    a = np.asarray(rec)
    if a.ndim > 1:
        raise _parameter_error("record", a.shape, "expected a record or a 1-d array of records")
    return np.ascontiguousarray(a).tobytes()


def from_bytes(message: str | np.dtype, data: bytes | bytearray | memoryview) -> np.void:
    """One record of ``message`` from its wire bytes (exactly ``itemsize`` bytes; a copy)."""
    dt = dtype_of(message)
    b = bytes(data)
    if len(b) != dt.itemsize:
        raise _parameter_error("data", f"{len(b)} bytes", f"a {_name_of(dt)} is {dt.itemsize} bytes")
    return np.frombuffer(b, dtype=dt)[0].copy()


def array_from_bytes(message: str | np.dtype, data: bytes | bytearray | memoryview) -> np.ndarray:
    """The records of ``message`` packed one after the other in ``data``, shape ``(N,)`` (a copy)."""
    dt = dtype_of(message)
    b = bytes(data)
    if len(b) % dt.itemsize:
        raise _parameter_error("data", f"{len(b)} bytes", f"not a whole number of {_name_of(dt)} ({dt.itemsize} bytes)")
    return np.frombuffer(b, dtype=dt).copy()


def to_dict(rec: np.void) -> dict[str, Any]:
    """The fields of a record as a dict: Python ``int``/``float`` for scalars, numpy arrays
    (copies) for array fields."""
    dt = rec.dtype
    out: dict[str, Any] = {}
    for k in dt.names:
        v = rec[k]
        out[k] = np.array(v) if dt.fields[k][0].shape else v.item()
    return out
