//! The iceoryx2 services and how every process opens them (same settings everywhere,
//! or iceoryx2 refuses to connect).
//!
//! | service | payload | publisher | subscribers |
//! |---|---|---|---|
//! | `fpr/mocap` | [`MocapPose`] | driver | daemon |
//! | `fpr/imu` | [`ImuSample`] | driver | daemon |
//! | `fpr/motor_command` | [`MotorCommand`] | daemon | driver |
//! | `fpr/mode_request` | [`ModeRequest`] | pilot | daemon |
//! | `fpr/setpoint` | [`Setpoint`] | pilot | daemon |
//! | `fpr/status` | [`DaemonStatus`] | daemon | pilot, driver, tools |
//!
//! Services live under an iceoryx2 root ([`config`]): one root per robot, or per test. Drivers name their node with the
//! [`DRIVER_NODE_PREFIX`] so that the daemon can tell when one dies.

use crate::messages::{DaemonStatus, ImuSample, MocapPose, ModeRequest, MotorCommand, Setpoint};
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::node::NodeView;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use std::fmt;

/// A node of this stack.
pub type IpcNode = Node<ipc::Service>;
/// A publisher of `T`.
pub type Pub<T> = Publisher<ipc::Service, T, ()>;
/// A subscriber of `T`.
pub type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// Motion-capture poses.
pub const MOCAP: &str = "fpr/mocap";
/// IMU samples.
pub const IMU: &str = "fpr/imu";
/// Motor commands.
pub const MOTOR_COMMAND: &str = "fpr/motor_command";
/// Mode requests.
pub const MODE_REQUEST: &str = "fpr/mode_request";
/// Setpoints.
pub const SETPOINT: &str = "fpr/setpoint";
/// Daemon status.
pub const STATUS: &str = "fpr/status";

/// Node names of sensor drivers start with this.
pub const DRIVER_NODE_PREFIX: &str = "fpr-driver";
/// Node name of the daemon.
pub const DAEMON_NODE: &str = "fpr-daemon";
/// Samples a subscriber buffers (older ones are overwritten: safe overflow).
pub const BUFFER: usize = 256;

/// Why a shared-memory operation failed (one variant per operation, with iceoryx2's own
/// error where it has a type).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum IpcError {
    /// A root that is not 1 to 64 ASCII letters, digits, `_` or `-` (the root given).
    BadRoot(String),
    /// iceoryx2 refused a name or a path (which one, its error in debug form).
    Name(&'static str, String),
    /// The node could not be created.
    Node(NodeCreationFailure),
    /// A publish-subscribe service could not be opened or created.
    Service {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        error: PublishSubscribeOpenOrCreateError,
    },
    /// A publisher could not be created.
    Publisher {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        error: PublisherCreateError,
    },
    /// A subscriber could not be created.
    Subscriber {
        /// The service name.
        service: String,
        /// iceoryx2's error.
        error: SubscriberCreateError,
    },
    /// A sample could not be loaned.
    Loan(LoanError),
    /// A sample could not be sent.
    Send(SendError),
}

impl fmt::Display for IpcError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadRoot(r) => write!(
                f,
                "iceoryx2: root `{r}`: must be 1 to 64 ASCII letters, digits, `_` or `-`"
            ),
            Self::Name(what, e) => write!(f, "iceoryx2: {what}: {e}"),
            Self::Node(e) => write!(f, "iceoryx2: node: {e:?}"),
            Self::Service { service, error } => write!(f, "iceoryx2: service {service}: {error:?}"),
            Self::Publisher { service, error } => write!(f, "iceoryx2: publisher {service}: {error:?}"),
            Self::Subscriber { service, error } => write!(f, "iceoryx2: subscriber {service}: {error:?}"),
            Self::Loan(e) => write!(f, "iceoryx2: loan: {e:?}"),
            Self::Send(e) => write!(f, "iceoryx2: send: {e:?}"),
        }
    }
}

impl From<NodeCreationFailure> for IpcError {
    fn from(e: NodeCreationFailure) -> Self {
        Self::Node(e)
    }
}

impl From<LoanError> for IpcError {
    fn from(e: LoanError) -> Self {
        Self::Loan(e)
    }
}

impl From<SendError> for IpcError {
    fn from(e: SendError) -> Self {
        Self::Send(e)
    }
}

impl std::error::Error for IpcError {}

fn dbg<E: fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

/// Directory under which every root lives.
pub const ROOT_DIR: &str = "/tmp/iceoryx2/fpr";

/// The iceoryx2 configuration of root `root` (`None`: iceoryx2's defaults). A root is a
/// name (ASCII letters, digits, `_`, `-`): iceoryx2's files then live in
/// `ROOT_DIR/<root>/` and its shared memory in `/dev/shm/<root>_*`, apart from every
/// other root. Give every robot, or every test, its own; [`cleanup`] removes them.
pub fn config(root: Option<&str>) -> Result<Config, IpcError> {
    let mut c = Config::default();
    if let Some(r) = root {
        if r.is_empty() || r.len() > 64 || !r.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-') {
            return Err(IpcError::BadRoot(r.to_owned()));
        }
        let p = Path::new(format!("{ROOT_DIR}/{r}/").as_bytes()).map_err(|x| IpcError::Name("root path", dbg(x)))?;
        c.global.set_root_path(&p);
        c.global.prefix =
            FileName::new(format!("{r}_").as_bytes()).map_err(|x| IpcError::Name("root prefix", dbg(x)))?;
    }
    Ok(c)
}

/// Removes every file of root `root` (its directory and its `/dev/shm` segments): for
/// tests, or after a crash when no process of the root is left.
pub fn cleanup(root: &str) {
    let _ = std::fs::remove_dir_all(format!("{ROOT_DIR}/{root}"));
    let prefix = format!("{root}_");
    if let Ok(d) = std::fs::read_dir("/dev/shm") {
        for f in d.flatten() {
            if f.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(f.path());
            }
        }
    }
}

/// A node named `name` under `config`.
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, IpcError> {
    let n: NodeName = name.try_into().map_err(|x| IpcError::Name("node name", dbg(x)))?;
    NodeBuilder::new()
        .config(config)
        .name(&n)
        // The daemon handles SIGINT/SIGTERM itself (lands first).
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(IpcError::Node)
}

type Ps<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

/// Opens (or creates) the publish-subscribe service `name` for `T`.
pub fn service<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Ps<T>, IpcError> {
    let sn: ServiceName = name.try_into().map_err(|x| IpcError::Name("service name", dbg(x)))?;
    node.service_builder(&sn)
        .publish_subscribe::<T>()
        .max_publishers(8)
        .max_subscribers(8)
        .max_nodes(16)
        .subscriber_max_buffer_size(BUFFER)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|error| IpcError::Service {
            service: name.to_owned(),
            error,
        })
}

/// A publisher on service `name`.
pub fn publisher<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Publisher<ipc::Service, T, ()>, IpcError> {
    service::<T>(node, name)?
        .publisher_builder()
        .max_loaned_samples(4)
        .create()
        .map_err(|error| IpcError::Publisher {
            service: name.to_owned(),
            error,
        })
}

/// A subscriber on service `name`.
pub fn subscriber<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Subscriber<ipc::Service, T, ()>, IpcError> {
    service::<T>(node, name)?
        .subscriber_builder()
        .buffer_size(BUFFER)
        .create()
        .map_err(|error| IpcError::Subscriber {
            service: name.to_owned(),
            error,
        })
}

/// Publishes a copy of `v` (no heap allocation: the sample is loaned from shared memory).
pub fn send<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    p: &Publisher<ipc::Service, T, ()>,
    v: T,
) -> Result<(), IpcError> {
    let s = p.loan_uninit()?;
    s.write_payload(v).send()?;
    Ok(())
}

/// Receives the next sample, if any (errors count as none).
pub fn recv<T: fmt::Debug + ZeroCopySend + Copy + 'static>(s: &Subscriber<ipc::Service, T, ()>) -> Option<T> {
    match s.receive() {
        Ok(Some(x)) => Some(*x.payload()),
        _ => None,
    }
}

/// Receives the next sample with the id of the publisher that sent it
/// (`UniquePublisherId::value`), if any (errors count as none).
pub fn recv_from<T: fmt::Debug + ZeroCopySend + Copy + 'static>(
    s: &Subscriber<ipc::Service, T, ()>,
) -> Option<(T, u128)> {
    match s.receive() {
        Ok(Some(x)) => Some((*x.payload(), x.header().publisher_id().value())),
        _ => None,
    }
}

/// Every port of the daemon.
pub struct DaemonPorts {
    /// The node.
    pub node: Node<ipc::Service>,
    /// `fpr/mocap`.
    pub mocap: Subscriber<ipc::Service, MocapPose, ()>,
    /// `fpr/imu`.
    pub imu: Subscriber<ipc::Service, ImuSample, ()>,
    /// `fpr/mode_request`.
    pub request: Subscriber<ipc::Service, ModeRequest, ()>,
    /// `fpr/setpoint`.
    pub setpoint: Subscriber<ipc::Service, Setpoint, ()>,
    /// `fpr/motor_command`.
    pub command: Publisher<ipc::Service, MotorCommand, ()>,
    /// `fpr/status`.
    pub status: Publisher<ipc::Service, DaemonStatus, ()>,
}

impl DaemonPorts {
    /// Opens every port of the daemon.
    pub fn open(config: &Config) -> Result<Self, IpcError> {
        let node = node(config, DAEMON_NODE)?;
        Ok(Self {
            mocap: subscriber(&node, MOCAP)?,
            imu: subscriber(&node, IMU)?,
            request: subscriber(&node, MODE_REQUEST)?,
            setpoint: subscriber(&node, SETPOINT)?,
            command: publisher(&node, MOTOR_COMMAND)?,
            status: publisher(&node, STATUS)?,
            node,
        })
    }
}

/// Liveness of the sensor drivers from iceoryx2's node monitoring.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverScan {
    /// Driver nodes alive.
    pub alive: usize,
    /// Dead driver nodes found (their stale resources were removed).
    pub dead: usize,
}

/// Lists the nodes under `config`: counts live and dead driver nodes and removes the
/// stale resources of every dead node (iceoryx2 dead-node detection).
pub fn scan_drivers(config: &Config) -> DriverScan {
    let mut s = DriverScan::default();
    let is_driver = |d: &Option<iceoryx2::node::NodeDetails>| {
        d.as_ref()
            .is_some_and(|d| d.name().as_str().starts_with(DRIVER_NODE_PREFIX))
    };
    let _ = Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(v) => s.alive += usize::from(is_driver(v.details())),
            NodeState::Dead(v) => {
                s.dead += usize::from(is_driver(v.details()));
                let _ = v.try_remove_stale_resources();
            }
            _ => {}
        }
        CallbackProgression::Continue
    });
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_cross_shared_memory_and_drivers_are_seen() {
        let root = format!("unit{}", std::process::id());
        cleanup(&root);
        {
            let cfg = config(Some(&root)).unwrap();
            let daemon = node(&cfg, DAEMON_NODE).unwrap();
            let driver = node(&cfg, &format!("{DRIVER_NODE_PREFIX}-test")).unwrap();
            let sub = subscriber::<ImuSample>(&daemon, IMU).unwrap();
            let publ = publisher::<ImuSample>(&driver, IMU).unwrap();
            for k in 1..=3u64 {
                let s = ImuSample {
                    timestamp_ns: k * 1_000_000,
                    seq: k,
                    gyro_rad_s: [0.1 * k as f64, 0.0, -1.0],
                    ..Default::default()
                };
                send(&publ, s).unwrap();
            }
            for k in 1..=3u64 {
                let s = recv(&sub).expect("sample");
                assert_eq!((s.seq, s.timestamp_ns), (k, k * 1_000_000));
                assert_eq!(s.gyro_rad_s, [0.1 * k as f64, 0.0, -1.0]);
            }
            assert!(recv(&sub).is_none());
            assert_eq!(scan_drivers(&cfg), DriverScan { alive: 1, dead: 0 });
            drop(publ);
            drop(driver);
            assert_eq!(
                scan_drivers(&cfg),
                DriverScan { alive: 0, dead: 0 },
                "a clean exit is not a death"
            );
        }
        assert!(std::path::Path::new(&format!("{ROOT_DIR}/{root}")).exists());
        cleanup(&root);
        assert!(!std::path::Path::new(&format!("{ROOT_DIR}/{root}")).exists());
        let left = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .filter(|f| f.file_name().to_string_lossy().starts_with(&format!("{root}_")))
            .count();
        assert_eq!(left, 0);
    }

    #[test]
    fn bad_roots_are_refused() {
        assert_eq!(config(Some("a/b")).err(), Some(IpcError::BadRoot("a/b".into())));
        assert!(config(Some("")).is_err());
        assert!(config(Some("ok_root-1")).is_ok());
    }
}
