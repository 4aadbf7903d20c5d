//! Watching a run live (`cosim run --live`) and a finished log (`cosim serve`) with a real
//! Foxglove WebSocket client on the loopback interface (tests/python/live_client.py): the
//! channels and schemas it is offered are the log's, and the messages it receives are the
//! log's messages, byte for byte, none missing in the span it was subscribed.

mod common;

use base64::Engine;
use common::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

const TOPICS: [&str; 2] = ["/fluid/particles", "/membrane/state"];

/// Start `cosim ARGS` and read its stderr up to the line that gives the server's address;
/// the rest of stderr is collected by a thread and returned by the handle.
fn spawn_serving(args: &[&str]) -> (Child, String, std::thread::JoinHandle<String>) {
    let mut child = cosim().args(args).stderr(Stdio::piped()).spawn().expect("cosim starts");
    let mut lines = BufReader::new(child.stderr.take().expect("stderr piped")).lines();
    let mut seen = String::new();
    let url = loop {
        let line = lines.next().unwrap_or_else(|| panic!("cosim {args:?} ended before serving: {seen}"));
        let line = line.expect("stderr is text");
        seen += &line;
        if let Some(at) = line.find("ws://") {
            let url: String = line[at..].chars().take_while(|c| !c.is_whitespace() && *c != ')').collect();
            break url;
        }
    };
    let rest = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>().join("\n"));
    (child, url, rest)
}

/// The client's report, after the server closed the connection.
fn client(url: &str, play: bool) -> Value {
    let script = repo_root().join("tests/python/live_client.py");
    let mut c = python();
    c.arg(&script).arg(url).arg(TOPICS.join(","));
    if play {
        c.arg("--play");
    }
    let out = c.output().expect("python runs");
    assert!(out.status.success(), "live client: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("the client's JSON report")
}

fn wait_ok(mut child: Child, rest: std::thread::JoinHandle<String>, what: &str) -> String {
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("cosim's status") {
            break status;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("{what}: still running after 120 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = rest.join().expect("stderr reader");
    assert!(status.success(), "{what}: {status}: {stderr}");
    stderr
}

/// Per topic: (schema name, schema encoding, schema data, message encoding) of the log.
fn log_channels(path: &Path) -> BTreeMap<String, (String, String, Vec<u8>, String)> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("MCAP") {
        let c = m.expect("message").channel;
        let s = c.schema.as_ref().expect("every channel has a schema");
        out.entry(c.topic.clone())
            .or_insert((s.name.clone(), s.encoding.clone(), s.data.to_vec(), c.message_encoding.clone()));
    }
    out
}

/// The client saw the log's channels, with the log's schemas, over the foxglove protocol.
fn assert_offered_as_logged(report: &Value, log: &Path) {
    assert_eq!(report["subprotocol"], "foxglove.sdk.v1");
    let logged = log_channels(log);
    let offered = report["channels"].as_object().expect("channels");
    let topics: Vec<&String> = offered.keys().collect();
    assert_eq!(topics, logged.keys().collect::<Vec<_>>(), "the channels offered are the log's");
    let b64 = base64::engine::general_purpose::STANDARD;
    for (topic, (name, schema_encoding, data, encoding)) in &logged {
        let ch = &offered[topic];
        assert_eq!(ch["schemaName"], name.as_str(), "{topic}");
        assert_eq!(ch["schemaEncoding"], schema_encoding.as_str(), "{topic}");
        assert_eq!(ch["encoding"], encoding.as_str(), "{topic}");
        let schema = b64.decode(ch["schema"].as_str().expect("schema")).expect("base64");
        assert_eq!(&schema, data, "{topic}: the schema offered is the log's");
    }
}

/// The messages the client got on `topic`: (log time, bytes).
fn received(report: &Value, topic: &str) -> Vec<(u64, Vec<u8>)> {
    let b64 = base64::engine::general_purpose::STANDARD;
    report["messages"][topic]
        .as_array()
        .expect("messages")
        .iter()
        .map(|m| (m[0].as_u64().expect("log time"), b64.decode(m[1].as_str().expect("data")).expect("base64")))
        .collect()
}

/// The log's messages on `topic`: (log time, bytes).
fn logged(log: &Path, topic: &str) -> Vec<(u64, Vec<u8>)> {
    messages(log).into_iter().filter(|m| m.0 == topic).map(|m| (m.1, m.2)).collect()
}

/// What the client got on `topic` is the log's messages from the first it got to the log's
/// last one, in order, byte for byte, none missing; returns how many of the log's it got.
fn assert_same_span(report: &Value, log: &Path, topic: &str) -> (usize, usize) {
    let got = received(report, topic);
    let logged = logged(log, topic);
    assert!(!got.is_empty(), "{topic}: nothing received");
    let first = logged
        .iter()
        .position(|m| *m == got[0])
        .unwrap_or_else(|| panic!("{topic}: the first message received (t = {} ns) is not in the log", got[0].0));
    assert_eq!(
        got.len(),
        logged.len() - first,
        "{topic}: {} received from t = {} ns on, the log has {}",
        got.len(),
        got[0].0,
        logged.len() - first
    );
    for (i, (g, l)) in got.iter().zip(&logged[first..]).enumerate() {
        assert!(g == l, "{topic}: message {i} received differs from the log's (t = {} against {} ns)", g.0, l.0);
    }
    (got.len(), logged.len())
}

#[test]
fn a_live_run_serves_its_log_s_channels_and_messages_to_a_foxglove_client() {
    let out = out_file("live-run");
    // Paced at a fifth of real time (3 s of wall), so the client connects early in the run.
    let (child, url, rest) = spawn_serving(&[
        "run", "glass", "--quiet", "--out", out.to_str().unwrap(), "--set", "time.t_end=0.6",
        "--live", "127.0.0.1:0", "--realtime", "0.2",
    ]);
    let report = client(&url, false);
    wait_ok(child, rest, "cosim run --live");
    assert_offered_as_logged(&report, &out);
    assert_eq!(report["server"]["capabilities"], serde_json::json!(["time"]));
    for topic in TOPICS {
        let (got, of) = assert_same_span(&report, &out, topic);
        assert!(got * 2 >= of, "{topic}: only {got} of {of} messages received");
    }
    // The clock is simulation time: it rises to the run's end and no further.
    let times: Vec<u64> = report["times"].as_array().unwrap().iter().map(|t| t.as_u64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "the server's clock went back");
    assert_eq!(times.last().copied(), Some(600_000_000));
}

#[test]
fn serve_plays_a_finished_log_from_the_start_on_a_viewer_s_play() {
    let log = out_file("live-serve");
    run_ok(&run_args("glass", &log, &["time.t_end=0.2"]));
    let (child, url, rest) = spawn_serving(&["serve", log.to_str().unwrap(), "127.0.0.1:0", "--speed", "0.5", "--once"]);
    let report = client(&url, true);
    let stderr = wait_ok(child, rest, "cosim serve --once");
    assert_offered_as_logged(&report, &log);
    let capabilities = &report["server"]["capabilities"];
    assert_eq!(*capabilities, serde_json::json!(["time", "playbackControl"]));
    assert_eq!(report["server"]["dataEndTime"], serde_json::json!({"sec": 0, "nsec": 200_000_000}));
    // Every message of both channels from the log's start, after what the first
    // subscription started playing before the seek to the start (a prefix of the log).
    for topic in TOPICS {
        let got = received(&report, topic);
        let logged = logged(&log, topic);
        assert!(got.len() >= logged.len(), "{topic}: {} received of {}", got.len(), logged.len());
        let before_seek = got.len() - logged.len();
        assert!(got[before_seek..] == logged[..], "{topic}: the messages after the seek are not the log's");
        assert!(got[..before_seek] == logged[..before_seek], "{topic}: before the seek: not the log's start");
    }
    // The answer to the play request, then the end.
    let states = report["states"].as_array().unwrap();
    assert_eq!(states.first(), Some(&serde_json::json!([0, 0])), "{states:?}");
    assert_eq!(states.last(), Some(&serde_json::json!([3, 200_000_000])), "{states:?}");
    assert!(stderr.contains("served"), "{stderr}");
}

#[test]
fn serve_stops_at_ctrl_c_and_a_run_without_live_opens_no_socket() {
    let log = out_file("live-quiet");
    let mut run = cosim()
        .args(run_args("glass", &log, &["time.t_end=0.3"]))
        .spawn()
        .expect("cosim starts");
    let mut looked = 0;
    while run.try_wait().unwrap().is_none() {
        assert!(listening(run.id()).is_empty(), "a run without --live listens");
        looked += 1;
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(looked > 0);
    // Served (until stopped), it listens; Ctrl-C ends it, the socket with it.
    let (child, _url, rest) = spawn_serving(&["serve", log.to_str().unwrap(), "127.0.0.1:0"]);
    assert_eq!(listening(child.id()).len(), 1, "cosim serve listens on one socket");
    let started = Instant::now();
    std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    wait_ok(child, rest, "cosim serve, interrupted");
    assert!(started.elapsed() < Duration::from_secs(20));
}

#[test]
fn live_options_are_checked() {
    let log = out_file("live-bad");
    let out = log.to_str().unwrap();
    for (args, says) in [
        (vec!["run", "glass", "--out", out, "--realtime", "2"], "--live"),
        (vec!["run", "glass", "--out", out, "--live", "127.0.0.1:0", "--realtime", "0"], "positive"),
        (vec!["run", "glass", "--out", out, "--live", "nowhere"], "nowhere"),
        (vec!["serve", "no-such.mcap", "127.0.0.1:0"], "no-such.mcap"),
    ] {
        let o = cosim().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
    }
    // An address in use: the run stops before it starts, naming it.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let stderr = run_fails(&["run", "glass", "--quiet", "--out", out, "--live", &addr]);
    assert!(stderr.contains(&addr), "{stderr}");
}

/// The TCP sockets process `pid` listens on (inodes).
fn listening(pid: u32) -> Vec<String> {
    let sockets: Vec<String> = std::fs::read_dir(format!("/proc/{pid}/fd"))
        .map(|d| {
            d.flatten()
                .filter_map(|e| std::fs::read_link(e.path()).ok())
                .filter_map(|l| l.to_str()?.strip_prefix("socket:[")?.strip_suffix(']').map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    let mut out = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        for line in std::fs::read_to_string(table).unwrap_or_default().lines().skip(1) {
            let f: Vec<&str> = line.split_whitespace().collect();
            // st 0A: LISTEN; the inode is the tenth field.
            if f.len() > 9 && f[3] == "0A" && sockets.iter().any(|s| s == f[9]) {
                out.push(f[9].to_string());
            }
        }
    }
    out
}

/// The message's field names in a channel's schema (a protobuf descriptor set).
fn fields(schema_name: &str, data: &[u8]) -> Vec<String> {
    use prost::Message;
    let set = foxglove::prost_types::FileDescriptorSet::decode(data).expect("a descriptor set");
    let (package, name) = schema_name.rsplit_once('.').expect("package.Message");
    set.file
        .iter()
        .filter(|f| f.package() == package)
        .flat_map(|f| &f.message_type)
        .filter(|m| m.name() == name)
        .flat_map(|m| m.field.iter().map(|f| f.name().to_string()))
        .collect()
}

#[test]
fn the_foxglove_layout_shows_topics_and_fields_a_pump_run_logs() {
    let layout: Value =
        serde_json::from_str(&std::fs::read_to_string(repo_root().join("docs/foxglove-layout.json")).unwrap())
            .expect("docs/foxglove-layout.json is JSON");
    let log = out_file("live-layout");
    // Past the first forcing period, so that /fluid/flux has a message.
    run_ok(&run_args("pump", &log, &["time.t_end=2.1"]));
    let channels = log_channels(&log);
    let configs = layout["configById"].as_object().expect("configById");
    let mut checked = 0;
    for (id, config) in configs {
        let plotted = config["paths"].as_array().into_iter().flatten().map(|p| p["value"].as_str().unwrap());
        let shown = config["topics"].as_object().into_iter().flat_map(|t| t.keys().map(String::as_str));
        for path in plotted.chain(shown) {
            let (topic, field) = match path.split_once('.') {
                Some((t, f)) => (t, Some(f)),
                None => (path, None),
            };
            let (schema, _, data, _) = channels.get(topic).unwrap_or_else(|| panic!("{id}: {topic} is not in a pump log"));
            if let Some(field) = field {
                assert!(fields(schema, data).iter().any(|f| f == field), "{id}: {schema} has no field {field}");
            }
            checked += 1;
        }
    }
    assert!(checked >= 10, "{checked} topics and fields in the layout");
    // The panels the layout arranges are the ones it configures.
    let arranged = layout["layout"].to_string();
    assert!(configs.keys().all(|id| arranged.contains(id.as_str())), "{arranged}");
}
