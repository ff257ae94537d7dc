//! The live view end to end: `cogmap run` on the simulator (paused time,
//! so the map grows within seconds) with `[view] listen` on a loopback
//! port; a Foxglove WebSocket client (tokio-tungstenite) connects with the
//! `foxglove.websocket.v1` subprotocol, checks `serverInfo` and the
//! advertised channels, subscribes and receives a map with partitions and
//! a 3D scene; then SIGTERM ends the daemon normally. A bad `view.listen`
//! is refused by `check-config` naming the key.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use futures::{SinkExt, StreamExt};
use serde_json::Value;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Message;

use cogmap_tests::cogmap_binary as cogmap;

fn scratch(tag: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cogmap-view-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A message frame: opcode 1, subscription id, log time, JSON payload.
fn decode(bytes: &[u8]) -> (u32, Value) {
    assert_eq!(bytes[0], 1, "message data opcode");
    let subscription = u32::from_le_bytes(bytes[1..5].try_into().expect("4 bytes"));
    let payload = serde_json::from_slice(&bytes[13..]).expect("a JSON payload");
    (subscription, payload)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foxglove_client_sees_the_channels_and_receives_the_map() {
    let dir = scratch("client");
    let port = free_port();
    let config = dir.join("view.toml");
    std::fs::write(
        &config,
        format!(
            "[sim]\nreal_time = false\n[state]\ndir = \"{}\"\n[log]\nfilter = \"warn\"\n\
             [view]\nlisten = \"127.0.0.1:{port}\"\n",
            dir.join("state").display()
        ),
    )
    .expect("config");
    let mut daemon = Command::new(cogmap())
        .arg("run")
        .arg("--config")
        .arg(&config)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start cogmap run");

    let address = format!("127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(30);
    let stream = loop {
        match TcpStream::connect(&address).await {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(50)).await
            }
            Err(e) => panic!("the view never listened on {address}: {e}"),
        }
    };
    let mut request = format!("ws://{address}/")
        .into_client_request()
        .expect("request");
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    let (mut ws, response) = tokio_tungstenite::client_async(request, stream)
        .await
        .expect("the WebSocket handshake");
    assert_eq!(
        response
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok()),
        Some("foxglove.websocket.v1")
    );

    let text = |m: Message| -> Value {
        match m {
            Message::Text(t) => serde_json::from_str(t.as_str()).expect("JSON"),
            other => panic!("expected text, got {other:?}"),
        }
    };
    let info = text(ws.next().await.expect("serverInfo").expect("ok"));
    assert_eq!(info["op"], "serverInfo");
    assert_eq!(info["name"], "cogmap");
    let advertise = text(ws.next().await.expect("advertise").expect("ok"));
    assert_eq!(advertise["op"], "advertise");
    let channels = advertise["channels"].as_array().expect("channels");
    let topic_id = |topic: &str| -> u64 {
        let c = channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} advertised: {channels:?}"));
        assert_eq!(c["encoding"], "json");
        assert_eq!(c["schemaEncoding"], "jsonschema");
        let schema: Value =
            serde_json::from_str(c["schema"].as_str().expect("schema text")).expect("schema JSON");
        assert_eq!(schema["type"], "object");
        c["id"].as_u64().expect("id")
    };
    for topic in [
        "/cogmap/map",
        "/cogmap/scene",
        "/cogmap/pose",
        "/cogmap/trajectory",
        "/cogmap/goal",
        "/cogmap/local_grid",
        "/cogmap/mode",
    ] {
        topic_id(topic);
    }
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [
            { "id": 10, "channelId": topic_id("/cogmap/map") },
            { "id": 11, "channelId": topic_id("/cogmap/scene") },
            { "id": 12, "channelId": topic_id("/cogmap/mode") },
        ],
    });
    ws.send(Message::text(subscribe.to_string()))
        .await
        .expect("subscribe");

    let (mut map, mut scene, mut mode) = (None::<Value>, None::<Value>, None::<Value>);
    let deadline = Instant::now() + Duration::from_secs(60);
    while map.is_none() || scene.is_none() || mode.is_none() {
        assert!(
            Instant::now() < deadline,
            "no map with partitions within 60 s"
        );
        let message = tokio::time::timeout(Duration::from_secs(30), ws.next())
            .await
            .expect("a message within 30 s")
            .expect("open")
            .expect("ok");
        let Message::Binary(bytes) = message else {
            continue;
        };
        let (subscription, payload) = decode(&bytes);
        match subscription {
            10 if payload["partitions"]
                .as_array()
                .is_some_and(|p| !p.is_empty()) =>
            {
                map = Some(payload)
            }
            11 => scene = Some(payload),
            12 => mode = Some(payload),
            10 => {}
            other => panic!("a message for subscription {other}"),
        }
    }
    let map = map.expect("map");
    let partitions = map["partitions"].as_array().expect("partitions");
    assert!(partitions
        .iter()
        .all(|p| p["label"] == "free" || p["label"] == "occupied"));
    assert!(partitions
        .iter()
        .all(|p| p["x1"].as_f64() > p["x0"].as_f64()));
    assert!(map["nodes"].is_array() && map["edges"].is_array());
    let scene = scene.expect("scene");
    let ids: Vec<&str> = scene["entities"]
        .as_array()
        .expect("entities")
        .iter()
        .filter_map(|e| e["id"].as_str())
        .collect();
    assert!(ids.contains(&"trajectory"), "{ids:?}");
    let mode = mode.expect("mode");
    assert!(
        mode["mode"] == "exploring" || mode["mode"] == "modelling-obstacle",
        "{mode}"
    );
    let _ = ws.close(None).await;

    let pid = nix::unistd::Pid::from_raw(i32::try_from(daemon.id()).expect("pid"));
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).expect("SIGTERM");
    let status = tokio::task::spawn_blocking(move || daemon.wait())
        .await
        .expect("join")
        .expect("wait");
    assert_eq!(status.code(), Some(0));
}

#[test]
fn a_listen_address_without_a_port_is_refused_naming_the_key() {
    let dir = scratch("bad");
    let config = dir.join("bad.toml");
    std::fs::write(&config, "[view]\nlisten = \"localhost\"\n").expect("config");
    let output = Command::new(cogmap())
        .arg("check-config")
        .arg(&config)
        .output()
        .expect("run check-config");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("view.listen"), "{stderr}");
    assert!(stderr.contains("not an IP address and port"), "{stderr}");
}

/// The saved layout is JSON and names only topics the view advertises.
#[test]
fn the_foxglove_layout_names_only_advertised_topics() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/foxglove/cogmap-layout.json");
    let text = std::fs::read_to_string(&path).expect("the layout file");
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    fn strings<'a>(v: &'a Value, out: &mut Vec<&'a str>) {
        match v {
            Value::String(s) => out.push(s),
            Value::Array(a) => a.iter().for_each(|v| strings(v, out)),
            Value::Object(o) => o.iter().for_each(|(k, v)| {
                out.push(k);
                strings(v, out)
            }),
            _ => {}
        }
    }
    let mut all = Vec::new();
    strings(&layout, &mut all);
    let advertised: Vec<&str> = cogmap_runtime::view::CHANNELS.iter().map(|c| c.1).collect();
    let named: Vec<&str> = all
        .into_iter()
        .filter(|s| s.starts_with("/cogmap/"))
        .map(|s| s.split('.').next().unwrap_or(s))
        .collect();
    assert!(named.contains(&"/cogmap/scene"), "{named:?}");
    for topic in named {
        assert!(advertised.contains(&topic), "{topic} is not advertised");
    }
}
