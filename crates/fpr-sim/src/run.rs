//! A whole flight: run a [`Simulation`] to its end, optionally logging to MCAP and
//! showing progress on stderr.

use crate::log::Logger;
use crate::sim::Simulation;
use std::io::{IsTerminal, Seek, Write};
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
/// `progress`: show progress on stderr for flights longer than 5 s.
pub fn fly<W: Write + Seek>(
    sim: &mut Simulation,
    log: Option<W>,
    progress: bool,
) -> Result<Flight, Box<dyn std::error::Error>> {
    let start = Instant::now();
    let mut logger = match log {
        Some(w) => Some(Logger::new(w, sim)?),
        None => None,
    };
    let every = sim.scenario.log_every as u64;
    let total = sim.ticks();
    let show = progress && sim.duration > 5.0;
    let tty = std::io::stderr().is_terminal();
    let mut last_pct = u64::MAX;
    let mut healthy = true;
    while !sim.done() {
        sim.step();
        if let Some(l) = logger.as_mut()
            && (sim.tick.is_multiple_of(every) || sim.done())
        {
            l.record(sim)?;
        }
        if sim.tick.is_multiple_of(1000) {
            if !sim.healthy() {
                healthy = false;
                break;
            }
            if show {
                let pct = sim.tick * 100 / total.max(1);
                let step = if tty { 1 } else { 10 };
                if pct / step != last_pct / step || last_pct == u64::MAX {
                    last_pct = pct;
                    let bar = "#".repeat((pct / 4) as usize) + &".".repeat(25 - (pct / 4) as usize);
                    let el = start.elapsed().as_secs_f64();
                    let msg = format!(
                        "[{bar}] {pct:3}%  t = {:6.1} / {:.1} s  ({:.0}x real time)",
                        sim.time(),
                        sim.duration,
                        sim.time() / el.max(1e-9)
                    );
                    if tty {
                        eprint!("\r{msg}");
                    } else {
                        eprintln!("{msg}");
                    }
                }
            }
        }
    }
    if show && tty {
        eprintln!();
    }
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
