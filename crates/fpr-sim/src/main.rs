//! The `fpr` command (see [`fpr_sim::cli`]): `fpr fly [ROBOT] [--scenario S] [--out run.mcap] …`,
//! `fpr scenarios`, `fpr robots`. `fpr --help` lists the commands, `fpr fly --help` every
//! option with its default.

fn main() -> std::process::ExitCode {
    std::process::ExitCode::from(fpr_sim::cli::run(std::env::args_os()))
}
