//! The live view: an opt-in Foxglove WebSocket server
//! (`foxglove.websocket.v1`, the protocol Foxglove's "Foxglove WebSocket"
//! connection speaks) that `cogmap run` starts when `[view] listen` is set.
//! A minimal implementation over `tokio-tungstenite`: the server says
//! `serverInfo`, advertises its channels, takes `subscribe` and
//! `unsubscribe`, and sends each subscribed message as a binary frame
//! (opcode 1, subscription id u32 LE, log time u64 LE nanoseconds, the
//! JSON payload). Every channel is JSON-encoded with a JSON schema.
//!
//! Channels (frame `odom`: the odometry frame the map is learned in):
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/cogmap/map` | `cogmap.Map` | the partitions (rectangles, free/occupied, visits) and the topological graph (nodes at the partitions' centres, edges through the middle of the shared boundary), at every map change |
//! | `/cogmap/scene` | `foxglove.SceneUpdate` | the same for Foxglove's 3D panel: partitions as flat cubes (free light, occupied dark), the graph as lines, the trajectory, the current path and target |
//! | `/cogmap/pose` | `foxglove.PoseInFrame` | the odometry pose |
//! | `/cogmap/trajectory` | `cogmap.Trajectory` | the odometry trajectory so far (a point every centimetre or so, the latest [`TRAJECTORY_POINTS`]) |
//! | `/cogmap/goal` | `cogmap.Goal` | the motion goal in force: its kind, the path's waypoints and the target (its last point) |
//! | `/cogmap/local_grid` | `cogmap.LocalGrid` | the neural local grid (occupancy probabilities in the robot frame) while modelling |
//! | `/cogmap/mode` | `cogmap.Mode` | exploring or modelling-obstacle, at every change |
//!
//! **Taps only.** The view reads channels the daemon has anyway (the
//! sensor-frame broadcast, the map snapshot `watch`, the mode receiver, a
//! `watch` of the latest motion goal) and runs its own copy of the
//! interpretation network over the frames for the local grid, so nothing
//! flows back into the actors. **It never slows the control loop:** the
//! publisher only ever `try`s — a broadcast of encoded messages to the
//! clients, each of which skips what it fell behind on (a slow client gets
//! fewer frames, nobody waits for it) — and it publishes at most every
//! [`PUBLISH_PERIOD`] of the runtime's clock. On the daemon's runtime it
//! only copies (the trajectory, the map snapshot's `Arc`s, the grid):
//! building and encoding the JSON happens on a thread of its own
//! (`cogmap-view`), which the publisher never waits for either (a bounded
//! queue; a job that finds it full is dropped, a map retried next tick). A client that subscribes gets
//! the latest message of the channel at once.
//!
//! The task ends with the daemon: when the sensor-frame channel closes.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use cogmap_actors::interpret::Interpreter;
use cogmap_actors::map::Label;
use cogmap_actors::msg::{MapSnapshot, Mode, ModeReceiver, MotionGoal, SensorFrame};
use cogmap_config::{Pose, RobotModel};
use futures::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, watch};
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Message;
use tokio_util::sync::CancellationToken;

use crate::error::CommandError;

/// The WebSocket subprotocol of the Foxglove WebSocket protocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages are published at most this often (runtime clock).
pub const PUBLISH_PERIOD: Duration = Duration::from_millis(200);
/// Points the trajectory keeps.
pub const TRAJECTORY_POINTS: usize = 5_000;
/// A trajectory point is kept when the robot moved this far, metres.
const TRAJECTORY_STEP: f64 = 0.01;
/// Encoded messages a client may fall behind before it skips.
const CLIENT_BUFFER: usize = 64;
/// The binary opcode of a message.
const MESSAGE_DATA: u8 = 1;

/// The channels, in advertised order: (id, topic, schema name, JSON schema).
pub const CHANNELS: &[(u32, &str, &str, &str)] = &[
    (1, "/cogmap/map", "cogmap.Map", MAP_SCHEMA),
    (2, "/cogmap/scene", "foxglove.SceneUpdate", SCENE_SCHEMA),
    (3, "/cogmap/pose", "foxglove.PoseInFrame", POSE_SCHEMA),
    (
        4,
        "/cogmap/trajectory",
        "cogmap.Trajectory",
        TRAJECTORY_SCHEMA,
    ),
    (5, "/cogmap/goal", "cogmap.Goal", GOAL_SCHEMA),
    (6, "/cogmap/local_grid", "cogmap.LocalGrid", GRID_SCHEMA),
    (7, "/cogmap/mode", "cogmap.Mode", MODE_SCHEMA),
];
const MAP: u32 = 1;
const SCENE: u32 = 2;
const POSE: u32 = 3;
const TRAJECTORY: u32 = 4;
const GOAL: u32 = 5;
const GRID: u32 = 6;
const MODE: u32 = 7;

const MAP_SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"revision":{"type":"integer"},"partitions":{"type":"array","items":{"type":"object","properties":{"id":{"type":"integer"},"x0":{"type":"number"},"y0":{"type":"number"},"x1":{"type":"number"},"y1":{"type":"number"},"label":{"type":"string","enum":["free","occupied"]},"visits":{"type":"number"}}}},"nodes":{"type":"array","items":{"type":"object","properties":{"id":{"type":"integer"},"x":{"type":"number"},"y":{"type":"number"}}}},"edges":{"type":"array","items":{"type":"object","properties":{"from":{"type":"integer"},"to":{"type":"integer"},"width_m":{"type":"number"},"points":{"type":"array","items":{"type":"array","items":{"type":"number"}}}}}}}}"#;
const SCENE_SCHEMA: &str = r#"{"type":"object","properties":{"deletions":{"type":"array"},"entities":{"type":"array","items":{"type":"object","properties":{"timestamp":{"type":"object"},"frame_id":{"type":"string"},"id":{"type":"string"},"cubes":{"type":"array"},"spheres":{"type":"array"},"lines":{"type":"array"}}}}}}"#;
const POSE_SCHEMA: &str = r#"{"type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"pose":{"type":"object","properties":{"position":{"type":"object"},"orientation":{"type":"object"}}}}}"#;
const TRAJECTORY_SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"points":{"type":"array","items":{"type":"array","items":{"type":"number"}}}}}"#;
const GOAL_SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"kind":{"type":"string"},"path":{"type":"array","items":{"type":"array","items":{"type":"number"}}},"target":{"type":["array","null"],"items":{"type":"number"}}}}"#;
const GRID_SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"cells":{"type":"integer"},"cell_size":{"type":"number"},"pose":{"type":"array","items":{"type":"number"}},"p":{"type":"array","items":{"type":"number"}}}}"#;
const MODE_SCHEMA: &str = r#"{"type":"object","properties":{"t":{"type":"number"},"mode":{"type":"string","enum":["exploring","modelling-obstacle"]}}}"#;

/// What the view reads of the daemon.
pub struct Taps {
    /// The sensor frames (sensor-poll's broadcast).
    pub frames: broadcast::Receiver<SensorFrame>,
    /// The map snapshots (map-update's `watch`).
    pub snapshots: watch::Receiver<Option<MapSnapshot>>,
    /// The mode.
    pub mode: ModeReceiver,
    /// The latest motion goal, when the daemon taps the goals.
    pub goals: Option<watch::Receiver<Option<MotionGoal>>>,
    /// The interpretation for the local grid (a copy of the learner's).
    pub interpreter: Option<Interpreter>,
}

/// A copy of the learner's interpretation for the view's local grid (None
/// when the robot has no network: the view then has no local grid).
pub fn interpreter(config: &cogmap_config::Config, model: &RobotModel) -> Option<Interpreter> {
    let network = crate::training::resolve_network(config, model, None).ok()?;
    Interpreter::new(model, &network, config.neural.l_max).ok()
}

/// Puts a tap between the motion-goal senders and motion: the returned
/// sender forwards every goal, in order, to `to_motion` and keeps the
/// latest in the returned `watch` (for the view's path and target).
pub fn goal_tap(
    to_motion: tokio::sync::mpsc::Sender<MotionGoal>,
) -> (
    tokio::sync::mpsc::Sender<MotionGoal>,
    watch::Receiver<Option<MotionGoal>>,
) {
    let (tx, mut rx) = tokio::sync::mpsc::channel::<MotionGoal>(to_motion.max_capacity());
    let (latest_tx, latest_rx) = watch::channel(None);
    tokio::spawn(async move {
        while let Some(goal) = rx.recv().await {
            latest_tx.send_replace(Some(goal.clone()));
            if to_motion.send(goal).await.is_err() {
                break;
            }
        }
    });
    (tx, latest_rx)
}

/// One encoded message: channel, log time (ns), JSON payload.
#[derive(Debug)]
struct Encoded {
    channel: u32,
    time_ns: u64,
    payload: Vec<u8>,
}

/// The latest message of each channel, for new subscribers.
type Latest = Arc<Mutex<HashMap<u32, Arc<Encoded>>>>;

/// Binds `listen` and starts the view; it runs until `taps.frames` closes.
pub async fn spawn(listen: SocketAddr, taps: Taps) -> Result<SocketAddr, CommandError> {
    let listener = TcpListener::bind(listen).await.map_err(|e| {
        CommandError::Runtime(format!("view.listen = \"{listen}\": cannot listen: {e}"))
    })?;
    let bound = listener.local_addr().unwrap_or(listen);
    if bound.ip().is_loopback() {
        tracing::info!(address = %bound, protocol = SUBPROTOCOL, "live view listening");
    } else {
        tracing::warn!(address = %bound, protocol = SUBPROTOCOL, "live view listening beyond this machine (view.listen is not a loopback address)");
    }
    let (tx, _) = broadcast::channel::<Arc<Encoded>>(CLIENT_BUFFER);
    let latest: Latest = Arc::default();
    let stop = CancellationToken::new();
    tokio::spawn(accept(listener, tx.clone(), latest.clone(), stop.clone()));
    tokio::spawn(async move {
        publish(taps, Publisher { tx, latest }).await;
        stop.cancel();
    });
    Ok(bound)
}

async fn accept(
    listener: TcpListener,
    tx: broadcast::Sender<Arc<Encoded>>,
    latest: Latest,
    stop: CancellationToken,
) {
    loop {
        let accepted = tokio::select! {
            _ = stop.cancelled() => return,
            accepted = listener.accept() => accepted,
        };
        match accepted {
            Ok((stream, peer)) => {
                let rx = tx.subscribe();
                let latest = latest.clone();
                let stop = stop.clone();
                tokio::spawn(async move {
                    if let Err(e) = serve_client(stream, rx, latest, stop).await {
                        tracing::debug!(%peer, error = %e, "live view client gone");
                    }
                });
            }
            Err(e) => {
                tracing::warn!(error = %e, "live view: accept failed");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
}

/// The advertisement of every channel.
fn advertise() -> Value {
    let channels: Vec<Value> = CHANNELS
        .iter()
        .map(|(id, topic, schema_name, schema)| {
            json!({
                "id": id, "topic": topic, "encoding": "json",
                "schemaName": schema_name, "schema": schema, "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    json!({ "op": "advertise", "channels": channels })
}

fn frame(subscription: u32, message: &Encoded) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(13 + message.payload.len());
    bytes.push(MESSAGE_DATA);
    bytes.extend_from_slice(&subscription.to_le_bytes());
    bytes.extend_from_slice(&message.time_ns.to_le_bytes());
    bytes.extend_from_slice(&message.payload);
    bytes
}

async fn serve_client(
    stream: TcpStream,
    mut rx: broadcast::Receiver<Arc<Encoded>>,
    latest: Latest,
    stop: CancellationToken,
) -> Result<(), tokio_tungstenite::tungstenite::Error> {
    // Answer with the subprotocol when the client asks for it (Foxglove does).
    #[allow(clippy::result_large_err)] // tungstenite's callback signature
    fn negotiate(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
        let asked = request
            .headers()
            .get_all("Sec-WebSocket-Protocol")
            .iter()
            .filter_map(|v| v.to_str().ok())
            .any(|v| v.split(',').any(|p| p.trim() == SUBPROTOCOL));
        if asked {
            response.headers_mut().insert(
                "Sec-WebSocket-Protocol",
                HeaderValue::from_static(SUBPROTOCOL),
            );
        }
        Ok(response)
    }
    let mut ws = tokio_tungstenite::accept_hdr_async(stream, negotiate).await?;
    let info = json!({
        "op": "serverInfo", "name": "cogmap", "capabilities": [],
        "supportedEncodings": ["json"], "metadata": {},
        "sessionId": format!("cogmap-{}", std::process::id()),
    });
    ws.send(Message::text(info.to_string())).await?;
    ws.send(Message::text(advertise().to_string())).await?;
    // channel → subscription id
    let mut subscribed: HashMap<u32, u32> = HashMap::new();
    loop {
        tokio::select! {
            _ = stop.cancelled() => {
                let _ = ws.close(None).await;
                return Ok(());
            }
            incoming = ws.next() => {
                let Some(incoming) = incoming else { return Ok(()) };
                match incoming? {
                    Message::Text(text) => {
                        for (channel, subscription) in on_request(text.as_str(), &mut subscribed) {
                            let message = latest
                                .lock()
                                .unwrap_or_else(|e| e.into_inner())
                                .get(&channel)
                                .cloned();
                            if let Some(message) = message {
                                ws.send(Message::binary(frame(subscription, &message))).await?;
                            }
                        }
                    }
                    Message::Close(_) => return Ok(()),
                    _ => {}
                }
            }
            message = rx.recv() => match message {
                Ok(message) => {
                    if let Some(&subscription) = subscribed.get(&message.channel) {
                        ws.send(Message::binary(frame(subscription, &message))).await?;
                    }
                }
                // A slow client skips what it fell behind on.
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => {
                    let _ = ws.close(None).await;
                    return Ok(());
                }
            }
        }
    }
}

/// Applies a client's `subscribe`/`unsubscribe`; returns the new
/// (channel, subscription) pairs. Anything else is ignored.
fn on_request(text: &str, subscribed: &mut HashMap<u32, u32>) -> Vec<(u32, u32)> {
    let Ok(request) = serde_json::from_str::<Value>(text) else {
        return Vec::new();
    };
    let id = |v: &Value, key: &str| {
        v.get(key)
            .and_then(Value::as_u64)
            .and_then(|n| u32::try_from(n).ok())
    };
    match request.get("op").and_then(Value::as_str) {
        Some("subscribe") => {
            let mut added = Vec::new();
            for s in request
                .get("subscriptions")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
            {
                if let (Some(subscription), Some(channel)) = (id(s, "id"), id(s, "channelId")) {
                    if CHANNELS.iter().any(|c| c.0 == channel) {
                        subscribed.insert(channel, subscription);
                        added.push((channel, subscription));
                    }
                }
            }
            added
        }
        Some("unsubscribe") => {
            let gone: Vec<u64> = request
                .get("subscriptionIds")
                .and_then(Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(Value::as_u64)
                .collect();
            subscribed.retain(|_, s| !gone.contains(&u64::from(*s)));
            Vec::new()
        }
        _ => Vec::new(),
    }
}

fn stamp(t: Duration) -> Value {
    json!({ "sec": t.as_secs(), "nsec": t.subsec_nanos() })
}

fn point(x: f64, y: f64) -> Value {
    json!({ "x": x, "y": y, "z": 0.0 })
}

fn identity() -> Value {
    json!({ "position": point(0.0, 0.0), "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

/// The map message and the scene entities of the map.
fn map_message(t: Duration, snapshot: &MapSnapshot) -> (Value, Vec<Value>) {
    let map = &snapshot.partitioning;
    let graph = &snapshot.graph;
    let centre = |r: &cogmap_config::Rect| ((r.x0 + r.x1) / 2.0, (r.y0 + r.y1) / 2.0);
    let mut partitions = Vec::new();
    let mut cubes = Vec::new();
    for p in map.partitions() {
        let r = &p.rect;
        let free = p.label == Label::Free;
        partitions.push(json!({
            "id": p.id.0, "x0": r.x0, "y0": r.y0, "x1": r.x1, "y1": r.y1,
            "label": if free { "free" } else { "occupied" }, "visits": p.visits,
        }));
        let (cx, cy) = centre(r);
        // Slightly inset so neighbouring partitions stay apart.
        let inset = 0.02 * (r.x1 - r.x0).min(r.y1 - r.y0);
        cubes.push(json!({
            "pose": { "position": point(cx, cy), "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } },
            "size": { "x": (r.x1 - r.x0 - inset).max(0.0), "y": (r.y1 - r.y0 - inset).max(0.0), "z": 0.001 },
            "color": if free { rgba(0.75, 0.9, 0.75, 0.6) } else { rgba(0.25, 0.25, 0.25, 0.9) },
        }));
    }
    let nodes: Vec<Value> = graph
        .nodes()
        .iter()
        .filter_map(|id| map.get(*id))
        .map(|p| {
            let (x, y) = centre(&p.rect);
            json!({ "id": p.id.0, "x": x, "y": y })
        })
        .collect();
    let mut edges = Vec::new();
    let mut segments = Vec::new();
    for arc in graph.arcs() {
        let (Some(a), Some(b)) = (
            graph.nodes().get(arc.a).and_then(|id| map.get(*id)),
            graph.nodes().get(arc.b).and_then(|id| map.get(*id)),
        ) else {
            continue;
        };
        let (ca, cb, mid) = (centre(&a.rect), centre(&b.rect), arc.boundary.midpoint());
        edges.push(json!({
            "from": a.id.0, "to": b.id.0, "width_m": arc.boundary.length(),
            "points": [[ca.0, ca.1], [mid.0, mid.1], [cb.0, cb.1]],
        }));
        for (p, q) in [(ca, mid), (mid, cb)] {
            segments.push(point(p.0, p.1));
            segments.push(point(q.0, q.1));
        }
    }
    let message = json!({
        "t": t.as_secs_f64(), "revision": snapshot.revision,
        "partitions": partitions, "nodes": nodes, "edges": edges,
    });
    let entities = vec![
        entity(t, "partitions", json!({ "cubes": cubes })),
        entity(
            t,
            "graph",
            json!({ "lines": [{ "type": 2, "pose": identity(), "thickness": 0.002,
                "scale_invariant": false, "points": segments, "color": rgba(0.1, 0.3, 0.9, 1.0),
                "colors": [], "indices": [] }] }),
        ),
    ];
    (message, entities)
}

/// A SceneEntity with only the given primitives.
fn entity(t: Duration, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp(t), "frame_id": "odom", "id": id,
        "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [],
        "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), primitives.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

fn line_strip(points: &[(f64, f64)], color: Value) -> Value {
    json!({ "type": 0, "pose": identity(), "thickness": 0.002, "scale_invariant": false,
        "points": points.iter().map(|p| point(p.0, p.1)).collect::<Vec<_>>(),
        "color": color, "colors": [], "indices": [] })
}

fn goal_message(t: Duration, goal: Option<&MotionGoal>) -> Value {
    let (kind, path): (&str, Vec<(f64, f64)>) = match goal {
        None => ("none", Vec::new()),
        Some(MotionGoal::Waypoints(points)) => ("waypoints", points.clone()),
        Some(MotionGoal::FollowWall { .. }) => ("follow-wall", Vec::new()),
        Some(MotionGoal::Velocity(_)) => ("velocity", Vec::new()),
        Some(MotionGoal::Wander) => ("wander", Vec::new()),
        Some(MotionGoal::Stop) => ("stop", Vec::new()),
    };
    json!({
        "t": t.as_secs_f64(), "kind": kind,
        "path": path.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
        "target": path.last().map(|p| [p.0, p.1]),
    })
}

fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Exploring => "exploring",
        Mode::ModellingObstacle => "modelling-obstacle",
    }
}

/// The publisher's state.
struct Publisher {
    tx: broadcast::Sender<Arc<Encoded>>,
    latest: Latest,
}

impl Publisher {
    fn send(&self, channel: u32, t: Duration, value: &Value) {
        let message = Arc::new(Encoded {
            channel,
            time_ns: u64::try_from(t.as_nanos()).unwrap_or(u64::MAX),
            payload: value.to_string().into_bytes(),
        });
        self.latest
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(channel, message.clone());
        // No client: nothing to do. Never waits.
        let _ = self.tx.send(message);
    }
}

/// What the publisher hands the encoder thread: plain data, cheap to
/// copy; building and encoding the JSON happens on the thread.
enum Job {
    Map {
        t: Duration,
        snapshot: MapSnapshot,
    },
    Mode {
        t: Duration,
        mode: Mode,
    },
    Goal {
        t: Duration,
        goal: Option<MotionGoal>,
    },
    Tick {
        t: Duration,
        pose: Pose,
        trajectory: Vec<(f64, f64)>,
        path: Vec<(f64, f64)>,
    },
    Grid {
        t: Duration,
        cells: usize,
        cell_size: f64,
        pose: Pose,
        p: Vec<f64>,
    },
}

/// Jobs that may wait for the encoder; beyond that the publisher drops them.
const JOB_BUFFER: usize = 8;

/// The encoder thread: builds and encodes every message and broadcasts it.
/// Ends when the publisher drops its sender.
fn encode(jobs: std::sync::mpsc::Receiver<Job>, out: Publisher) {
    let mut map_entities: Vec<Value> = Vec::new();
    while let Ok(job) = jobs.recv() {
        match job {
            Job::Map { t, snapshot } => {
                let (message, entities) = map_message(t, &snapshot);
                out.send(MAP, t, &message);
                map_entities = entities;
            }
            Job::Mode { t, mode } => out.send(
                MODE,
                t,
                &json!({ "t": t.as_secs_f64(), "mode": mode_name(mode) }),
            ),
            Job::Goal { t, goal } => out.send(GOAL, t, &goal_message(t, goal.as_ref())),
            Job::Tick {
                t,
                pose,
                trajectory,
                path,
            } => {
                out.send(POSE, t, &pose_message(t, pose));
                out.send(
                    TRAJECTORY,
                    t,
                    &json!({
                        "t": t.as_secs_f64(),
                        "points": trajectory.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
                    }),
                );
                let mut entities = map_entities.clone();
                entities.push(entity(
                    t,
                    "trajectory",
                    json!({ "lines": [line_strip(&trajectory, rgba(0.9, 0.1, 0.1, 1.0))] }),
                ));
                let mut route = vec![(pose.x, pose.y)];
                route.extend(path.iter().copied());
                let target = path.last().map(|&(x, y)| {
                    json!({
                        "pose": { "position": point(x, y), "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } },
                        "size": { "x": 0.02, "y": 0.02, "z": 0.02 },
                        "color": rgba(1.0, 0.6, 0.0, 1.0),
                    })
                });
                let lines = if path.is_empty() {
                    Vec::new()
                } else {
                    vec![line_strip(&route, rgba(1.0, 0.6, 0.0, 1.0))]
                };
                entities.push(entity(
                    t,
                    "path",
                    json!({ "lines": lines, "spheres": target.into_iter().collect::<Vec<_>>() }),
                ));
                out.send(SCENE, t, &json!({ "deletions": [], "entities": entities }));
            }
            Job::Grid {
                t,
                cells,
                cell_size,
                pose,
                p,
            } => out.send(
                GRID,
                t,
                &json!({
                    "t": t.as_secs_f64(), "cells": cells, "cell_size": cell_size,
                    "pose": [pose.x, pose.y, pose.theta], "p": p,
                }),
            ),
        }
    }
}

/// The publisher: follows the taps on the daemon's runtime, doing only
/// cheap copies there, and hands jobs to the encoder thread without ever
/// waiting (a job that finds the encoder behind is dropped; a dropped map
/// is retried at the next tick).
async fn publish(mut taps: Taps, out: Publisher) {
    let (jobs, queue) = std::sync::mpsc::sync_channel::<Job>(JOB_BUFFER);
    let encoder = std::thread::Builder::new()
        .name("cogmap-view".into())
        .spawn(move || encode(queue, out));
    if let Err(e) = encoder {
        tracing::warn!(error = %e, "live view: cannot start its encoder thread; no view");
        return;
    }
    let offer = |job: Job| jobs.try_send(job).is_ok();
    let mut tick = tokio::time::interval(PUBLISH_PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut last: Option<SensorFrame> = None;
    let mut trajectory: std::collections::VecDeque<(f64, f64)> = Default::default();
    let mut mode = taps.mode.current();
    let mut map_dirty = true;
    let mut map_open = true;
    let mut grid_dirty = false;
    let mut frames_seen = false;
    let mut goal_seen: Option<Option<MotionGoal>> = None;
    let _ = offer(Job::Mode {
        t: Duration::ZERO,
        mode,
    });
    loop {
        tokio::select! {
            frame = taps.frames.recv() => match frame {
                Ok(frame) => {
                    let (x, y) = (frame.odometry.x, frame.odometry.y);
                    if trajectory
                        .back()
                        .is_none_or(|&(px, py)| (x - px).hypot(y - py) >= TRAJECTORY_STEP)
                    {
                        trajectory.push_back((x, y));
                        if trajectory.len() > TRAJECTORY_POINTS {
                            trajectory.pop_front();
                        }
                    }
                    if mode == Mode::ModellingObstacle {
                        if let Some(interpreter) = taps.interpreter.as_mut() {
                            grid_dirty |= interpreter.on_frame(&frame).is_ok();
                        }
                    }
                    frames_seen = true;
                    last = Some(frame);
                }
                Err(broadcast::error::RecvError::Lagged(_)) => {}
                Err(broadcast::error::RecvError::Closed) => return,
            },
            changed = taps.snapshots.changed(), if map_open => {
                // A closed `watch` (no learning loop): keep the last map.
                map_open = changed.is_ok();
                map_dirty |= map_open;
            }
            changed = taps.mode.changed() => {
                let Ok(now) = changed else { return };
                if now != mode {
                    mode = now;
                    if let Some(interpreter) = taps.interpreter.as_mut() {
                        interpreter.reset();
                    }
                    let t = last.as_ref().map_or(Duration::ZERO, |f| f.t);
                    let _ = offer(Job::Mode { t, mode });
                }
            }
            _ = tick.tick() => {
                let t = last.as_ref().map_or(Duration::ZERO, |f| f.t);
                if map_dirty {
                    let snapshot = taps.snapshots.borrow_and_update().clone();
                    map_dirty = match snapshot {
                        Some(snapshot) => !offer(Job::Map { t, snapshot }),
                        None => false,
                    };
                }
                let goal = taps.goals.as_mut().and_then(|g| g.borrow_and_update().clone());
                if goal_seen.as_ref() != Some(&goal) && offer(Job::Goal { t, goal: goal.clone() }) {
                    goal_seen = Some(goal.clone());
                }
                if let Some(frame) = last.as_ref().filter(|_| frames_seen) {
                    let path = match &goal {
                        Some(MotionGoal::Waypoints(w)) => w.clone(),
                        _ => Vec::new(),
                    };
                    frames_seen = !offer(Job::Tick {
                        t,
                        pose: frame.odometry,
                        trajectory: trajectory.iter().copied().collect(),
                        path,
                    });
                }
                if grid_dirty && mode == Mode::ModellingObstacle {
                    if let Some(interpreter) = taps.interpreter.as_ref() {
                        let grid = interpreter.grid();
                        grid_dirty = !offer(Job::Grid {
                            t,
                            cells: grid.n(),
                            cell_size: grid.cell_size(),
                            pose: grid.pose().unwrap_or(Pose { x: 0.0, y: 0.0, theta: 0.0 }),
                            p: grid.robot_frame(),
                        });
                    }
                }
            }
        }
    }
}

fn pose_message(t: Duration, pose: Pose) -> Value {
    let half = 0.5 * pose.theta;
    json!({
        "timestamp": stamp(t), "frame_id": "odom",
        "pose": { "position": point(pose.x, pose.y),
            "orientation": { "x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos() } },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscribe_and_unsubscribe_track_the_subscriptions() {
        let mut subs = HashMap::new();
        let added = on_request(
            r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":1},{"id":8,"channelId":99}]}"#,
            &mut subs,
        );
        assert_eq!(added, vec![(1, 7)]);
        on_request(r#"{"op":"unsubscribe","subscriptionIds":[7]}"#, &mut subs);
        assert!(subs.is_empty());
        assert!(on_request("not json", &mut subs).is_empty());
    }

    #[test]
    fn a_message_frame_is_opcode_subscription_time_payload() {
        let bytes = frame(
            5,
            &Encoded {
                channel: 1,
                time_ns: 7,
                payload: b"{}".to_vec(),
            },
        );
        assert_eq!(bytes[0], 1);
        assert_eq!(&bytes[1..5], &5u32.to_le_bytes());
        assert_eq!(&bytes[5..13], &7u64.to_le_bytes());
        assert_eq!(&bytes[13..], b"{}");
    }

    #[test]
    fn every_schema_is_json() {
        for (_, topic, _, schema) in CHANNELS {
            assert!(serde_json::from_str::<Value>(schema).is_ok(), "{topic}");
        }
    }
}
