//! `fpr-daemon`: the real-time flight process beside hardware drivers.
//!
//! Placeholder member of the workspace: the iceoryx2 services, the mode
//! machine and the failsafes arrive with their own issue. No control law
//! lives here; it only wires `fpr-core` to shared memory.

pub use fpr_core as core;
