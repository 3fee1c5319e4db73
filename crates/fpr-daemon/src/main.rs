//! `fpr-daemon --robot ROBOT.toml [--config DAEMON.toml] …`: the 1 kHz flight process
//! (see [`fpr_daemon::daemon`]).

use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let o = match fpr_daemon::daemon::Options::parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    match fpr_daemon::daemon::run(&o) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fpr-daemon: {e}");
            ExitCode::FAILURE
        }
    }
}
