//! `fpr-sitl [--scenario S] [--root R] [--lockstep] …`: the simulator as the hardware
//! driver of `fpr-daemon` (see [`fpr_sim::sitl`]). Prints the tracking errors (T4.6
//! format) on stderr and a JSON report as the last line of stdout.

use std::process::ExitCode;

fn main() -> ExitCode {
    // clap prints the error (or the help) and exits 2 on bad usage (0 for --help).
    let o = <fpr_sim::sitl::SitlOptions as clap::Parser>::parse();
    match fpr_sim::sitl::run(&o) {
        Ok(r) => {
            if !o.quiet {
                eprintln!(
                    "fpr-sitl: {} ticks ({:.1} s simulated in {:.1} s), {} tracking ticks, {} command timeouts",
                    r.ticks, r.simulated, r.wall, r.tracking_ticks, r.timeouts
                );
                eprintln!(
                    "{:<10} {:>5} {:>12} {:>12}",
                    "coordinate", "unit", "mean |e|", "max |e|"
                );
                for (k, name) in fpr_sim::core::two_drone::Q_X.iter().enumerate() {
                    eprintln!("{:<10} {:>5} {:>12.5} {:>12.5}", name, "m", r.mean[k], r.max[k]);
                }
            }
            println!("{}", r.json());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("fpr-sitl: {e}");
            ExitCode::FAILURE
        }
    }
}
