//! A live view of a flight in progress (`fpr fly --live`): the log's channels streamed to
//! a Foxglove WebSocket server while the flight runs ([`Live`], the daemon's, see
//! [`fpr_daemon::live`]; [`crate::log::Logger::with_live`] hands it each message it
//! writes, with the flight's simulated time as log time), paced by the caller
//! ([`Pacer`]: the flight shown in real time, or faster).

pub use fpr_daemon::live::{Live, LiveError};
use std::time::{Duration, Instant};

/// Paces a flight to a multiple of real time: [`Pacer::wait`] sleeps until the wall
/// clock has caught up with `simulated / speed` since the pacer's start.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    start: Instant,
    /// Simulated seconds per wall-clock second (> 0).
    pub speed: f64,
}

impl Pacer {
    /// Starting now, at `speed` × real time (`speed` > 0; 1: real time).
    pub fn new(speed: f64) -> Self {
        Self {
            start: Instant::now(),
            speed,
        }
    }

    /// Sleeps until `simulated` s of flight are due on the wall clock.
    pub fn wait(&self, simulated: f64) {
        let due = Duration::from_secs_f64((simulated / self.speed).max(0.0));
        let now = self.start.elapsed();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}
