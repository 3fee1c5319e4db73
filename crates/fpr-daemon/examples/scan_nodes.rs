//! Lists the iceoryx2 nodes of a root and prints the daemon's latest status:
//! `cargo run -p fpr-daemon --example scan_nodes -- ROOT`.

use fpr_daemon::messages::DaemonStatus;
use fpr_daemon::services;
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::env::args().nth(1).ok_or("usage: scan_nodes ROOT")?;
    let cfg = services::config(Some(&root))?;
    Node::<ipc::Service>::list(&cfg, |s| {
        match &s {
            NodeState::Alive(v) => println!("alive {:?}", v.details().as_ref().map(|d| d.name().to_string())),
            NodeState::Dead(v) => println!("dead {:?}", v.details().as_ref().map(|d| d.name().to_string())),
            NodeState::Inaccessible(id) => println!("inaccessible {id:?}"),
            NodeState::Undefined(id) => println!("undefined {id:?}"),
        }
        CallbackProgression::Continue
    })?;
    let node = services::node(&cfg, "fpr-scan")?;
    let sub = services::subscriber::<DaemonStatus>(&node, services::STATUS)?;
    let t = std::time::Instant::now();
    let mut last = None;
    while t.elapsed() < std::time::Duration::from_millis(200) {
        while let Some(s) = services::recv(&sub) {
            last = Some(s);
        }
    }
    match last {
        Some(s) => println!("{s:#?}"),
        None => println!("no status"),
    }
    Ok(())
}
