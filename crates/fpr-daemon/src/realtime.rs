//! Real-time set-up of a control thread on Linux: `SCHED_FIFO` priority, CPU
//! affinity, locked memory and a 1 ns timer slack — what a flight computer does so that
//! a 1 kHz loop keeps its deadlines while other programs load the machine.
//!
//! Every call applies to the *calling thread* (Linux scheduling attributes are per
//! thread): threads spawned before keep normal priority (the daemon's log and monitor
//! threads), threads spawned after inherit the settings.
//!
//! What each setting buys, measured on this 2-core machine (see the README's latency
//! figures): the timer slack of a normal thread is 50 µs, i.e. every sleep may end up
//! to 50 µs late; `SCHED_FIFO` makes the loop preempt every normal process at once
//! instead of waiting for its time slice (milliseconds on a loaded machine); the
//! affinity keeps the daemon and a driver that busy-polls off each other's core.

#![allow(unsafe_code)]

use std::fmt;

/// What to apply ([`apply`]); also the command-line options `--fifo N`, `--cpu N`,
/// `--lock-memory` shared by the daemon and the drivers (`#[command(flatten)]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::Args)]
pub struct RealtimeOptions {
    /// Run the control thread with SCHED_FIFO at this priority, 1–99 (needs root or
    /// CAP_SYS_NICE). [default: the normal scheduler]
    #[arg(long = "fifo", value_name = "PRIORITY", value_parser = clap::value_parser!(u8).range(1..=99))]
    pub fifo_priority: Option<u8>,
    /// Pin the control thread to this CPU. [default: any CPU]
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE): no page fault in the loop (needs root or
    /// CAP_IPC_LOCK).
    #[arg(long)]
    pub lock_memory: bool,
}

/// Why a real-time setting could not be applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RealtimeError {
    /// The priority is outside 1–99.
    Priority {
        /// The requested priority.
        value: u8,
    },
    /// The CPU index is not below the number of CPUs of the affinity mask (1024).
    Cpu {
        /// The requested CPU.
        value: usize,
    },
    /// A system call failed.
    Os {
        /// The call, e.g. `sched_setscheduler(SCHED_FIFO, 50)`.
        call: String,
        /// `errno`.
        errno: i32,
    },
}

impl fmt::Display for RealtimeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Priority { value } => write!(f, "SCHED_FIFO priority {value}: expected 1 to 99"),
            Self::Cpu { value } => write!(f, "cpu {value}: expected a CPU index below 1024"),
            Self::Os { call, errno } => {
                let hint = if *errno == libc::EPERM {
                    " (permission denied: needs root or CAP_SYS_NICE / CAP_IPC_LOCK)"
                } else {
                    ""
                };
                write!(f, "{call} failed: {}{hint}", std::io::Error::from_raw_os_error(*errno))
            }
        }
    }
}

impl std::error::Error for RealtimeError {}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// Sets the calling thread's timer slack to 1 ns (the default 50 µs lets every sleep end
/// up to 50 µs late). Always applied by the daemon and the SITL driver.
pub fn set_timer_slack_ns(ns: u64) -> Result<(), RealtimeError> {
    // SAFETY: prctl(PR_SET_TIMERSLACK, value) reads only its integer arguments.
    let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if r != 0 {
        return Err(RealtimeError::Os {
            call: format!("prctl(PR_SET_TIMERSLACK, {ns})"),
            errno: errno(),
        });
    }
    Ok(())
}

/// The calling thread's scheduling policy and priority, e.g. `(libc::SCHED_FIFO, 50)`.
pub fn current_policy() -> (i32, i32) {
    let mut p = libc::sched_param { sched_priority: 0 };
    // SAFETY: the pointer is to a live, writable sched_param; pid 0 = the calling thread.
    let pol = unsafe { libc::sched_getscheduler(0) };
    // SAFETY: as above.
    let _ = unsafe { libc::sched_getparam(0, &mut p) };
    (pol, p.sched_priority)
}

/// The CPUs the calling thread may run on.
pub fn current_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain data (all-zero is the empty set); the pointer and size
    // describe it exactly.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Applies the options to the calling thread (and to the threads it spawns later);
/// always sets a 1 ns timer slack.
pub fn apply(o: &RealtimeOptions) -> Result<(), RealtimeError> {
    set_timer_slack_ns(1)?;
    if let Some(cpu) = o.cpu {
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(RealtimeError::Cpu { value: cpu });
        }
        // SAFETY: as in `current_cpus`; `cpu` is below CPU_SETSIZE (checked).
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            return Err(RealtimeError::Os {
                call: format!("sched_setaffinity(cpu {cpu})"),
                errno: errno(),
            });
        }
    }
    if o.lock_memory {
        // SAFETY: mlockall takes flags only.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r != 0 {
            return Err(RealtimeError::Os {
                call: "mlockall(MCL_CURRENT | MCL_FUTURE)".into(),
                errno: errno(),
            });
        }
    }
    if let Some(prio) = o.fifo_priority {
        if !(1..=99).contains(&prio) {
            return Err(RealtimeError::Priority { value: prio });
        }
        let p = libc::sched_param {
            sched_priority: i32::from(prio),
        };
        // SAFETY: the pointer is to a live sched_param; pid 0 = the calling thread.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) };
        if r != 0 {
            return Err(RealtimeError::Os {
                call: format!("sched_setscheduler(SCHED_FIFO, {prio})"),
                errno: errno(),
            });
        }
    }
    Ok(())
}

/// Sleeps until `deadline_ns` of `CLOCK_MONOTONIC` (absolute: no drift from the time
/// spent computing the duration); returns at once if it passed.
pub fn sleep_until_abs(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: the timespec is live; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::monotonic_ns;

    #[test]
    fn timer_slack_and_absolute_sleep() {
        // In a thread of its own: the settings are per thread.
        std::thread::spawn(|| {
            set_timer_slack_ns(1).unwrap();
            // SAFETY: PR_GET_TIMERSLACK takes no pointer.
            let slack = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
            assert_eq!(slack, 1);
            let t = monotonic_ns() + 3_000_000;
            sleep_until_abs(t);
            assert!(monotonic_ns() >= t);
            // A passed deadline returns at once.
            let a = monotonic_ns();
            sleep_until_abs(a - 1_000_000);
            assert!(monotonic_ns() - a < 1_000_000);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn affinity_and_refusals() {
        std::thread::spawn(|| {
            let cpus = current_cpus();
            assert!(!cpus.is_empty());
            let c = *cpus.last().unwrap();
            apply(&RealtimeOptions {
                cpu: Some(c),
                ..Default::default()
            })
            .unwrap();
            assert_eq!(current_cpus(), vec![c]);
            assert_eq!(
                apply(&RealtimeOptions {
                    fifo_priority: Some(0),
                    ..Default::default()
                }),
                Err(RealtimeError::Priority { value: 0 })
            );
            assert_eq!(
                apply(&RealtimeOptions {
                    cpu: Some(5000),
                    ..Default::default()
                }),
                Err(RealtimeError::Cpu { value: 5000 })
            );
            // A CPU the machine does not have: the kernel refuses (EINVAL), named.
            let e = apply(&RealtimeOptions {
                cpu: Some(1023),
                ..Default::default()
            })
            .unwrap_err();
            assert!(e.to_string().contains("sched_setaffinity(cpu 1023)"), "{e}");
        })
        .join()
        .unwrap();
    }

    /// CI runs as root (`CI=true`): there, a refused real-time setting is a failure, not
    /// a pass; elsewhere the refusal (EPERM) is printed loudly and must be EPERM.
    fn permitted_or_loud(what: &str, r: Result<(), RealtimeError>) -> bool {
        match r {
            Ok(()) => true,
            Err(RealtimeError::Os { errno, .. }) if errno == libc::EPERM || errno == libc::ENOMEM => {
                assert_ne!(
                    std::env::var("CI").as_deref(),
                    Ok("true"),
                    "CI=true: {what} was refused (errno {errno}); CI runs as root and must apply it"
                );
                eprintln!("!!!!!!!! {what} NOT CHECKED: refused with errno {errno} (not root?) !!!!!!!!");
                false
            }
            Err(e) => panic!("{what}: {e}"),
        }
    }

    #[test]
    fn fifo_when_permitted() {
        std::thread::spawn(|| {
            let r = apply(&RealtimeOptions {
                fifo_priority: Some(10),
                ..Default::default()
            });
            if permitted_or_loud("SCHED_FIFO", r) {
                assert_eq!(current_policy(), (libc::SCHED_FIFO, 10));
            }
        })
        .join()
        .unwrap();
    }

    /// `--lock-memory` locks the process's pages: `VmLck` in `/proc/self/status` goes from
    /// (about) nothing to at least the resident heap touched here. Removing the mlockall
    /// call from [`apply`] fails. The pages are unlocked again at the end.
    #[test]
    fn lock_memory_locks_the_pages() {
        let locked_kb = || -> u64 {
            let s = std::fs::read_to_string("/proc/self/status").unwrap();
            let l = s
                .lines()
                .find(|l| l.starts_with("VmLck:"))
                .expect("VmLck in /proc/self/status");
            l.split_whitespace().nth(1).unwrap().parse().unwrap()
        };
        let before = locked_kb();
        let r = apply(&RealtimeOptions {
            lock_memory: true,
            ..Default::default()
        });
        if permitted_or_loud("mlockall", r) {
            // MCL_FUTURE: a buffer allocated and touched now is locked too.
            let buf = vec![1u8; 8 << 20];
            std::hint::black_box(&buf);
            let after = locked_kb();
            // SAFETY: munlockall takes no argument; it undoes the test's mlockall.
            unsafe { libc::munlockall() };
            assert!(
                after >= before + 8 * 1024,
                "VmLck {before} kB before, {after} kB after mlockall and an 8 MiB buffer"
            );
        }
    }

    #[test]
    fn parses_options() {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            rt: RealtimeOptions,
        }
        use clap::Parser;
        let o = Cli::try_parse_from(["x", "--cpu", "3", "--fifo", "80", "--lock-memory"])
            .unwrap()
            .rt;
        assert_eq!(
            o,
            RealtimeOptions {
                fifo_priority: Some(80),
                cpu: Some(3),
                lock_memory: true
            }
        );
        assert_eq!(Cli::try_parse_from(["x"]).unwrap().rt, RealtimeOptions::default());
        for bad in ["0", "100", "high"] {
            let e = Cli::try_parse_from(["x", "--fifo", bad]).err().unwrap().to_string();
            assert!(e.contains("--fifo") && e.contains(bad), "{e}");
        }
    }
}
