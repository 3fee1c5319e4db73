//! `fpr.daemon.Client` (`fpr._fpr.DaemonClient`): a pilot of `fpr-daemon` over iceoryx2
//! shared memory, through the services and settings of `fpr_msg::services` (the same
//! code the daemon and the SITL driver open them with).
//!
//! It publishes mode requests and setpoints, follows the daemon's status and can
//! subscribe to the motor commands, IMU samples and motion-capture poses. Messages come
//! back as numpy records of the hand-written dtypes of `fpr.messages` (checked against
//! the Rust layouts by the tests). Blocking waits poll the status service with the GIL
//! released between polls (0.2 ms sleeps) and check for signals (Ctrl-C) on every
//! round. The node is named `fpr-client-py-<pid>-<n>`: never with the driver prefix,
//! so that the daemon's dead-node monitor never takes a client for a hardware driver.

use crate::errors::{Error, exceptions};
use crate::messages::Message;
use fpr_msg::Mode;
use fpr_msg::clock::monotonic_ns;
use fpr_msg::messages::{
    DaemonStatus, ImuSample, MocapPose, ModeRequest, MotorCommand, Request, Setpoint, SetpointKind,
};
use fpr_msg::services::{self, DRIVER_NODE_PREFIX, IpcError, IpcNode, Pub, Sub, recv, send};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyList, PyTuple};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Sleep between two polls of a blocking wait (GIL released).
const POLL: Duration = Duration::from_micros(200);

static CLIENTS: AtomicU64 = AtomicU64::new(0);

fn ipc(e: IpcError) -> Error {
    Error::Daemon(e.to_string())
}

/// Validates `root` the way `fpr_msg::services::config` does.
fn check_root(root: &str) -> Result<(), Error> {
    services::config(Some(root)).map(|_| ()).map_err(|e| match e {
        IpcError::BadRoot(r) => Error::parameter(
            "root",
            Some(format!("{r:?}")),
            "must be 1 to 64 ASCII letters, digits, `_` or `-`",
        ),
        other => ipc(other),
    })?;
    Ok(())
}

/// Removes every iceoryx2 file of root `root` (`/tmp/iceoryx2/fpr/<root>/` and the
/// `/dev/shm/<root>_*` segments), as `fpr_msg::services::cleanup`: for tests, or after
/// a crash, when no process of that root is left (it pulls the shared memory from under
/// the processes still running there). Raises `ParameterError` for a root that is not
/// 1 to 64 ASCII letters, digits, `_` or `-`.
#[pyfunction]
#[pyo3(name = "_cleanup")]
pub fn cleanup(root: &str) -> PyResult<()> {
    check_root(root)?;
    services::cleanup(root);
    Ok(())
}

/// The subscribable services of a client (everything but the status).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stream {
    MotorCommand,
    Imu,
    Mocap,
}

impl Stream {
    fn parse(service: &str) -> Result<Self, Error> {
        Ok(match service {
            services::MOTOR_COMMAND => Self::MotorCommand,
            services::IMU => Self::Imu,
            services::MOCAP => Self::Mocap,
            other => {
                return Err(Error::parameter(
                    "service",
                    Some(format!("{other:?}")),
                    &format!(
                        "not a subscribable service (one of {:?}, {:?}, {:?}; the status is read with status())",
                        services::MOTOR_COMMAND,
                        services::IMU,
                        services::MOCAP
                    ),
                ));
            }
        })
    }
}

/// The ports of an open client (the node last: ports go first).
struct Ports {
    status: Sub<DaemonStatus>,
    request: Pub<ModeRequest>,
    setpoint: Pub<Setpoint>,
    motor: Option<Sub<MotorCommand>>,
    imu: Option<Sub<ImuSample>>,
    mocap: Option<Sub<MocapPose>>,
    node: IpcNode,
}

impl Ports {
    fn subscribe(&mut self, s: Stream) -> Result<(), Error> {
        match s {
            Stream::MotorCommand if self.motor.is_none() => {
                self.motor = Some(services::subscriber(&self.node, services::MOTOR_COMMAND).map_err(ipc)?)
            }
            Stream::Imu if self.imu.is_none() => {
                self.imu = Some(services::subscriber(&self.node, services::IMU).map_err(ipc)?)
            }
            Stream::Mocap if self.mocap.is_none() => {
                self.mocap = Some(services::subscriber(&self.node, services::MOCAP).map_err(ipc)?)
            }
            _ => {}
        }
        Ok(())
    }
}

fn drain<T: Message>(sub: &Option<Sub<T>>, service: &str) -> Result<Vec<u8>, Error> {
    let Some(sub) = sub else {
        return Err(Error::parameter(
            "service",
            Some(format!("{service:?}")),
            "not subscribed: call subscribe() first (samples published before are not delivered)",
        ));
    };
    let mut out = Vec::new();
    while let Some(v) = recv(sub) {
        out.extend_from_slice(&v.to_bytes());
    }
    Ok(out)
}

/// A record of `fpr.messages` from the bytes of a message (the numpy dtype decodes it).
fn record<'py, T: Message>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    py.import("fpr.messages")?
        .getattr("from_bytes")?
        .call1((T::NAME, PyBytes::new(py, &v.to_bytes())))
}

/// A request or a mode given as an int (or IntEnum) or a name.
fn wire_int(obj: &Bound<'_, PyAny>, field: &str) -> Result<i64, Error> {
    obj.extract::<i64>().map_err(|_| {
        Error::parameter(
            field,
            Some(obj.repr().map(|r| r.to_string()).unwrap_or_default()),
            "expected an int, an enum member of fpr.messages or a name",
        )
    })
}

fn mode_of(obj: &Bound<'_, PyAny>) -> Result<Mode, Error> {
    let bad = |v: String| {
        Error::parameter(
            "mode",
            Some(v),
            "not a mode (disarmed 0, armed 1, takeoff 2, tracking 3, hold 4, landing 5)",
        )
    };
    if let Ok(s) = obj.extract::<String>() {
        let k = s.to_ascii_lowercase().replace('_', "");
        return (0..=255)
            .filter_map(Mode::from_u32)
            .find(|m| m.name() == k)
            .ok_or_else(|| bad(format!("{s:?}")));
    }
    let v = wire_int(obj, "mode")?;
    u32::try_from(v)
        .ok()
        .and_then(Mode::from_u32)
        .ok_or_else(|| bad(v.to_string()))
}

/// The modes of a `wait_for` argument: one mode or an iterable of modes.
fn modes_of(obj: &Bound<'_, PyAny>) -> Result<Vec<Mode>, Error> {
    if obj.extract::<String>().is_err()
        && obj.extract::<i64>().is_err()
        && let Ok(it) = obj.try_iter()
    {
        let mut out = Vec::new();
        for x in it {
            let x = x.map_err(|_| Error::parameter("mode", None, "expected a mode or an iterable of modes"))?;
            out.push(mode_of(&x)?);
        }
        if out.is_empty() {
            return Err(Error::parameter("mode", Some("[]".into()), "no mode to wait for"));
        }
        return Ok(out);
    }
    Ok(vec![mode_of(obj)?])
}

fn timeout_of(t: Option<f64>, field: &str) -> Result<Option<Duration>, Error> {
    match t {
        None => Ok(None),
        // Beyond what a Duration holds: no limit.
        Some(x) if x.is_finite() && x >= 0.0 => Ok(Duration::try_from_secs_f64(x).ok()),
        Some(x) => Err(Error::parameter(
            field,
            Some(x.to_string()),
            "must be a finite number of seconds >= 0 (or None: no limit)",
        )),
    }
}

/// A vector of 4 finite values for setpoint field `field` (zeros when absent).
fn q4(arr: Option<&crate::convert::ArrayArg<'_>>, field: &str) -> Result<[f64; 4], Error> {
    let Some(a) = arr else {
        return Ok([0.0; 4]);
    };
    let v = crate::convert::vector(a, field, 4)?;
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(Error::parameter(
                format!("{field}[{i}]"),
                Some(x.to_string()),
                "must be finite",
            ));
        }
    }
    Ok([v[0], v[1], v[2], v[3]])
}

/// A client of `fpr-daemon` over iceoryx2 shared memory (a pilot): mode requests,
/// setpoints, the daemon's status, and optionally the motor commands, IMU samples and
/// motion-capture poses. See the module `fpr.daemon` and the README ("Python client").
///
/// Not thread-safe: use a client from the thread that created it.
#[pyclass(unsendable, module = "fpr._fpr")]
pub struct DaemonClient {
    ports: Option<Ports>,
    root: Option<String>,
    name: String,
    last: Option<DaemonStatus>,
    modes: Vec<(u32, f64, f64)>,
    received: u64,
    request_seq: u64,
    setpoint_seq: u64,
}

impl DaemonClient {
    fn ports(&mut self) -> Result<&mut Ports, Error> {
        self.ports
            .as_mut()
            .ok_or_else(|| Error::Daemon(format!("client {} is closed", self.name)))
    }

    /// Takes every pending status (in order), recording mode changes; returns the first
    /// for which `pred` holds, or (with `newest`) the newest of them.
    fn take(&mut self, newest: bool, pred: &dyn Fn(&DaemonStatus) -> bool) -> Result<Option<DaemonStatus>, Error> {
        let mut found = None;
        while let Some(s) = recv(&self.ports()?.status) {
            self.received += 1;
            if self.modes.last().is_none_or(|m| m.0 != s.mode) {
                self.modes.push((s.mode, s.time_s, s.sensor_time_s));
            }
            self.last = Some(s);
            if newest {
                found = Some(s);
            } else if pred(&s) {
                return Ok(Some(s));
            }
        }
        Ok(found)
    }

    /// Waits (GIL released between polls, signals checked) for a status satisfying
    /// `pred`; `newest`: the newest pending one (any status).
    fn wait(
        &mut self,
        py: Python<'_>,
        timeout: Option<Duration>,
        newest: bool,
        pred: &dyn Fn(&DaemonStatus) -> bool,
        what: &str,
    ) -> PyResult<DaemonStatus> {
        let deadline = timeout.and_then(|t| Instant::now().checked_add(t));
        loop {
            if let Some(s) = self.take(newest, pred)? {
                return Ok(s);
            }
            let now = Instant::now();
            if deadline.is_some_and(|d| now >= d) {
                return Err(self.timeout_error(py, what, timeout.unwrap_or_default()));
            }
            py.check_signals()?;
            let nap = deadline.map_or(POLL, |d| POLL.min(d - now));
            py.detach(move || std::thread::sleep(nap));
        }
    }

    fn timeout_error(&self, py: Python<'_>, what: &str, t: Duration) -> PyErr {
        let last = match &self.last {
            Some(s) => format!(
                "last status: mode {} ({}), failsafe {:#x}, estimator {:#06b}, daemon time {:.3} s",
                Mode::from_u32(s.mode).map_or("?", Mode::name),
                s.mode,
                s.failsafe,
                s.estimator,
                s.time_s
            ),
            None => format!(
                "no status received at all (is fpr-daemon running with root {}?)",
                self.root.as_deref().map_or("(default)".into(), |r| format!("{r:?}"))
            ),
        };
        let msg = format!("{what}: nothing within {:.3} s; {last}", t.as_secs_f64());
        let Ok(exc) = exceptions(py) else {
            return pyo3::exceptions::PyTimeoutError::new_err(msg);
        };
        let err = PyErr::from_type(exc.timeout.bind(py).clone(), msg);
        let status = match &self.last {
            Some(s) => record(py, s).map(Bound::unbind).ok(),
            None => None,
        };
        let _ = err.value(py).setattr("status", status);
        err
    }

    fn send_request(&mut self, r: Request) -> Result<u64, Error> {
        self.request_seq += 1;
        let m = ModeRequest {
            timestamp_ns: monotonic_ns(),
            seq: self.request_seq,
            request: r as u32,
            reserved: 0,
        };
        send(&self.ports()?.request, m).map_err(ipc)?;
        Ok(m.seq)
    }

    fn next_setpoint_seq(&mut self) -> u64 {
        // Must increase, also across clients: CLOCK_MONOTONIC, +1 at least.
        self.setpoint_seq = monotonic_ns().max(self.setpoint_seq + 1);
        self.setpoint_seq
    }

    fn send_setpoint_msg(&mut self, s: Setpoint) -> Result<u64, Error> {
        send(&self.ports()?.setpoint, s).map_err(ipc)?;
        Ok(s.seq)
    }
}

#[pymethods]
impl DaemonClient {
    /// Opens a client under iceoryx2 root `root` (the daemon's `--root`; `None`:
    /// iceoryx2's default root). `name`: the node name (default `fpr-client-py-<pid>-<n>`;
    /// must not start with the drivers' prefix `fpr-driver`). `subscribe`: services to
    /// subscribe to at once (see `subscribe`).
    #[new]
    #[pyo3(signature = (root = None, *, name = None, subscribe = Vec::new()))]
    fn new(root: Option<String>, name: Option<String>, subscribe: Vec<String>) -> PyResult<Self> {
        if let Some(r) = &root {
            check_root(r)?;
        }
        let name = match name {
            Some(n) if n.starts_with(DRIVER_NODE_PREFIX) => {
                return Err(Error::parameter(
                    "name",
                    Some(format!("{n:?}")),
                    &format!(
                        "node names starting with {DRIVER_NODE_PREFIX:?} are hardware drivers for the daemon's \
                         dead-node monitor; a client must not use them"
                    ),
                )
                .into());
            }
            Some(n) => n,
            None => format!(
                "fpr-client-py-{}-{}",
                std::process::id(),
                CLIENTS.fetch_add(1, Ordering::Relaxed)
            ),
        };
        let streams = subscribe
            .iter()
            .map(|s| Stream::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        let cfg = services::config(root.as_deref()).map_err(ipc)?;
        let node = services::node(&cfg, &name).map_err(ipc)?;
        let mut ports = Ports {
            status: services::subscriber(&node, services::STATUS).map_err(ipc)?,
            request: services::publisher(&node, services::MODE_REQUEST).map_err(ipc)?,
            setpoint: services::publisher(&node, services::SETPOINT).map_err(ipc)?,
            motor: None,
            imu: None,
            mocap: None,
            node,
        };
        for s in streams {
            ports.subscribe(s)?;
        }
        Ok(Self {
            ports: Some(ports),
            root,
            name,
            last: None,
            modes: Vec::new(),
            received: 0,
            request_seq: 0,
            setpoint_seq: 0,
        })
    }

    /// The iceoryx2 root (`None`: iceoryx2's default).
    #[getter]
    fn root(&self) -> Option<String> {
        self.root.clone()
    }

    /// The iceoryx2 node name of this client.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// Whether `close()` was called.
    #[getter]
    fn closed(&self) -> bool {
        self.ports.is_none()
    }

    /// Statuses received so far.
    #[getter]
    fn received(&self) -> u64 {
        self.received
    }

    /// The last status received (a `fpr.messages.DaemonStatus` record), or `None`; does
    /// not read shared memory.
    #[getter]
    fn last_status<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        self.last.as_ref().map(|s| record(py, s)).transpose()
    }

    /// Mode changes seen in the statuses received so far: `(mode, time_s, sensor_time_s)`
    /// per change (mode as `int`, daemon time and sensor time in s), the first status
    /// included.
    #[getter]
    fn modes_seen<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let items = self
            .modes
            .iter()
            .map(|&(m, t, st)| {
                PyTuple::new(
                    py,
                    [
                        m.into_pyobject(py)?.into_any(),
                        t.into_pyobject(py)?.into_any(),
                        st.into_pyobject(py)?.into_any(),
                    ],
                )
            })
            .collect::<PyResult<Vec<_>>>()?;
        PyList::new(py, items)
    }

    /// Subscribes to `services` (`"fpr/motor_command"`, `"fpr/imu"`, `"fpr/mocap"`):
    /// samples published from now on are buffered (the newest 256 per service) until
    /// `receive_all`.
    #[pyo3(signature = (*services))]
    fn subscribe(&mut self, services: Vec<String>) -> PyResult<()> {
        let streams = services
            .iter()
            .map(|s| Stream::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        let p = self.ports()?;
        for s in streams {
            p.subscribe(s)?;
        }
        Ok(())
    }

    /// Every sample of `service` pending since the last call (subscribed with `subscribe`),
    /// oldest first, as a numpy structured array of the service's dtype
    /// (`fpr.messages.MotorCommand`, `ImuSample` or `MocapPose`), shape `(N,)`.
    fn receive_all<'py>(&mut self, py: Python<'py>, service: &str) -> PyResult<Bound<'py, PyAny>> {
        let s = Stream::parse(service)?;
        let p = self.ports()?;
        let (name, bytes) = match s {
            Stream::MotorCommand => (MotorCommand::NAME, drain(&p.motor, service)?),
            Stream::Imu => (ImuSample::NAME, drain(&p.imu, service)?),
            Stream::Mocap => (MocapPose::NAME, drain(&p.mocap, service)?),
        };
        py.import("fpr.messages")?
            .getattr("array_from_bytes")?
            .call1((name, PyBytes::new(py, &bytes)))
    }

    /// The newest daemon status published since the last read, waiting up to `timeout`
    /// s (`None`: no limit) for one if none is pending; a `fpr.messages.DaemonStatus`
    /// record. Raises `DaemonTimeout` when none arrives (the daemon publishes one per
    /// tick: every 1 ms in real time).
    #[pyo3(signature = (timeout = 1.0))]
    fn status<'py>(&mut self, py: Python<'py>, timeout: Option<f64>) -> PyResult<Bound<'py, PyAny>> {
        let t = timeout_of(timeout, "timeout")?;
        let s = self.wait(py, t, true, &|_| true, "status")?;
        record(py, &s)
    }

    /// Waits up to `timeout` s (`None`: no limit) for a status whose mode is `mode` (a
    /// `Mode`, its int or name such as `"tracking"`, or an iterable of them; `None`: any
    /// mode) and whose `estimator` and `failsafe` have every bit of `estimator` and
    /// `failsafe` set; every status received is checked, in order. Returns that status
    /// record; raises `DaemonTimeout` (with the last status) otherwise.
    #[pyo3(signature = (mode = None, timeout = 30.0, *, estimator = 0, failsafe = 0))]
    fn wait_for<'py>(
        &mut self,
        py: Python<'py>,
        mode: Option<&Bound<'py, PyAny>>,
        timeout: Option<f64>,
        estimator: u32,
        failsafe: u32,
    ) -> PyResult<Bound<'py, PyAny>> {
        let t = timeout_of(timeout, "timeout")?;
        let modes = mode.map(modes_of).transpose()?;
        let names = modes.as_ref().map_or("any mode".to_owned(), |m| {
            m.iter().map(|x| x.name()).collect::<Vec<_>>().join(" or ")
        });
        let what = format!(
            "waiting for {names}{}{}",
            if estimator != 0 {
                format!(", estimator bits {estimator:#06b}")
            } else {
                String::new()
            },
            if failsafe != 0 {
                format!(", failsafe bits {failsafe:#x}")
            } else {
                String::new()
            }
        );
        let pred = move |s: &DaemonStatus| {
            modes.as_ref().is_none_or(|m| m.iter().any(|&x| x as u32 == s.mode))
                && s.estimator & estimator == estimator
                && s.failsafe & failsafe == failsafe
        };
        let s = self.wait(py, t, false, &pred, &what)?;
        record(py, &s)
    }

    /// Sends a mode request (`fpr.messages.Request` or its int: arm 1, disarm 2,
    /// take-off 3, land 4). Returns its sequence number. The daemon applies it on its
    /// next tick, or refuses it (counted in `rejected_requests` of the status): watch
    /// the mode with `wait_for`.
    fn request(&mut self, request: &Bound<'_, PyAny>) -> PyResult<u64> {
        let v = wire_int(request, "request")?;
        let r = u32::try_from(v).ok().and_then(Request::from_u32).ok_or_else(|| {
            Error::parameter(
                "request",
                Some(v.to_string()),
                "not a Request (arm 1, disarm 2, take-off 3, land 4)",
            )
        })?;
        Ok(self.send_request(r)?)
    }

    /// Requests arming (disarmed → armed, rotors idle; refused unless the estimator is
    /// ready). Returns the request's sequence number.
    fn arm(&mut self) -> PyResult<u64> {
        Ok(self.send_request(Request::Arm)?)
    }

    /// Requests disarming (armed → disarmed; refused in flight). Returns the sequence number.
    fn disarm(&mut self) -> PyResult<u64> {
        Ok(self.send_request(Request::Disarm)?)
    }

    /// Requests the take-off (armed → take-off ramp to the start of the reference, then
    /// tracking). Returns the sequence number.
    fn take_off(&mut self) -> PyResult<u64> {
        Ok(self.send_request(Request::TakeOff)?)
    }

    /// Requests the landing (any flight mode → landing ramp, then disarmed). Returns the
    /// sequence number.
    fn land(&mut self) -> PyResult<u64> {
        Ok(self.send_request(Request::Land)?)
    }

    /// Streams one setpoint (`SetpointKind.STREAM`): `q_x_m` = `[y_1 z_1 y_2 z_2]` of the
    /// joint points `O_1`, `O_3` in m, in the vertical plane `x = 0` of the world frame
    /// `F_o` (`z` up); `qd_x_m_s` in m/s and `qdd_x_m_s2` in m/s² (zeros when omitted).
    /// Arrays or sequences of 4 finite values (`DimensionError`, `ParameterError`
    /// otherwise). A stream must keep coming: the daemon holds position when none came
    /// for `failsafe.setpoint_timeout` (0.2 s of daemon time by default). Returns the
    /// sequence number (increasing: `CLOCK_MONOTONIC` ns).
    #[pyo3(signature = (q_x_m, qd_x_m_s = None, qdd_x_m_s2 = None))]
    fn send_setpoint(
        &mut self,
        q_x_m: crate::convert::ArrayArg<'_>,
        qd_x_m_s: Option<crate::convert::ArrayArg<'_>>,
        qdd_x_m_s2: Option<crate::convert::ArrayArg<'_>>,
    ) -> PyResult<u64> {
        let q = q4(Some(&q_x_m), "q_x_m")?;
        let qd = q4(qd_x_m_s.as_ref(), "qd_x_m_s")?;
        let qdd = q4(qdd_x_m_s2.as_ref(), "qdd_x_m_s2")?;
        let s = Setpoint {
            timestamp_ns: monotonic_ns(),
            seq: self.next_setpoint_seq(),
            kind: SetpointKind::Stream as u32,
            reserved: 0,
            q_x_m: q,
            qd_x_m_s: qd,
            qdd_x_m_s2: qdd,
        };
        Ok(self.send_setpoint_msg(s)?)
    }

    /// Selects the daemon's configured trajectory (`SetpointKind.TRAJECTORY`; accepted
    /// before tracking starts, and only if the daemon has a trajectory). Returns the
    /// sequence number.
    fn select_trajectory(&mut self) -> PyResult<u64> {
        let s = Setpoint {
            timestamp_ns: monotonic_ns(),
            seq: self.next_setpoint_seq(),
            kind: SetpointKind::Trajectory as u32,
            ..Default::default()
        };
        Ok(self.send_setpoint_msg(s)?)
    }

    /// Publishes a raw message as it is (no validation, no stamping) on the pilot
    /// services: a `fpr.messages.ModeRequest` record (or its bytes) on
    /// `fpr/mode_request`, a `Setpoint` on `fpr/setpoint`; `message` is the type name.
    /// For tools and tests of the daemon's refusals.
    fn publish(&mut self, message: &str, data: &Bound<'_, PyAny>) -> PyResult<()> {
        let bytes: Vec<u8> = match data.cast::<PyBytes>() {
            Ok(b) => b.as_bytes().to_vec(),
            Err(_) => data
                .py()
                .import("fpr.messages")?
                .getattr("to_bytes")?
                .call1((data, message))?
                .extract()?,
        };
        match message {
            "ModeRequest" => {
                let m = ModeRequest::from_bytes(&bytes)?;
                send(&self.ports()?.request, m).map_err(ipc)?;
            }
            "Setpoint" => {
                let s = Setpoint::from_bytes(&bytes)?;
                send(&self.ports()?.setpoint, s).map_err(ipc)?;
            }
            other => {
                return Err(Error::parameter(
                    "message",
                    Some(format!("{other:?}")),
                    "a client publishes \"ModeRequest\" or \"Setpoint\"",
                )
                .into());
            }
        }
        Ok(())
    }

    /// Closes the ports and the node (idempotent); later calls raise `DaemonError`.
    fn close(&mut self) {
        self.ports = None;
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, PyTuple>) -> bool {
        self.close();
        false
    }

    fn __repr__(&self) -> String {
        format!(
            "fpr.daemon.Client(root={}, name={:?}{})",
            self.root.as_deref().map_or("None".into(), |r| format!("{r:?}")),
            self.name,
            if self.ports.is_none() { ", closed" } else { "" }
        )
    }
}
