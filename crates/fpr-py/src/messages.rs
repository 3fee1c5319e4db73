//! The shared-memory messages of `fpr_msg::messages` as seen from Rust, for the
//! Python side to check its own, hand-written numpy dtypes (`fpr/messages.py`) against:
//! per type its size, alignment, iceoryx2 type name and every field's offset
//! (`core::mem::offset_of!`), byte size, numpy scalar type and shape; the wire values of
//! the enums and bit sets; and a byte codec (message ⇄ `bytes` ⇄ `dict`) written
//! field by field at the `offset_of!` offsets, without `unsafe`.
//!
//! Every field list below is checked by an exhaustive destructuring pattern: a field
//! added to a message in `fpr-daemon` without being added here does not compile.

use crate::errors::{Error, Result};
use core::mem::{align_of, offset_of, size_of, size_of_val};
use fpr_msg::Mode;
use fpr_msg::messages::{
    self as m, DaemonStatus, ImuSample, MocapPose, ModeRequest, MotorCommand, Request, Setpoint, SetpointKind,
};
use fpr_msg::services;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

/// A field type of a message: a scalar (`u32`, `u64`, `f64`) or an array of one.
pub(crate) trait Field: Copy {
    /// numpy type string of the scalar (`<u8`, `<f8`, … in native byte order).
    fn typestr() -> &'static str;
    /// Array shape (empty for a scalar).
    fn shape() -> Vec<usize>;
    /// Writes the value in native byte order into `out` (exactly its size).
    fn put(&self, out: &mut [u8]);
    /// Reads the value from `b` (exactly its size).
    fn get(b: &[u8]) -> Self;
    /// As a Python object (`int`, `float`, or a list of them).
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>>;
    /// From a Python object (anything `int`/`float` or a sequence of them converts from);
    /// `field` names the field in the error.
    fn from_py(obj: &Bound<'_, PyAny>, field: &str) -> Result<Self>;
}

fn bad_value(field: &str, obj: &Bound<'_, PyAny>, why: &str) -> Error {
    let v = obj.repr().map(|r| r.to_string()).unwrap_or_else(|_| "?".into());
    Error::parameter(field, Some(v), why)
}

macro_rules! scalar {
    ($t:ty, $code:literal, $what:literal) => {
        impl Field for $t {
            fn typestr() -> &'static str {
                if cfg!(target_endian = "little") {
                    concat!("<", $code)
                } else {
                    concat!(">", $code)
                }
            }
            fn shape() -> Vec<usize> {
                Vec::new()
            }
            fn put(&self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_ne_bytes());
            }
            fn get(b: &[u8]) -> Self {
                let mut a = [0u8; size_of::<$t>()];
                a.copy_from_slice(b);
                <$t>::from_ne_bytes(a)
            }
            fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
                Ok((*self).into_pyobject(py)?.into_any())
            }
            fn from_py(obj: &Bound<'_, PyAny>, field: &str) -> Result<Self> {
                obj.extract::<$t>().map_err(|_| bad_value(field, obj, $what))
            }
        }
    };
}

scalar!(i32, "i4", "expected an integer in [-2^31, 2^31)");
scalar!(u32, "u4", "expected an integer in [0, 2^32)");
scalar!(u64, "u8", "expected an integer in [0, 2^64)");
scalar!(f64, "f8", "expected a float");

impl<T: Field + Default, const N: usize> Field for [T; N] {
    fn typestr() -> &'static str {
        T::typestr()
    }
    fn shape() -> Vec<usize> {
        let mut s = vec![N];
        s.extend(T::shape());
        s
    }
    fn put(&self, out: &mut [u8]) {
        let k = size_of::<T>();
        for (i, v) in self.iter().enumerate() {
            v.put(&mut out[i * k..(i + 1) * k]);
        }
    }
    fn get(b: &[u8]) -> Self {
        let k = size_of::<T>();
        core::array::from_fn(|i| T::get(&b[i * k..(i + 1) * k]))
    }
    fn to_py<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let items = self.iter().map(|v| v.to_py(py)).collect::<PyResult<Vec<_>>>()?;
        Ok(PyList::new(py, items)?.into_any())
    }
    fn from_py(obj: &Bound<'_, PyAny>, field: &str) -> Result<Self> {
        let items: Vec<Bound<'_, PyAny>> = obj
            .try_iter()
            .and_then(|it| it.collect::<PyResult<Vec<_>>>())
            .map_err(|_| bad_value(field, obj, &format!("expected a sequence of {N} values")))?;
        if items.len() != N {
            return Err(bad_value(
                field,
                obj,
                &format!("expected {N} values, got {}", items.len()),
            ));
        }
        let mut out = [T::default(); N];
        for (i, it) in items.iter().enumerate() {
            out[i] = T::from_py(it, &format!("{field}[{i}]"))?;
        }
        Ok(out)
    }
}

/// One field of a message layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct FieldInfo {
    /// Field name (the Rust one).
    pub(crate) name: &'static str,
    /// `offset_of!`, bytes.
    pub(crate) offset: usize,
    /// `size_of_val`, bytes.
    pub(crate) size: usize,
    /// numpy type string of the scalar.
    pub(crate) typestr: &'static str,
    /// Array shape (empty: scalar).
    pub(crate) shape: Vec<usize>,
}

fn info<F: Field>(name: &'static str, offset: usize, v: &F) -> FieldInfo {
    FieldInfo {
        name,
        offset,
        size: size_of_val(v),
        typestr: F::typestr(),
        shape: F::shape(),
    }
}

/// A message of `fpr_msg::messages` with its layout and codec.
pub(crate) trait Message: Copy + Default + core::fmt::Debug + ZeroCopySend + 'static {
    /// Rust type name without the path (`MocapPose`).
    const NAME: &'static str;
    /// The fields in declaration order.
    fn fields() -> Vec<FieldInfo>;
    /// The wire bytes (`size_of::<Self>()`, padding zero).
    fn to_bytes(&self) -> Vec<u8>;
    /// From wire bytes of exactly `size_of::<Self>()`.
    fn from_bytes(b: &[u8]) -> Result<Self>;
    /// Every field by name.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>>;
    /// From a mapping of field names (missing fields are 0; unknown names are refused).
    fn from_dict(d: &Bound<'_, PyDict>) -> Result<Self>;
    /// The iceoryx2 type name (`fpr::MocapPose.v1`).
    fn wire_type_name() -> String {
        TypeDetail::new::<Self>(TypeVariant::FixedSize).type_name().to_string()
    }
}

fn check_len(name: &str, b: &[u8], want: usize) -> Result<()> {
    if b.len() == want {
        Ok(())
    } else {
        Err(Error::parameter(
            "data",
            Some(format!("{} bytes", b.len())),
            &format!("a {name} is {want} bytes"),
        ))
    }
}

macro_rules! message {
    ($ty:ident { $($f:ident),* $(,)? }) => {
        impl Message for $ty {
            const NAME: &'static str = stringify!($ty);
            fn fields() -> Vec<FieldInfo> {
                let d = $ty::default();
                // Exhaustive: a field of the Rust message missing from this list is an error.
                let $ty { $($f: _),* } = d;
                vec![$(info(stringify!($f), offset_of!($ty, $f), &d.$f)),*]
            }
            fn to_bytes(&self) -> Vec<u8> {
                let mut out = vec![0u8; size_of::<$ty>()];
                $(
                    let o = offset_of!($ty, $f);
                    self.$f.put(&mut out[o..o + size_of_val(&self.$f)]);
                )*
                out
            }
            fn from_bytes(b: &[u8]) -> Result<Self> {
                check_len(Self::NAME, b, size_of::<$ty>())?;
                let mut v = $ty::default();
                $(
                    let o = offset_of!($ty, $f);
                    v.$f = Field::get(&b[o..o + size_of_val(&v.$f)]);
                )*
                Ok(v)
            }
            fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                let d = PyDict::new(py);
                $( d.set_item(stringify!($f), self.$f.to_py(py)?)?; )*
                Ok(d)
            }
            fn from_dict(d: &Bound<'_, PyDict>) -> Result<Self> {
                const NAMES: &[&str] = &[$(stringify!($f)),*];
                for k in d.keys() {
                    let k: String = k.extract().map_err(|_| bad_value("field name", &k, "expected a str"))?;
                    if !NAMES.contains(&k.as_str()) {
                        return Err(Error::parameter(
                            k.clone(),
                            None,
                            &format!("{} has no such field (fields: {})", Self::NAME, NAMES.join(", ")),
                        ));
                    }
                }
                let mut v = $ty::default();
                $(
                    if let Some(x) = d.get_item(stringify!($f)).ok().flatten() {
                        v.$f = Field::from_py(&x, concat!(stringify!($ty), ".", stringify!($f)))?;
                    }
                )*
                Ok(v)
            }
        }
    };
}

message!(MocapPose {
    timestamp_ns,
    seq,
    body,
    reserved,
    position_m,
    orientation_xyzw
});
message!(ImuSample {
    timestamp_ns,
    seq,
    drone,
    reserved,
    gyro_rad_s,
    accel_m_s2
});
message!(MotorCommand {
    timestamp_ns,
    seq,
    sample_seq,
    sample_timestamp_ns,
    drone,
    mode,
    rotor_rad_s
});
message!(ModeRequest {
    timestamp_ns,
    seq,
    request,
    reserved
});
message!(Setpoint {
    timestamp_ns,
    seq,
    kind,
    reserved,
    q_x_m,
    qd_x_m_s,
    qdd_x_m_s2
});
message!(DaemonStatus {
    timestamp_ns,
    seq,
    time_s,
    sensor_time_s,
    mode,
    failsafe,
    estimator,
    controller,
    reference_time_s,
    q_x_m,
    reference_q_x_m,
    loop_last_ns,
    loop_max_ns,
    jitter_last_ns,
    jitter_max_ns,
    overruns,
    imu_missed_ticks,
    accepted_imu,
    accepted_mocap,
    rejected_imu,
    rejected_mocap,
    rejected_requests,
    log_dropped,
    driver_reattached,
    estimator_rejections,
    assembly,
    reserved,
    mode_switches,
    external_tau,
    external_len,
    observer,
    external_force_n,
    external_moment_nm,
    observer_refused
});

/// Every message type name (Rust), in the order of `fpr_msg::messages`.
pub(crate) const MESSAGES: [&str; 6] = [
    MocapPose::NAME,
    ImuSample::NAME,
    MotorCommand::NAME,
    ModeRequest::NAME,
    Setpoint::NAME,
    DaemonStatus::NAME,
];

fn layout<'py, T: Message>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("type_name", T::wire_type_name())?;
    d.set_item("size", size_of::<T>())?;
    d.set_item("align", align_of::<T>())?;
    let fields = PyList::empty(py);
    for f in T::fields() {
        let fd = PyDict::new(py);
        fd.set_item("name", f.name)?;
        fd.set_item("offset", f.offset)?;
        fd.set_item("size", f.size)?;
        fd.set_item("typestr", f.typestr)?;
        fd.set_item("shape", pyo3::types::PyTuple::new(py, f.shape)?)?;
        fields.append(fd)?;
    }
    d.set_item("fields", fields)?;
    Ok(d)
}

/// The layout of every message of `fpr_msg::messages`, from Rust: `{name: {"type_name",
/// "size", "align", "fields": [{"name", "offset", "size", "typestr", "shape"}, …]}}`.
#[pyfunction]
#[pyo3(name = "_message_layouts")]
pub fn message_layouts(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(MocapPose::NAME, layout::<MocapPose>(py)?)?;
    d.set_item(ImuSample::NAME, layout::<ImuSample>(py)?)?;
    d.set_item(MotorCommand::NAME, layout::<MotorCommand>(py)?)?;
    d.set_item(ModeRequest::NAME, layout::<ModeRequest>(py)?)?;
    d.set_item(Setpoint::NAME, layout::<Setpoint>(py)?)?;
    d.set_item(DaemonStatus::NAME, layout::<DaemonStatus>(py)?)?;
    Ok(d)
}

/// `CamelCase` → `CAMEL_CASE` (the Python enum member names).
fn upper_snake(s: &str) -> String {
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

/// The wire values of the enums and bit sets of `fpr_daemon` (`Mode`, `Request`,
/// `SetpointKind`: every value `from_u32` accepts; `failsafe` bits; `reject` indices), the
/// service names and the constants a client needs, from Rust.
#[pyfunction]
#[pyo3(name = "_message_constants")]
pub fn message_constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    let modes = PyDict::new(py);
    let requests = PyDict::new(py);
    let kinds = PyDict::new(py);
    for v in 0..256u32 {
        if let Some(x) = Mode::from_u32(v) {
            modes.set_item(upper_snake(&format!("{x:?}")), v)?;
        }
        if let Some(x) = Request::from_u32(v) {
            requests.set_item(upper_snake(&format!("{x:?}")), v)?;
        }
        if let Some(x) = SetpointKind::from_u32(v) {
            kinds.set_item(upper_snake(&format!("{x:?}")), v)?;
        }
    }
    d.set_item("Mode", modes)?;
    d.set_item("Request", requests)?;
    d.set_item("SetpointKind", kinds)?;
    let fs = PyDict::new(py);
    use m::failsafe as f;
    for (n, v) in [
        ("MOCAP_STALE", f::MOCAP_STALE),
        ("ESTIMATOR_DIVERGED", f::ESTIMATOR_DIVERGED),
        ("DRIVER_LOST", f::DRIVER_LOST),
        ("SHUTDOWN", f::SHUTDOWN),
        ("SETPOINT_LOST", f::SETPOINT_LOST),
        ("TILTED", f::TILTED),
    ] {
        fs.set_item(n, v)?;
    }
    d.set_item("Failsafe", fs)?;
    let ob = PyDict::new(py);
    for (n, v) in [
        ("RUNNING", m::observer::RUNNING),
        ("VALID", m::observer::VALID),
        ("POINT", m::observer::POINT),
    ] {
        ob.set_item(n, v)?;
    }
    d.set_item("ObserverFlags", ob)?;
    let rj = PyDict::new(py);
    use m::reject as r;
    for (n, v) in [
        ("NON_FINITE", r::NON_FINITE),
        ("OUT_OF_RANGE", r::OUT_OF_RANGE),
        ("OUT_OF_ORDER", r::OUT_OF_ORDER),
        ("DUPLICATE", r::DUPLICATE),
        ("STALE", r::STALE),
    ] {
        rj.set_item(n, v)?;
    }
    d.set_item("Reject", rj)?;
    d.set_item("REJECT_COUNT", r::COUNT)?;
    d.set_item("MAX_DRONES", m::MAX_DRONES)?;
    let sv = PyDict::new(py);
    for (n, v) in [
        ("MOCAP", services::MOCAP),
        ("IMU", services::IMU),
        ("MOTOR_COMMAND", services::MOTOR_COMMAND),
        ("MODE_REQUEST", services::MODE_REQUEST),
        ("SETPOINT", services::SETPOINT),
        ("STATUS", services::STATUS),
    ] {
        sv.set_item(n, v)?;
    }
    d.set_item("services", sv)?;
    d.set_item("DRIVER_NODE_PREFIX", services::DRIVER_NODE_PREFIX)?;
    d.set_item("DAEMON_NODE", services::DAEMON_NODE)?;
    d.set_item("ROOT_DIR", services::ROOT_DIR)?;
    d.set_item("BUFFER", services::BUFFER)?;
    Ok(d)
}

fn unknown_type(name: &str) -> Error {
    Error::parameter(
        "message",
        Some(format!("{name:?}")),
        &format!("not a message type (types: {})", MESSAGES.join(", ")),
    )
}

fn decode_as<'py, T: Message>(py: Python<'py>, data: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    let v = T::from_bytes(data)?;
    v.to_dict(py)
}

fn encode_as<T: Message>(d: &Bound<'_, PyDict>) -> PyResult<Vec<u8>> {
    Ok(T::from_dict(d)?.to_bytes())
}

/// Runs `$body` with `$t` bound to the message type named `$name` (or an error).
macro_rules! by_name {
    ($name:expr, $t:ident => $body:expr) => {
        match $name {
            "MocapPose" => {
                type $t = MocapPose;
                $body
            }
            "ImuSample" => {
                type $t = ImuSample;
                $body
            }
            "MotorCommand" => {
                type $t = MotorCommand;
                $body
            }
            "ModeRequest" => {
                type $t = ModeRequest;
                $body
            }
            "Setpoint" => {
                type $t = Setpoint;
                $body
            }
            "DaemonStatus" => {
                type $t = DaemonStatus;
                $body
            }
            other => Err(unknown_type(other).into()),
        }
    };
}

/// Decodes the wire bytes of message `message` (a type name such as `"MocapPose"`) into
/// the Rust struct, and returns its fields as a dict (Rust's reading of the bytes).
#[pyfunction]
#[pyo3(name = "_message_decode")]
pub fn message_decode<'py>(py: Python<'py>, message: &str, data: &[u8]) -> PyResult<Bound<'py, PyDict>> {
    by_name!(message, T => decode_as::<T>(py, data))
}

/// Encodes a dict of fields (missing ones 0) as message `message` through the Rust struct:
/// the wire bytes Rust would send.
#[pyfunction]
#[pyo3(name = "_message_encode")]
pub fn message_encode<'py>(
    py: Python<'py>,
    message: &str,
    fields: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyBytes>> {
    let b = by_name!(message, T => encode_as::<T>(fields))?;
    Ok(PyBytes::new(py, &b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_cover_every_byte_once() {
        fn check<T: Message>() {
            let f = T::fields();
            let mut end = 0;
            for x in &f {
                assert!(x.offset >= end, "{}: {} overlaps", T::NAME, x.name);
                end = x.offset + x.size;
            }
            assert_eq!(end, size_of::<T>(), "{}: trailing padding", T::NAME);
            assert_eq!(
                f.iter().map(|x| x.size).sum::<usize>(),
                size_of::<T>(),
                "{}: padding",
                T::NAME
            );
            assert!(T::wire_type_name().starts_with(&format!("fpr::{}.v", T::NAME)));
            let v = T::default();
            assert_eq!(T::from_bytes(&v.to_bytes()).unwrap().to_bytes(), v.to_bytes());
        }
        check::<MocapPose>();
        check::<ImuSample>();
        check::<MotorCommand>();
        check::<ModeRequest>();
        check::<Setpoint>();
        check::<DaemonStatus>();
    }

    #[test]
    fn bytes_round_trip_through_the_struct() {
        let s = Setpoint {
            timestamp_ns: 7,
            seq: u64::MAX,
            kind: 2,
            reserved: 0,
            q_x_m: [-0.45, 0.75, 0.45, f64::NAN],
            qd_x_m_s: [1.0, 2.0, 3.0, 4.0],
            qdd_x_m_s2: [-1.0, -2.0, -3.0, -4.0],
        };
        let b = s.to_bytes();
        assert_eq!(&b[..8], &7u64.to_ne_bytes());
        assert_eq!(&b[24..32], &(-0.45f64).to_ne_bytes());
        let back = Setpoint::from_bytes(&b).unwrap();
        assert_eq!(back.to_bytes(), b);
        assert!(Setpoint::from_bytes(&b[1..]).is_err());
    }

    #[test]
    fn enum_names() {
        assert_eq!(upper_snake("TakeOff"), "TAKE_OFF");
        assert_eq!(upper_snake("Disarmed"), "DISARMED");
    }
}
