//! Daemon-level acceptance tests of the control server: an in-process daemon on real sockets
//! and files, scripted WebSocket consoles for all three roles, and the take read back.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap; helpers outside #[test] fns need this

use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use lingo_capture::control::Tokens;
use lingo_capture::control::dedupe::origin_role;
use lingo_capture::daemon::{Daemon, DaemonConfig, DaemonReport};
use lingo_capture::take::TakeReader;
use lingo_schemas::control::MAX_CLIENT_MESSAGE_BYTES;
use lingo_schemas::{
    ClientBody, ClientMessage, ErrorCode, EventKind, Hand, Instruction, LocomotionDirection, Role,
    ServerMessage,
};
use tokio::net::TcpStream;
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Longest wait for one server message; generous for a loaded 2-core machine.
const WAIT: Duration = Duration::from_secs(10);

/// Most server messages a helper reads while waiting for one (status alone comes at 10 Hz,
/// so this bounds a wait to about 30 s).
const MAX_MESSAGES: usize = 300;

fn instructions() -> Vec<Instruction> {
    (0..3)
        .map(|k| Instruction {
            index: k,
            text: format!("instruction {k}"),
            motion_type: "walk".into(),
            target_object: None,
            goal: Some([f64::from(k), 0.0, 1.0]),
        })
        .collect()
}

struct Running {
    addr: SocketAddr,
    tokens: Tokens,
    stop: oneshot::Sender<()>,
    task: tokio::task::JoinHandle<DaemonReport>,
}

async fn start(takes: &Path) -> Running {
    let plan = takes.join("plan.json");
    std::fs::create_dir_all(takes).unwrap();
    std::fs::write(&plan, serde_json::to_string(&instructions()).unwrap()).unwrap();
    let cfg = DaemonConfig {
        takes_dir: takes.to_path_buf(),
        markers: "synthetic:240".into(),
        headset: "synthetic".into(),
        planner: Some(plan),
        ..DaemonConfig::default()
    };
    let daemon = Daemon::start(cfg).await.unwrap();
    let addr = daemon.addr();
    let tokens = Tokens::read_dir(daemon.token_dir()).unwrap();
    assert_eq!(&tokens, daemon.tokens());
    let (stop, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        daemon
            .run(async {
                let _ = rx.await;
            })
            .await
            .unwrap()
    });
    Running { addr, tokens, stop, task }
}

async fn connect(addr: SocketAddr, token: Option<&str>) -> Result<Ws, u16> {
    let mut req = format!("ws://{addr}/").into_client_request().unwrap();
    if let Some(t) = token {
        req.headers_mut()
            .insert("Authorization", HeaderValue::from_str(&format!("Bearer {t}")).unwrap());
    }
    match tokio_tungstenite::connect_async(req).await {
        Ok((ws, _)) => Ok(ws),
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => Err(resp.status().as_u16()),
        Err(e) => panic!("unexpected connect error {e}"),
    }
}

async fn next(ws: &mut Ws) -> ServerMessage {
    loop {
        let msg = tokio::time::timeout(WAIT, ws.next()).await.expect("server silent").unwrap();
        if let Message::Text(t) = msg.unwrap() {
            return serde_json::from_str(t.as_str()).unwrap();
        }
    }
}

/// A console of one role: connected, welcomed.
async fn console(addr: SocketAddr, tokens: &Tokens, role: Role) -> Ws {
    let mut ws = connect(addr, Some(tokens.token(role))).await.unwrap();
    match next(&mut ws).await {
        ServerMessage::Welcome { role: r, protocol } => {
            assert_eq!(r, role);
            assert_eq!(protocol, lingo_schemas::PROTOCOL_VERSION);
        }
        other => panic!("expected welcome, got {other:?}"),
    }
    ws
}

/// Sends raw text and returns the first ack/error reply, skipping pushed messages.
async fn send_raw(ws: &mut Ws, text: String) -> ServerMessage {
    ws.send(Message::text(text)).await.unwrap();
    for _ in 0..MAX_MESSAGES {
        match next(ws).await {
            m @ (ServerMessage::Ack { .. } | ServerMessage::Error { .. }) => return m,
            _ => continue,
        }
    }
    panic!("no reply");
}

async fn send(ws: &mut Ws, msg: ClientMessage) -> ServerMessage {
    let reply = send_raw(ws, serde_json::to_string(&msg).unwrap()).await;
    match &reply {
        ServerMessage::Ack { id, .. } => assert_eq!(*id, msg.id),
        ServerMessage::Error { id, .. } => assert_eq!(*id, Some(msg.id)),
        _ => unreachable!(),
    }
    reply
}

fn acked(reply: &ServerMessage) -> (bool, Option<u64>, Option<String>) {
    match reply {
        ServerMessage::Ack { duplicate, event_id, take_id, .. } => {
            (*duplicate, *event_id, take_id.clone())
        }
        other => panic!("expected ack, got {other:?}"),
    }
}

fn error_code(reply: &ServerMessage) -> ErrorCode {
    match reply {
        ServerMessage::Error { code, .. } => *code,
        other => panic!("expected error, got {other:?}"),
    }
}

/// Reads status reports until the recorder has written at least `frames` records.
async fn wait_written(ws: &mut Ws, frames: u64) -> u64 {
    for _ in 0..MAX_MESSAGES {
        if let ServerMessage::Status(s) = next(ws).await
            && let Some(r) = s.recorder
            && r.frames_written >= frames
        {
            return r.frames_written;
        }
    }
    panic!("recorder never reached {frames} frames");
}

/// Checks a take's markers are consecutive with no gap events, and its headset samples
/// ordered; returns the frame count.
fn check_streams(reader: &TakeReader) -> usize {
    let frames = reader.vicon_frames().unwrap();
    assert!(frames.len() > 10, "only {} frames", frames.len());
    for w in frames.windows(2) {
        assert_eq!(w[1].frame_number, w[0].frame_number + 1, "frame gap");
        assert!(w[1].host_receive_ns >= w[0].host_receive_ns);
    }
    let headset = reader.headset_samples().unwrap();
    assert!(headset.len() > 3, "only {} headset samples", headset.len());
    for w in headset.windows(2) {
        assert!(w[1].xr_time_ns > w[0].xr_time_ns);
        assert!(w[1].host_receive_ns >= w[0].host_receive_ns);
    }
    let events = reader.events().unwrap();
    assert!(
        !events.iter().any(|e| matches!(e.kind, EventKind::SourceGap { .. })),
        "gap events: {events:?}"
    );
    frames.len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_acceptance_1_three_roles_record_a_complete_take() {
    let dir = tempfile::tempdir().unwrap();
    let d = start(dir.path()).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let mut asst = console(d.addr, &d.tokens, Role::Assistant).await;
    let mut actor = console(d.addr, &d.tokens, Role::Actor).await;

    let (_, _, take_id) = acked(
        &send(
            &mut ctl,
            ClientMessage::new(1, "ctl", ClientBody::StartTake { name: "acc one".into() }),
        )
        .await,
    );
    let take_id = take_id.unwrap();
    assert!(take_id.ends_with("-001-acc_one"), "{take_id}");
    let (_, adv_id, _) =
        acked(&send(&mut ctl, ClientMessage::new(2, "ctl", ClientBody::Advance)).await);
    let hint = ClientBody::LocomotionHint { direction: LocomotionDirection::Forward };
    let (_, hint_id, _) = acked(&send(&mut ctl, ClientMessage::new(3, "ctl", hint)).await);
    let grasp = ClientBody::Grasp { hand: Hand::Left, object_id: "cup".into() };
    let (_, grasp_id, _) = acked(&send(&mut asst, ClientMessage::new(1, "asst", grasp)).await);
    let release = ClientBody::Release { hand: Hand::Left, object_id: "cup".into() };
    let (_, release_id, _) = acked(&send(&mut asst, ClientMessage::new(2, "asst", release)).await);
    // The actor is told the instruction the controller advanced to.
    let mut shown = None;
    for _ in 0..MAX_MESSAGES {
        if let ServerMessage::Instruction { current: Some(c), upcoming } = next(&mut actor).await {
            assert_eq!(upcoming, instructions()[1..].to_vec());
            shown = Some(c);
            break;
        }
    }
    assert_eq!(shown, Some(instructions()[0].clone()));
    let (dup, ping_event, _) =
        acked(&send(&mut actor, ClientMessage::new(1, "actor", ClientBody::Ping)).await);
    assert!(!dup);
    assert_eq!(ping_event, None, "a ping is not recorded");

    wait_written(&mut ctl, 240).await;
    let (_, _, stopped) =
        acked(&send(&mut ctl, ClientMessage::new(4, "ctl", ClientBody::StopTake)).await);
    assert_eq!(stopped.as_deref(), Some(take_id.as_str()));
    d.stop.send(()).unwrap();
    let report = d.task.await.unwrap();
    assert_eq!(report.takes.len(), 1);

    let reader = TakeReader::open(dir.path().join(&take_id)).unwrap();
    assert!(reader.manifest().stop_unix_ns.is_some());
    check_streams(&reader);
    let events = reader.events().unwrap();
    let find = |id: Option<u64>| events.iter().find(|e| Some(e.id) == id).unwrap().clone();
    let expect = [
        (adv_id, "controller", "instruction_advanced"),
        (hint_id, "controller", "locomotion_hint"),
        (grasp_id, "assistant", "grasp"),
        (release_id, "assistant", "release"),
    ];
    let start = events.iter().find(|e| e.kind.name() == "take_start").unwrap();
    let stop = events.iter().find(|e| e.kind.name() == "take_stop").unwrap();
    assert_eq!(
        (origin_role(&start.origin), origin_role(&stop.origin)),
        ("controller", "controller")
    );
    let mut last_ns = start.host_ns;
    for (id, origin, kind) in expect {
        let e = find(id);
        assert_eq!((origin_role(&e.origin), e.kind.name()), (origin, kind), "{e:?}");
        assert!(e.host_ns >= last_ns && e.host_ns <= stop.host_ns, "{e:?} out of order");
        last_ns = e.host_ns;
    }
    assert_eq!(find(grasp_id).kind, EventKind::Grasp { hand: Hand::Left, object_id: "cup".into() });
    let shown: Vec<_> = events.iter().filter(|e| e.kind.name() == "instruction_shown").collect();
    assert_eq!(shown.len(), 1);
    assert_eq!(shown[0].kind, EventKind::InstructionShown(instructions()[0].clone()));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_acceptance_3_tokens_and_roles_are_enforced() {
    assert!(DaemonConfig::default().bind.ip().is_loopback());
    let dir = tempfile::tempdir().unwrap();
    let d = start(dir.path()).await;
    assert_eq!(d.addr.ip().to_string(), "127.0.0.1");
    assert_eq!(connect(d.addr, None).await.err(), Some(401));
    assert_eq!(connect(d.addr, Some("0".repeat(64).as_str())).await.err(), Some(401));
    let wrong_role_prefix = &d.tokens.controller[..63];
    assert_eq!(connect(d.addr, Some(wrong_role_prefix)).await.err(), Some(401));
    // Browser form: the token in the query.
    let url = format!("ws://{}/?token={}", d.addr, d.tokens.actor);
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    assert!(matches!(next(&mut ws).await, ServerMessage::Welcome { role: Role::Actor, .. }));

    let mut asst = console(d.addr, &d.tokens, Role::Assistant).await;
    let start = ClientBody::StartTake { name: "x".into() };
    let r = send(&mut asst, ClientMessage::new(1, "asst", start.clone())).await;
    assert_eq!(error_code(&r), ErrorCode::Forbidden);
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let (_, _, take_id) = acked(&send(&mut ctl, ClientMessage::new(1, "ctl", start)).await);
    let grasp = ClientBody::Grasp { hand: Hand::Right, object_id: "box".into() };
    let r = send(&mut ws, ClientMessage::new(1, "actor", grasp.clone())).await;
    assert_eq!(error_code(&r), ErrorCode::Forbidden);
    let r = send(&mut ctl, ClientMessage::new(2, "ctl", grasp)).await;
    assert_eq!(error_code(&r), ErrorCode::Forbidden);
    let r = send(&mut ws, ClientMessage::new(2, "actor", ClientBody::StopTake)).await;
    assert_eq!(error_code(&r), ErrorCode::Forbidden);
    acked(&send(&mut ctl, ClientMessage::new(3, "ctl", ClientBody::StopTake)).await);
    d.stop.send(()).unwrap();
    d.task.await.unwrap();
    let events = TakeReader::open(dir.path().join(take_id.unwrap())).unwrap().events().unwrap();
    assert!(!events.iter().any(|e| e.kind.name() == "grasp"), "a refused grasp was recorded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_acceptance_4_bad_input_gets_errors_and_recording_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = start(dir.path()).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let (_, _, take_id) = acked(
        &send(&mut ctl, ClientMessage::new(1, "ctl", ClientBody::StartTake { name: "bad".into() }))
            .await,
    );
    let before = wait_written(&mut ctl, 24).await;
    let bad = [
        ("{\"v\":1, nope".to_string(), ErrorCode::BadJson),
        (
            r#"{"v":1,"id":2,"client":"ctl","body":{"type":"teleport"}}"#.to_string(),
            ErrorCode::UnknownMessage,
        ),
        (
            format!(
                r#"{{"v":1,"id":3,"client":"ctl","body":{{"type":"start_take","name":"{}"}}}}"#,
                "y".repeat(MAX_CLIENT_MESSAGE_BYTES + 10)
            ),
            ErrorCode::TooLarge,
        ),
        (
            r#"{"v":2,"id":4,"client":"ctl","body":{"type":"ping"}}"#.to_string(),
            ErrorCode::WrongVersion,
        ),
    ];
    for (text, code) in bad {
        let r = send_raw(&mut ctl, text).await;
        assert_eq!(error_code(&r), code);
    }
    // A hint with no take is refused as no_take; here a take runs, so it is recorded.
    acked(&send(&mut ctl, ClientMessage::new(5, "ctl", ClientBody::Ping)).await);
    let after = wait_written(&mut ctl, before + 48).await;
    assert!(after > before);
    acked(&send(&mut ctl, ClientMessage::new(6, "ctl", ClientBody::StopTake)).await);
    let hint = ClientBody::LocomotionHint { direction: LocomotionDirection::Stop };
    let r = send(&mut ctl, ClientMessage::new(7, "ctl", hint)).await;
    assert_eq!(error_code(&r), ErrorCode::NoTake);
    d.stop.send(()).unwrap();
    d.task.await.unwrap();
    let reader = TakeReader::open(dir.path().join(take_id.unwrap())).unwrap();
    let n = check_streams(&reader);
    assert!(n as u64 >= after, "{n} frames, {after} written before the stop");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_duplicate_resend_after_reconnect_is_recorded_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = start(dir.path()).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let (_, _, take_id) = acked(
        &send(&mut ctl, ClientMessage::new(1, "ctl", ClientBody::StartTake { name: "dup".into() }))
            .await,
    );
    let grasp = ClientMessage::new(
        41,
        "assistant-tablet",
        ClientBody::Grasp { hand: Hand::Right, object_id: "mug".into() },
    );
    let mut asst = console(d.addr, &d.tokens, Role::Assistant).await;
    let (dup, first_id, _) = acked(&send(&mut asst, grasp.clone()).await);
    assert!(!dup);
    asst.close(None).await.unwrap();
    drop(asst);
    let mut asst = console(d.addr, &d.tokens, Role::Assistant).await;
    let (dup, again_id, _) = acked(&send(&mut asst, grasp.clone()).await);
    assert!(dup, "the resend is a duplicate");
    assert_eq!(again_id, first_id);
    // Same message id from another client is a different message.
    let other = ClientMessage { client: "assistant-2".into(), ..grasp };
    let (dup, other_id, _) = acked(&send(&mut asst, other).await);
    assert!(!dup);
    assert_ne!(other_id, first_id);
    acked(&send(&mut ctl, ClientMessage::new(2, "ctl", ClientBody::StopTake)).await);
    d.stop.send(()).unwrap();
    d.task.await.unwrap();
    let events = TakeReader::open(dir.path().join(take_id.unwrap())).unwrap().events().unwrap();
    let grasps: Vec<_> = events.iter().filter(|e| e.kind.name() == "grasp").collect();
    assert_eq!(grasps.len(), 2, "{grasps:?}");
    assert_eq!(grasps.iter().filter(|e| Some(e.id) == first_id).count(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_live_consumers_see_frames_with_or_without_a_take() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: "synthetic:240".into(),
        headset: "none".into(),
        ..DaemonConfig::default()
    };
    let daemon = Daemon::start(cfg).await.unwrap();
    let mut live = daemon.subscribe_live();
    let mut numbers = Vec::new();
    while numbers.len() < 20 {
        let item = tokio::time::timeout(WAIT, live.recv()).await.unwrap().unwrap();
        if let lingo_capture::source::runner::SourceOutput::Vicon(f) = item.as_ref() {
            numbers.push(f.frame_number);
        }
    }
    for w in numbers.windows(2) {
        assert_eq!(w[1], w[0] + 1);
    }
    let report = daemon.run(async {}).await.unwrap();
    assert!(report.takes.is_empty(), "no take was started");
    assert!(report.sources[0].received >= 20);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_finite_synthetic_take_holds_rate_times_seconds() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        markers: "synthetic:200".into(),
        synthetic_seconds: Some(0.5),
        auto_take: Some("finite".into()),
        exit_when_sources_end: true,
        ..DaemonConfig::default()
    };
    let daemon = Daemon::start(cfg).await.unwrap();
    let report = daemon.run(std::future::pending()).await.unwrap();
    assert_eq!(report.takes.len(), 1);
    let reader = TakeReader::open(&report.takes[0].dir).unwrap();
    // 200 Hz x 0.5 s and 90 Hz x 0.5 s, every one recorded (the take starts before the sources).
    assert_eq!(reader.vicon_frames().unwrap().len(), 100);
    assert_eq!(reader.headset_samples().unwrap().len(), 45);
    check_streams(&reader);
    let events = reader.events().unwrap();
    let ups: Vec<_> = events.iter().filter(|e| e.kind.name() == "source_up").collect();
    assert_eq!(ups.len(), 2, "both sources came up inside the take");
    for e in ups {
        assert_ne!(e.origin, "daemon", "a source event carries the source's name");
    }
}

// issue 15 item 15: the marker source has no default (a forgotten one recorded synthetic
// markers into the real takes directory); the daemon refuses to start and names the choices
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_daemon_without_a_marker_source_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = DaemonConfig {
        takes_dir: dir.path().to_path_buf(),
        headset: "none".into(),
        auto_take: Some("forgot".into()),
        ..DaemonConfig::default()
    };
    let started = tokio::time::timeout(WAIT, Daemon::start(cfg)).await.unwrap();
    let err = match started {
        Ok(d) => {
            let _ = d.run(async {}).await;
            panic!("a daemon with no marker source started");
        }
        Err(e) => e.to_string(),
    };
    for choice in ["sim", "synthetic:HZ", "csm:F", "c3d:F", "replay:TAKE", "vicon:HOST"] {
        assert!(err.contains(choice), "the error names {choice}: {err}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}

// issue 15 item 10: a message over 1 MiB dropped the connection (close 1006, no reply); it gets
// a too_large error, and the same connection goes on answering
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ctl_a_2_mib_message_gets_too_large_and_the_connection_stays_open() {
    let dir = tempfile::tempdir().unwrap();
    let d = start(dir.path()).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let big = format!(
        r#"{{"v":1,"id":1,"client":"ctl","body":{{"type":"start_take","name":"{}"}}}}"#,
        "z".repeat(2 << 20)
    );
    let r = send_raw(&mut ctl, big.clone()).await;
    assert_eq!(error_code(&r), ErrorCode::TooLarge, "{r:?}");
    // The same as a binary message, then one over the WebSocket layer's default frame limit.
    for m in [Message::binary(big.into_bytes()), Message::text("x".repeat(17 << 20))] {
        ctl.send(m).await.unwrap();
        let r = send_raw(&mut ctl, "{".into()).await;
        assert_eq!(error_code(&r), ErrorCode::TooLarge, "{r:?}");
        let r = tokio::time::timeout(WAIT, async {
            loop {
                if let m @ ServerMessage::Error { .. } = next(&mut ctl).await {
                    return m;
                }
            }
        })
        .await
        .unwrap();
        assert_eq!(error_code(&r), ErrorCode::BadJson, "the reply to the next message");
    }
    let (duplicate, _, _) =
        acked(&send(&mut ctl, ClientMessage::new(2, "ctl", ClientBody::Ping)).await);
    assert!(!duplicate, "the ping after the oversize messages is answered");
    d.stop.send(()).unwrap();
    d.task.await.unwrap();
}
