//! The live view (`fpr fly --live`, `fpr_sim::live`): a Foxglove WebSocket client, written
//! here from the protocol (`foxglove.sdk.v1`: JSON `serverInfo` / `advertise` /
//! `subscribe`, binary message data `0x01 | subscription u32 | log time u64 | payload`,
//! little-endian), connects to a flight in progress, subscribes to `/tf`, `/scene` and
//! `/truth`, and decodes what it receives. Judged against the plant (its body poses and
//! rotor frames at the message's log time, recorded by the test as the flight runs) and
//! against the flight's own MCAP file (the same bytes on the same topics).

#![cfg(feature = "live")]

use foxglove::Decode;
use foxglove::messages::{FrameTransforms, SceneUpdate};
use fpr_sim::live::{Live, Pacer};
use fpr_sim::log::Logger;
use fpr_sim::scenario::Scenario;
use fpr_sim::sim::Simulation;
use nalgebra::Isometry3;
use std::collections::{BTreeMap, HashMap};
use std::net::TcpStream;
use std::time::Instant;
use tungstenite::client::IntoClientRequest;
use tungstenite::stream::MaybeTlsStream;
use tungstenite::{Message, WebSocket};

type Client = WebSocket<MaybeTlsStream<TcpStream>>;

/// The plant at a log time: each built body's name and pose, each drone's rotor frame.
type PlantAt = (Vec<(String, Isometry3<f64>)>, Vec<Isometry3<f64>>);

fn connect(port: u16) -> Client {
    let mut req = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (ws, resp) = tungstenite::connect(req).expect("connect to the live server");
    assert_eq!(
        resp.headers()
            .get("Sec-WebSocket-Protocol")
            .map(|v| v.to_str().unwrap()),
        Some("foxglove.sdk.v1"),
        "the server speaks the Foxglove protocol"
    );
    ws
}

/// Reads JSON messages until the channels `topics` have been advertised; their ids.
fn advertised(ws: &mut Client, topics: &[&str]) -> (serde_json::Value, HashMap<String, u64>) {
    let mut info = serde_json::Value::Null;
    let mut ids = HashMap::new();
    while !topics.iter().all(|t| ids.contains_key(*t)) {
        let Message::Text(t) = ws.read().unwrap() else {
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&t).unwrap();
        match v["op"].as_str() {
            Some("serverInfo") => info = v,
            Some("advertise") => {
                for c in v["channels"].as_array().unwrap() {
                    ids.insert(c["topic"].as_str().unwrap().to_owned(), c["id"].as_u64().unwrap());
                }
            }
            _ => {}
        }
    }
    (info, ids)
}

struct Received {
    /// (subscription id, log time ns, payload).
    data: Vec<(u32, u64, Vec<u8>)>,
    /// Time messages (the server's clock), ns.
    times: Vec<u64>,
}

fn receive_until_closed(mut ws: Client) -> Received {
    let mut r = Received {
        data: Vec::new(),
        times: Vec::new(),
    };
    loop {
        match ws.read() {
            Ok(Message::Binary(b)) => match b[0] {
                0x01 => r.data.push((
                    u32::from_le_bytes(b[1..5].try_into().unwrap()),
                    u64::from_le_bytes(b[5..13].try_into().unwrap()),
                    b[13..].to_vec(),
                )),
                0x02 => r.times.push(u64::from_le_bytes(b[1..9].try_into().unwrap())),
                _ => {}
            },
            Ok(_) => {}
            Err(_) => return r,
        }
    }
}

/// A 2 s flight of the three-drone robot streamed at real time: every `/tf` and `/scene`
/// message the client receives is the plant at its log time (body poses bit for bit,
/// one thrust arrow per drone at its rotor frame), the client receives every message the
/// file has from its first one on (no drop at this rate), and the bytes are the file's.
#[test]
fn a_client_sees_the_flight_in_progress_as_the_plant_flies_it() {
    let mut sc = Scenario::load("three_drones_thesis").unwrap();
    sc.duration = Some(2.0);
    let mut sim = Simulation::new(sc).unwrap();
    let live = Live::start("127.0.0.1", 0, 100_000).expect("the live server");
    let port = live.port();
    assert_ne!(port, 0);
    let mut ws = connect(port);
    let topics = ["/tf", "/scene", "/truth"];
    // The logger advertises its channels when it is created.
    let path = std::env::temp_dir().join(format!("fpr_live_test_{}.mcap", std::process::id()));
    let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut logger = Logger::with_live(f, &sim, live).unwrap();
    let (info, ids) = advertised(&mut ws, &topics);
    assert_eq!(info["name"], "fpr");
    assert!(
        info["capabilities"].as_array().unwrap().iter().any(|c| c == "time"),
        "{info}"
    );
    let subs: Vec<serde_json::Value> = topics
        .iter()
        .enumerate()
        .map(|(k, t)| serde_json::json!({"id": k as u32 + 1, "channelId": ids[*t]}))
        .collect();
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": subs}).to_string(),
    ))
    .unwrap();
    // The server takes the subscription asynchronously: the flight starts at once and
    // the client must see it from (nearly) its start; judged below from the first
    // message received.
    let client = std::thread::spawn(move || receive_until_closed(ws));
    let pacer = Pacer::new(1.0);
    let t0 = Instant::now();
    let mut plant: BTreeMap<u64, PlantAt> = BTreeMap::new();
    let every = sim.scenario.log_every as u64;
    while !sim.done() {
        sim.step();
        if sim.tick.is_multiple_of(every) || sim.done() {
            logger.record(&sim).unwrap();
            let ns = (sim.time() * 1e9).round() as u64;
            let bodies = (0..sim.model.bodies.len())
                .filter_map(|k| sim.plant.body_pose(k).map(|p| (sim.model.bodies[k].name.clone(), p)))
                .collect();
            let rotors = (0..sim.model.n_drones()).map(|i| sim.plant.rotor_frame(i)).collect();
            plant.insert(ns, (bodies, rotors));
            pacer.wait(sim.time());
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    assert!(wall > 1.9, "paced to real time: 2 s took {wall:.2} s");
    // Finishing the file stops the server (after its queue): the client's loop ends.
    logger.finish().unwrap();
    let got = client.join().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let mut file: HashMap<(String, u64), Vec<u8>> = HashMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        file.insert((m.channel.topic.clone(), m.log_time), m.data.to_vec());
    }
    assert!(!got.times.is_empty(), "the server broadcast the flight's time");
    assert!(got.times.windows(2).all(|w| w[0] <= w[1]), "time runs forward");
    let by_sub = |s: u32| got.data.iter().filter(move |(k, _, _)| *k == s);
    let (mut tf_checked, mut scene_checked) = (0, 0);
    for (_, t, payload) in by_sub(1) {
        let msg = FrameTransforms::decode(&payload[..]).expect("/tf decodes as foxglove.FrameTransforms");
        let (bodies, rotors) = plant.get(t).unwrap_or_else(|| panic!("/tf at {t} ns: no record then"));
        for (name, p) in bodies {
            let f = msg
                .transforms
                .iter()
                .find(|f| f.child_frame_id == *name)
                .unwrap_or_else(|| panic!("/tf at {t}: no frame {name}"));
            let tr = f.translation.as_ref().unwrap();
            let q = f.rotation.as_ref().unwrap();
            assert_eq!(
                [tr.x, tr.y, tr.z],
                [p.translation.x, p.translation.y, p.translation.z],
                "{name} at {t}"
            );
            assert_eq!(
                [q.x, q.y, q.z, q.w],
                [p.rotation.i, p.rotation.j, p.rotation.k, p.rotation.w]
            );
        }
        assert_eq!(msg.transforms.len(), bodies.len() + rotors.len());
        assert_eq!(&file[&("/tf".to_owned(), *t)], payload, "/tf at {t}: the file's bytes");
        tf_checked += 1;
    }
    for (_, t, payload) in by_sub(2) {
        let msg = SceneUpdate::decode(&payload[..]).expect("/scene decodes as foxglove.SceneUpdate");
        let (_, rotors) = &plant[t];
        let robot = msg.entities.iter().find(|e| e.id == "robot").expect("entity robot");
        assert_eq!(robot.arrows.len(), rotors.len(), "one thrust arrow per drone");
        for (a, r) in robot.arrows.iter().zip(rotors) {
            let p = a.pose.as_ref().unwrap().position.as_ref().unwrap();
            let o = r.translation.vector;
            assert!(
                (p.x - o.x).abs() < 1e-12 && (p.y - o.y).abs() < 1e-12 && (p.z - o.z).abs() < 1e-12,
                "arrow at {p:?}, rotor frame at {o:?}"
            );
        }
        assert_eq!(
            &file[&("/scene".to_owned(), *t)],
            payload,
            "/scene at {t}: the file's bytes"
        );
        scene_checked += 1;
    }
    let truth = by_sub(3).count();
    eprintln!(
        "live: {} /tf, {} /scene, {} /truth messages received of {} records (wall {wall:.2} s); {} time messages",
        tf_checked,
        scene_checked,
        truth,
        plant.len(),
        got.times.len()
    );
    // From its first message on, the client got every record (no drop at this rate), and
    // the first came early in the flight.
    let first = by_sub(1).map(|(_, t, _)| *t).min().expect("no /tf received");
    let expected = plant.range(first..).count();
    assert!(first < 500_000_000, "the first /tf came at {first} ns of flight");
    assert_eq!(tf_checked, expected);
    assert_eq!(
        scene_checked,
        plant.range(by_sub(2).map(|(_, t, _)| *t).min().unwrap()..).count()
    );
    assert!(truth >= expected, "{truth} /truth for {expected} /tf");
}

/// `fpr fly --live 0 --wait --speed 0` as a user runs it: the command prints the
/// server's address, waits for a client to subscribe, then flies (unpaced: 0.2 s); the client subscribed to `/tf`
/// receives one message per log record of the 1 s flight (100 at the scenario's
/// `[log] every = 10`), then the command exits 0 with its error table.
#[test]
fn fpr_fly_live_streams_the_flight_to_a_client() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let dir = std::env::temp_dir().join(format!("fpr_live_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_fpr"))
        .args(["fly", "--scenario", "three_drones_thesis", "--duration", "1", "--quiet"])
        .args(["--live", "0", "--wait", "--speed", "0"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut port = None;
    let mut line = String::new();
    while port.is_none() {
        line.clear();
        assert!(err.read_line(&mut line).unwrap() > 0, "fpr exited before serving");
        if let Some(rest) = line.split("ws://127.0.0.1:").nth(1) {
            port = rest
                .split(|c: char| !c.is_ascii_digit())
                .next()
                .and_then(|p| p.parse::<u16>().ok());
        }
    }
    let mut ws = connect(port.unwrap());
    let (_, ids) = advertised(&mut ws, &["/tf"]);
    ws.send(Message::text(
        serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": ids["/tf"]}]}).to_string(),
    ))
    .unwrap();
    let got = receive_until_closed(ws);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("tracking errors of the plant's true state"), "{stdout}");
    let tf: Vec<u64> = got.data.iter().filter(|d| d.0 == 7).map(|d| d.1).collect();
    // The flight waited for the subscription: every record, from the first.
    let first = *tf.first().expect("no /tf received");
    assert_eq!(first, 10_000_000, "the first record (tick 10)");
    let expected = 100;
    eprintln!(
        "fpr fly --live: {} /tf messages from {first} ns ({expected} records from then)",
        tf.len()
    );
    assert_eq!(tf.len(), expected);
    assert!(tf.windows(2).all(|w| w[1] == w[0] + 10_000_000));
    assert!(dir.join("three_drones_thesis.mcap").exists(), "the log is written too");
    let _ = std::fs::remove_dir_all(&dir);
}
