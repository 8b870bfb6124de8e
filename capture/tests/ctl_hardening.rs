//! The control server against hostile or unlucky clients (issue 15 items 1, 8 and 9): the
//! duplicate table keyed by authenticated role, bounded, and refilled after a restart; a slow
//! take stop that leaves the runtime answering; half-open sockets closed at the handshake
//! deadline and connections capped per role.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap; helpers outside #[test] fns need this

use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use lingo_capture::control::dedupe::{ANSWERED_CAPACITY, origin_role};
use lingo_capture::control::{ServerLimits, Tokens};
use lingo_capture::daemon::{Daemon, DaemonConfig, DaemonReport};
use lingo_capture::session::Session;
use lingo_capture::take::TakeReader;
use lingo_schemas::{ClientBody, ClientMessage, ErrorCode, EventKind, Hand, Role, ServerMessage};
use tokio::io::AsyncReadExt;
use tokio::net::TcpStream;
use tokio::sync::oneshot;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

type Ws = WebSocketStream<MaybeTlsStream<TcpStream>>;

/// Longest wait for one server message; generous for a loaded 2-core machine.
const WAIT: Duration = Duration::from_secs(10);

struct Running {
    addr: SocketAddr,
    tokens: Tokens,
    session: Arc<Mutex<Session>>,
    stop: oneshot::Sender<()>,
    task: tokio::task::JoinHandle<DaemonReport>,
}

impl Running {
    async fn stop(self) -> DaemonReport {
        self.stop.send(()).unwrap();
        self.task.await.unwrap()
    }

    fn session(&self) -> std::sync::MutexGuard<'_, Session> {
        self.session.lock().unwrap()
    }
}

async fn start_with(takes: &Path, adjust: impl FnOnce(&mut DaemonConfig)) -> Running {
    let mut cfg = DaemonConfig {
        takes_dir: takes.to_path_buf(),
        markers: "synthetic:240".into(),
        headset: "none".into(),
        ..DaemonConfig::default()
    };
    adjust(&mut cfg);
    let daemon = Daemon::start(cfg).await.unwrap();
    let addr = daemon.addr();
    let tokens = Tokens::read_dir(daemon.token_dir()).unwrap();
    let session = daemon.session();
    let (stop, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        daemon
            .run(async {
                let _ = rx.await;
            })
            .await
            .unwrap()
    });
    Running { addr, tokens, session, stop, task }
}

async fn connect(addr: SocketAddr, token: &str) -> Result<Ws, u16> {
    let mut req = format!("ws://{addr}/").into_client_request().unwrap();
    req.headers_mut()
        .insert("Authorization", HeaderValue::from_str(&format!("Bearer {token}")).unwrap());
    match tokio_tungstenite::connect_async(req).await {
        Ok((ws, _)) => Ok(ws),
        Err(tokio_tungstenite::tungstenite::Error::Http(resp)) => Err(resp.status().as_u16()),
        Err(e) => panic!("unexpected connect error {e}"),
    }
}

async fn next_within(ws: &mut Ws, wait: Duration) -> Option<ServerMessage> {
    let deadline = Instant::now() + wait;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let msg = tokio::time::timeout(left, ws.next()).await.ok()?.unwrap();
        if let Message::Text(t) = msg.unwrap() {
            return Some(serde_json::from_str(t.as_str()).unwrap());
        }
    }
}

async fn next(ws: &mut Ws) -> ServerMessage {
    next_within(ws, WAIT).await.expect("server silent")
}

async fn console(addr: SocketAddr, tokens: &Tokens, role: Role) -> Ws {
    let mut ws = connect(addr, tokens.token(role)).await.unwrap();
    match next(&mut ws).await {
        ServerMessage::Welcome { role: r, .. } => assert_eq!(r, role),
        other => panic!("expected welcome, got {other:?}"),
    }
    ws
}

/// The ack or error replying to message `id`, skipping pushed messages.
async fn reply_to(ws: &mut Ws, id: u64) -> ServerMessage {
    for _ in 0..1000 {
        match next(ws).await {
            m @ ServerMessage::Ack { id: i, .. } if i == id => return m,
            m @ ServerMessage::Error { id: Some(i), .. } if i == id => return m,
            _ => {}
        }
    }
    panic!("no reply to {id}");
}

async fn send(ws: &mut Ws, msg: ClientMessage) -> ServerMessage {
    let id = msg.id;
    ws.send(Message::text(serde_json::to_string(&msg).unwrap())).await.unwrap();
    reply_to(ws, id).await
}

/// (duplicate, event id, take id) of an ack; panics on an error.
fn acked(reply: &ServerMessage) -> (bool, Option<u64>, Option<String>) {
    match reply {
        ServerMessage::Ack { duplicate, event_id, take_id, .. } => {
            (*duplicate, *event_id, take_id.clone())
        }
        other => panic!("expected an ack, got {other:?}"),
    }
}

fn grasp(id: u64, client: &str) -> ClientMessage {
    ClientMessage::new(id, client, ClientBody::Grasp { hand: Hand::Left, object_id: "cup".into() })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_assistant_spoofing_the_controllers_ids_cannot_make_its_stop_a_duplicate() {
    // issue 15 item 9: the table was keyed on (client, id) before the role check
    let dir = tempfile::tempdir().unwrap();
    let d = start_with(dir.path(), |_| {}).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let mut asst = console(d.addr, &d.tokens, Role::Assistant).await;
    let start = ClientMessage::new(1, "ctl", ClientBody::StartTake { name: "spoof".into() });
    let (_, _, take_id) = acked(&send(&mut ctl, start).await);
    let take_id = take_id.unwrap();
    // The assistant sends the controller's next (client, id) first, as a ping and as a stop.
    acked(&send(&mut asst, ClientMessage::new(2, "ctl", ClientBody::Ping)).await);
    let forbidden = send(&mut asst, ClientMessage::new(2, "ctl", ClientBody::StopTake)).await;
    assert!(
        matches!(forbidden, ServerMessage::Error { code: ErrorCode::Forbidden, .. }),
        "{forbidden:?}"
    );
    let stop = send(&mut ctl, ClientMessage::new(2, "ctl", ClientBody::StopTake)).await;
    let (duplicate, _, stopped) = acked(&stop);
    assert!(!duplicate, "the controller's stop acted");
    assert_eq!(stopped.as_deref(), Some(take_id.as_str()));
    assert!(d.session().running_take().is_none(), "the take stopped");
    let report = d.stop().await;
    assert_eq!(report.takes.len(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn long_client_ids_are_refused_and_pings_do_not_grow_the_answered_table() {
    // issue 15 item 9: 3,000 pings with 15 KB client ids grew the daemon by about 50 MB
    let dir = tempfile::tempdir().unwrap();
    let d = start_with(dir.path(), |_| {}).await;
    let mut actor = console(d.addr, &d.tokens, Role::Actor).await;
    let before = d.session().answered_len();
    const PINGS: u64 = 3_000;
    const CHUNK: u64 = 100;
    // Sent in pipelined chunks, each chunk's replies read before the next: one round trip per
    // ping would take longer, and unread replies must not fill the socket buffers.
    let mut refused = 0;
    for chunk in 0..PINGS / CHUNK {
        let ids = chunk * CHUNK..(chunk + 1) * CHUNK;
        for k in ids.clone() {
            let client = format!("{k:05}{}", "x".repeat(15 * 1024));
            let msg = ClientMessage::new(k, client, ClientBody::Ping);
            actor.feed(Message::text(serde_json::to_string(&msg).unwrap())).await.unwrap();
        }
        actor.flush().await.unwrap();
        for k in ids {
            match reply_to(&mut actor, k).await {
                ServerMessage::Error { code: ErrorCode::BadRequest, message, .. } => {
                    assert!(message.contains("client id"), "{message}");
                    refused += 1;
                }
                other => panic!("a 15 KB client id was accepted: {other:?}"),
            }
        }
    }
    assert_eq!(refused, PINGS);
    // Pings with short, distinct client ids are answered and not remembered (they do nothing).
    for chunk in 0..PINGS / CHUNK {
        let ids = chunk * CHUNK..(chunk + 1) * CHUNK;
        for k in ids.clone() {
            let msg = ClientMessage::new(k, format!("actor-{k}"), ClientBody::Ping);
            actor.feed(Message::text(serde_json::to_string(&msg).unwrap())).await.unwrap();
        }
        actor.flush().await.unwrap();
        for k in ids {
            acked(&reply_to(&mut actor, k).await);
        }
    }
    let after = d.session().answered_len();
    assert_eq!(after, before, "pings are not remembered");
    assert!(after <= ANSWERED_CAPACITY);
    d.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarted_daemon_answers_a_resent_mark_from_the_event_log() {
    // issue 15 item 9: a resend after a restart recorded the mark a second time
    let dir = tempfile::tempdir().unwrap();
    let first = start_with(dir.path(), |c| c.auto_take = Some("first".into())).await;
    let mut asst = console(first.addr, &first.tokens, Role::Assistant).await;
    let (dup, event_id, _) = acked(&send(&mut asst, grasp(7, "assistant-tablet")).await);
    assert!(!dup);
    drop(asst);
    // The daemon ends (its take is in the log) before the console saw the ack, say.
    let report = first.stop().await;
    let first_take = report.takes[0].dir.clone();

    let second = start_with(dir.path(), |c| c.auto_take = Some("second".into())).await;
    let mut asst = console(second.addr, &second.tokens, Role::Assistant).await;
    let (dup, again, _) = acked(&send(&mut asst, grasp(7, "assistant-tablet")).await);
    assert!(dup, "the resend is answered as a duplicate");
    assert_eq!(again, event_id, "with the event the first daemon recorded");
    // Another role with the same client and message ids is another message.
    let mut ctl = console(second.addr, &second.tokens, Role::Controller).await;
    let hint = ClientMessage::new(
        7,
        "assistant-tablet",
        ClientBody::LocomotionHint { direction: lingo_schemas::LocomotionDirection::Stop },
    );
    assert!(!acked(&send(&mut ctl, hint).await).0);
    // The next message of the same console acts.
    let (dup, next_id, _) = acked(&send(&mut asst, grasp(8, "assistant-tablet")).await);
    assert!(!dup && next_id.is_some());
    drop((asst, ctl));
    let report = second.stop().await;

    let grasps = |dir: &Path| -> Vec<lingo_schemas::SessionEvent> {
        let events = TakeReader::open(dir).unwrap().events().unwrap();
        events.into_iter().filter(|e| matches!(e.kind, EventKind::Grasp { .. })).collect()
    };
    let one = grasps(&first_take);
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].origin, "assistant/assistant-tablet/7");
    let two = grasps(&report.takes[0].dir);
    assert_eq!(two.len(), 1, "only message 8 recorded a grasp in the second take: {two:?}");
    assert_eq!(origin_role(&two[0].origin), "assistant");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_stop_leaves_the_runtime_answering() {
    // issue 15 item 8: stop_take joined the writer holding the session's std Mutex on a worker
    // With that bug every worker ends up blocked and this test's awaits never return, so a
    // watchdog thread (outside the runtime) fails the test process after a bound instead.
    let (done, watchdog) = std::sync::mpsc::channel::<()>();
    std::thread::spawn(move || {
        let waited = watchdog.recv_timeout(Duration::from_secs(60));
        if waited == Err(std::sync::mpsc::RecvTimeoutError::Timeout) {
            eprintln!("a_slow_stop_leaves_the_runtime_answering: the runtime stopped answering");
            std::process::abort();
        }
    });
    let dir = tempfile::tempdir().unwrap();
    let d = start_with(dir.path(), |_| {}).await;
    let mut ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let start = ClientMessage::new(1, "ctl", ClientBody::StartTake { name: "slow".into() });
    acked(&send(&mut ctl, start).await);
    // A stalled disk: the writer blocks in its next write, so the stop's final flush and the
    // join wait until it is resumed.
    let pause = d.session().writer_pause().unwrap();
    pause.pause();
    let since = Instant::now();
    while !pause.is_blocked() {
        assert!(since.elapsed() < WAIT, "the writer never reached a write");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let stop = ClientMessage::new(2, "ctl", ClientBody::StopTake);
    ctl.send(Message::text(serde_json::to_string(&stop).unwrap())).await.unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;

    // Meanwhile a console connects, is welcomed, gets its ping answered and status flowing.
    let t0 = Instant::now();
    let mut actor = console(d.addr, &d.tokens, Role::Actor).await;
    acked(&send(&mut actor, ClientMessage::new(1, "actor", ClientBody::Ping)).await);
    let answered_in = t0.elapsed();
    let mut statuses = 0;
    while statuses < 3 {
        if let ServerMessage::Status(_) = next(&mut actor).await {
            statuses += 1;
        }
    }
    assert!(answered_in < Duration::from_secs(5), "ping answered after {answered_in:?}");
    assert!(pause.is_blocked(), "the stop is still waiting on the writer");
    // The stop has not been acknowledged while the writer is stalled.
    while let Some(m) = next_within(&mut ctl, Duration::from_millis(100)).await {
        assert!(!matches!(m, ServerMessage::Ack { id: 2, .. }), "stop acked while stalled");
    }
    pause.resume();
    let (_, _, take_id) = acked(&reply_to(&mut ctl, 2).await);
    assert!(take_id.is_some());
    let report = d.stop().await;
    assert_eq!(report.takes.len(), 1);
    assert!(TakeReader::open(&report.takes[0].dir).unwrap().manifest().stop_unix_ns.is_some());
    let _ = done.send(());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn half_open_sockets_are_closed_at_the_deadline_and_roles_capped() {
    // issue 15 item 1: no handshake deadline and no connection cap
    let dir = tempfile::tempdir().unwrap();
    let limits = ServerLimits {
        handshake_timeout_ms: 300,
        max_connections: 8,
        max_handshaking: 4,
        max_per_role: 1,
    };
    let d = start_with(dir.path(), |c| c.server = limits.clone()).await;
    let t0 = Instant::now();
    let mut silent = Vec::new();
    for _ in 0..12 {
        silent.push(TcpStream::connect(d.addr).await.unwrap());
    }
    // Every silent socket is closed by the server: over the cap at once, the others at the
    // deadline.
    for s in &mut silent {
        let mut buf = [0u8; 64];
        let read = tokio::time::timeout(WAIT, s.read(&mut buf)).await.expect("socket left open");
        assert!(matches!(read, Ok(0) | Err(_)), "{read:?}");
    }
    let closed_in = t0.elapsed();
    assert!(closed_in < Duration::from_secs(5), "{closed_in:?}");
    // The server serves consoles again, one per role.
    let _ctl = console(d.addr, &d.tokens, Role::Controller).await;
    let second = connect(d.addr, d.tokens.token(Role::Controller)).await;
    assert_eq!(second.err(), Some(503), "a second controller is over the role's cap");
    let mut actor = console(d.addr, &d.tokens, Role::Actor).await;
    acked(&send(&mut actor, ClientMessage::new(1, "actor", ClientBody::Ping)).await);
    d.stop().await;
}
