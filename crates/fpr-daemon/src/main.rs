//! `fpr-daemon --robot ROBOT.toml [--config DAEMON.toml] …`: the 1 kHz flight process
//! (see [`fpr_daemon::daemon`]). `fpr-daemon --help` lists every option.

use std::process::ExitCode;

fn main() -> ExitCode {
    // clap prints the error (or the help) and exits 2 on bad usage (0 for --help).
    let o = <fpr_daemon::daemon::Options as clap::Parser>::parse();
    match fpr_daemon::daemon::run(&o) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fpr-daemon: {e}");
            ExitCode::FAILURE
        }
    }
}
