//! Lists the iceoryx2 nodes of a root: `cargo run -p fpr-daemon --example scan_nodes -- ROOT`.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = std::env::args().nth(1).ok_or("usage: scan_nodes ROOT")?;
    let cfg = fpr_daemon::services::config(Some(&root))?;
    Node::<ipc::Service>::list(&cfg, |s| {
        match &s {
            NodeState::Alive(v) => println!("alive {:?}", v.details().as_ref().map(|d| d.name().to_string())),
            NodeState::Dead(v) => println!("dead {:?}", v.details().as_ref().map(|d| d.name().to_string())),
            NodeState::Inaccessible(id) => println!("inaccessible {id:?}"),
            NodeState::Undefined(id) => println!("undefined {id:?}"),
        }
        CallbackProgression::Continue
    })?;
    println!("{:?}", fpr_daemon::services::scan_drivers(&cfg));
    Ok(())
}
