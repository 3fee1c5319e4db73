//! A whole flight: run a [`Simulation`] to its end, optionally logging to MCAP (and
//! streaming the log live to Foxglove, [`fly_live`]) and showing progress on stderr.

use crate::log::Logger;
use crate::sim::Simulation;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::{Seek, Write};
use std::time::Instant;

/// Outcome of a flight.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    /// Simulated time, s.
    pub simulated: f64,
    /// Wall-clock time, s.
    pub wall: f64,
    /// Whether the state stayed finite and near the origin.
    pub healthy: bool,
    /// MCAP messages written.
    pub messages: u64,
}

impl Flight {
    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        self.simulated / self.wall.max(1e-12)
    }
}

/// Runs `sim` to the end of its scenario. `log`: an MCAP sink (`None`: no log).
/// `progress`: a progress bar on stderr (when it is a terminal) for flights longer than 5 s.
pub fn fly<W: Write + Seek>(
    sim: &mut Simulation,
    log: Option<W>,
    progress: bool,
) -> Result<Flight, Box<dyn std::error::Error>> {
    let logger = match log {
        Some(w) => Some(Logger::new(w, sim)?),
        None => None,
    };
    fly_logged(sim, logger, progress, None)
}

/// [`fly`] with every message of the log also streamed to the Foxglove WebSocket server
/// `live` while the flight runs ([`crate::live`]), paced to `speed` × real time (`None`:
/// as fast as it computes). `wait`: once the channels are advertised, wait for a client
/// to subscribe to one (then 0.2 s for its other subscriptions) before flying. The
/// server stops when the flight ends, after the queued messages are sent.
#[cfg(feature = "live")]
pub fn fly_live<W: Write + Seek>(
    sim: &mut Simulation,
    log: W,
    live: crate::live::Live,
    speed: Option<f64>,
    wait: bool,
    progress: bool,
) -> Result<Flight, Box<dyn std::error::Error>> {
    let logger = Logger::with_live(log, sim, live)?;
    if wait && let Some(l) = logger.live() {
        while l.subscriptions() == 0 {
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let pacer = speed.map(crate::live::Pacer::new);
    fly_logged(sim, Some(logger), progress, pacer)
}

#[cfg(not(feature = "live"))]
type Pacer = ();
#[cfg(feature = "live")]
type Pacer = crate::live::Pacer;

fn fly_logged<W: Write + Seek>(
    sim: &mut Simulation,
    mut logger: Option<Logger<W>>,
    progress: bool,
    pacer: Option<Pacer>,
) -> Result<Flight, Box<dyn std::error::Error>> {
    #[cfg(not(feature = "live"))]
    let _ = pacer;
    let start = Instant::now();
    let every = sim.scenario.log_every as u64;
    let total = sim.ticks();
    // indicatif draws on stderr when it is a terminal and stays silent otherwise.
    let bar = if progress && sim.duration > 5.0 {
        let b = ProgressBar::new(total);
        b.set_style(
            ProgressStyle::with_template("[{bar:25}] {percent:>3}%  t = {msg}, eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("#>."),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let mut healthy = true;
    while !sim.done() {
        sim.step();
        if let Some(l) = logger.as_mut() {
            l.record_sensors(sim)?;
            if sim.tick.is_multiple_of(every) || sim.done() {
                l.record(sim)?;
                #[cfg(feature = "live")]
                if let Some(p) = &pacer {
                    p.wait(sim.time());
                }
            }
        }
        if sim.tick.is_multiple_of(1000) {
            if !sim.healthy() {
                healthy = false;
                break;
            }
            bar.set_position(sim.tick);
            bar.set_message(format!(
                "{:6.1} / {:.1} s ({:.0}x real time)",
                sim.time(),
                sim.duration,
                sim.time() / start.elapsed().as_secs_f64().max(1e-9)
            ));
        }
    }
    bar.finish_and_clear();
    let messages = logger.as_ref().map_or(0, |l| l.messages);
    if let Some(l) = logger {
        l.finish()?;
    }
    Ok(Flight {
        simulated: sim.time(),
        wall: start.elapsed().as_secs_f64(),
        healthy: healthy && sim.healthy(),
        messages,
    })
}
