//! The consoles against a real capture daemon started by each test (synthetic sources and a
//! scripted plan), driven through egui_kittest: clicks and keys must give the right protocol
//! messages and recorded events, server events must change what each console shows, a cut
//! connection must still deliver every event exactly once, and a wrong token must show a
//! clear message.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use egui::Key;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use lingo_capture::control::dedupe::origin_role;
use lingo_capture::daemon::{Daemon, DaemonConfig, DaemonReport};
use lingo_capture::take::TakeReader;
use lingo_consoles::client::{Client, ClientConfig, TokenSource};
use lingo_consoles::{Connection, Console};
use lingo_schemas::{
    ClientBody, CorrectionAction, EventKind, Hand, Instruction, LocomotionDirection, Role,
    SessionEvent,
};

/// Longest wait for a condition before the test fails (a hang guard, not a speed check).
const PATIENCE: Duration = Duration::from_secs(30);

fn instructions() -> Vec<Instruction> {
    ["walk to the sofa", "sit down on the sofa", "stand up", "pick up the cup"]
        .iter()
        .enumerate()
        .map(|(k, t)| Instruction {
            index: k as u32,
            text: (*t).into(),
            motion_type: "walk_forward".into(),
            target_object: None,
            goal: Some([k as f64, 0.0, 1.0]),
        })
        .collect()
}

struct Running {
    rt: tokio::runtime::Runtime,
    addr: SocketAddr,
    token_file: PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<DaemonReport>>,
}

impl Running {
    fn start(takes: &Path) -> Running {
        Running::start_with(takes, |_| {})
    }

    /// A daemon whose config `adjust` may change (bind address, automatic take); binding is
    /// retried while a stopped daemon's port is still being released.
    fn start_with(takes: &Path, adjust: impl FnOnce(&mut DaemonConfig)) -> Running {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        std::fs::create_dir_all(takes).unwrap();
        let plan = takes.join("plan.json");
        std::fs::write(&plan, serde_json::to_string(&instructions()).unwrap()).unwrap();
        let mut cfg = DaemonConfig {
            takes_dir: takes.to_path_buf(),
            markers: "synthetic:120".into(),
            headset: "synthetic".into(),
            planner: Some(plan),
            ..DaemonConfig::default()
        };
        adjust(&mut cfg);
        let since = Instant::now();
        let daemon = loop {
            match rt.block_on(Daemon::start(cfg.clone())) {
                Ok(d) => break d,
                Err(e) if since.elapsed() < PATIENCE => {
                    eprintln!("daemon start: {e}; retrying");
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(e) => panic!("daemon start: {e}"),
            }
        };
        let (addr, token_file) = (daemon.addr(), daemon.token_dir().to_path_buf());
        let (stop, rx) = tokio::sync::oneshot::channel::<()>();
        let task = rt.spawn(async move {
            daemon
                .run(async {
                    let _ = rx.await;
                })
                .await
                .unwrap()
        });
        Running { rt, addr, token_file, stop: Some(stop), task: Some(task) }
    }

    fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Stops the daemon (stopping a running take) and returns its report.
    fn stop_daemon(mut self) -> DaemonReport {
        let _ = self.stop.take().unwrap().send(());
        self.rt.block_on(self.task.take().unwrap()).unwrap()
    }

    /// Stops the daemon and returns the events of its one recorded take.
    fn finish(self) -> Vec<SessionEvent> {
        let report = self.stop_daemon();
        assert_eq!(report.takes.len(), 1, "one take recorded");
        TakeReader::open(&report.takes[0].dir).unwrap().events().unwrap()
    }
}

fn config(url: &str, token: TokenSource, role: Role) -> ClientConfig {
    let mut cfg = ClientConfig::new(url, token, role);
    cfg.backoff_max = Duration::from_millis(300);
    cfg.silence_timeout = Duration::from_millis(600);
    cfg
}

fn console(cfg: ClientConfig) -> Harness<'static, Console> {
    let role = cfg.role;
    let spec = lingo_scene::builtin::spec("living_room").unwrap();
    let c = Console::new(role, Some(Client::start(cfg).unwrap()), Some(spec));
    Harness::builder()
        .with_size(egui::vec2(1280.0, 720.0))
        .build_ui_state(|ui, c: &mut Console| c.ui(ui), c)
}

/// Steps the harnesses until `done` holds for the first one (all keep polling their clients).
fn wait_until(
    hs: &mut [&mut Harness<'static, Console>],
    what: &str,
    mut done: impl FnMut(&Harness<'static, Console>) -> bool,
) {
    let start = Instant::now();
    loop {
        for h in hs.iter_mut() {
            h.step();
        }
        if done(hs[0]) {
            return;
        }
        assert!(start.elapsed() < PATIENCE, "gave up waiting for: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn connected(h: &Harness<'static, Console>) -> bool {
    h.state().model.connection == Connection::Connected
}

fn settled(h: &Harness<'static, Console>) -> bool {
    h.state().client().is_some_and(|c| c.unacknowledged() == 0)
}

fn kinds(events: &[SessionEvent], name: &str) -> Vec<SessionEvent> {
    events.iter().filter(|e| e.kind.name() == name).cloned().collect()
}

#[test]
fn three_consoles_run_a_take_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let d = Running::start(&dir.path().join("takes"));
    let tokens = TokenSource::File(d.token_file.clone());
    let mut ctl = console(config(&d.url(), tokens.clone(), Role::Controller));
    let mut asst = console(config(&d.url(), tokens.clone(), Role::Assistant));
    let mut actor = console(config(&d.url(), tokens, Role::Actor));
    for h in [&mut ctl, &mut asst, &mut actor] {
        wait_until(&mut [h], "connected", connected);
    }
    // The connection state is on screen.
    assert!(actor.query_by_label_contains("connected").is_some());

    // Controller: a named take by click.
    ctl.state_mut().view.take_name = "e2e".into();
    ctl.get_by_label("Start take").click();
    wait_until(&mut [&mut actor, &mut ctl, &mut asst], "actor sees the take", |h| {
        h.state().model.take_id().is_some()
    });

    // Three advances: two by key, one by the button; the actor shows each at once.
    let plan = instructions();
    for (k, instr) in plan.iter().take(3).enumerate() {
        if k == 1 {
            ctl.get_by_label("Next instruction").click();
        } else {
            ctl.key_press(Key::N);
        }
        wait_until(&mut [&mut actor, &mut ctl, &mut asst], "actor shows the instruction", |h| {
            h.query_by_label(&instr.text).is_some()
        });
        assert!(
            actor.query_by_label_contains(&format!("Step {}", k + 1)).is_some(),
            "progress shows step {}",
            k + 1
        );
        // The next step is on the actor's screen too.
        let next = &plan[k + 1].text;
        assert!(actor.query_by_label(&format!("Next: {next}")).is_some(), "next step {next}");
    }
    // A locomotion hint by arrow key reaches the actor's screen.
    ctl.key_press(Key::ArrowRight);
    wait_until(&mut [&mut actor, &mut ctl, &mut asst], "actor shows the hint", |h| {
        h.query_by_label_contains("walk to the right").is_some()
    });

    // Assistant: grasp and release with the left hand's keys, then undo the release.
    asst.key_press(Key::Q);
    wait_until(&mut [&mut asst, &mut ctl, &mut actor], "grasp shown", |h| {
        h.state().model.held[0].is_some()
    });
    let object = asst.state().model.held[0].clone().unwrap();
    assert!(asst.query_by_label(&format!("holds: {object}")).is_some());
    asst.key_press(Key::A);
    wait_until(&mut [&mut asst, &mut ctl, &mut actor], "release shown", |h| {
        h.state().model.held[0].is_none() && settled(h)
    });
    wait_until(&mut [&mut asst, &mut ctl, &mut actor], "undo offered", |h| {
        h.query_by_label_contains("Undo release").is_some()
    });
    asst.key_press(Key::Backspace);
    wait_until(&mut [&mut asst, &mut ctl, &mut actor], "undo shown", |h| {
        h.state().model.held[0].as_deref() == Some(object.as_str()) && settled(h)
    });

    // Stop by key.
    ctl.key_press(Key::F8);
    wait_until(&mut [&mut ctl, &mut asst, &mut actor], "take stopped", |h| {
        settled(h) && h.state().model.take_id().is_none()
    });

    // What the consoles sent, message by message.
    let sent: Vec<ClientBody> = ctl.state().sent.iter().map(|(_, b)| b.clone()).collect();
    assert_eq!(
        sent,
        vec![
            ClientBody::StartTake { name: "e2e".into() },
            ClientBody::Advance,
            ClientBody::Advance,
            ClientBody::Advance,
            ClientBody::LocomotionHint { direction: LocomotionDirection::Right },
            ClientBody::StopTake,
        ]
    );
    let asent: Vec<ClientBody> = asst.state().sent.iter().map(|(_, b)| b.clone()).collect();
    assert_eq!(asent.len(), 3);
    assert_eq!(asent[0], ClientBody::Grasp { hand: Hand::Left, object_id: object.clone() });
    assert_eq!(asent[1], ClientBody::Release { hand: Hand::Left, object_id: object.clone() });
    assert!(matches!(asent[2], ClientBody::Correction { action: CorrectionAction::Undo, .. }));
    drop((ctl, asst, actor));

    // What the take holds.
    let events = d.finish();
    let start = kinds(&events, "take_start");
    assert_eq!(start.len(), 1);
    assert!(matches!(&start[0].kind, EventKind::TakeStart { name, .. } if name == "e2e"));
    assert_eq!(origin_role(&start[0].origin), "controller");
    let advanced: Vec<String> = kinds(&events, "instruction_advanced")
        .into_iter()
        .map(|e| match e.kind {
            EventKind::InstructionAdvanced(i) => i.text,
            _ => unreachable!(),
        })
        .collect();
    let expected: Vec<String> = plan.iter().take(3).map(|i| i.text.clone()).collect();
    assert_eq!(advanced, expected);
    assert_eq!(kinds(&events, "instruction_shown").len(), 3);
    let hints = kinds(&events, "locomotion_hint");
    assert_eq!(hints.len(), 1);
    assert!(matches!(
        hints[0].kind,
        EventKind::LocomotionHint { direction: LocomotionDirection::Right }
    ));
    let grasps = kinds(&events, "grasp");
    let releases = kinds(&events, "release");
    assert_eq!((grasps.len(), releases.len()), (1, 1));
    assert_eq!(grasps[0].kind, EventKind::Grasp { hand: Hand::Left, object_id: object.clone() });
    assert_eq!(origin_role(&grasps[0].origin), "assistant");
    assert_eq!(releases[0].kind, EventKind::Release { hand: Hand::Left, object_id: object });
    // The undo is a correction naming the release, which stays recorded.
    let corrections = kinds(&events, "correction");
    assert_eq!(corrections.len(), 1);
    assert_eq!(
        corrections[0].kind,
        EventKind::Correction { corrects: releases[0].id, action: CorrectionAction::Undo }
    );
    assert_eq!(kinds(&events, "take_stop").len(), 1);
}

/// A TCP relay between a console and the daemon that the test can cut, or mute (keep reading
/// the server but drop what it says, so acknowledgements are lost).
struct Relay {
    addr: SocketAddr,
    conns: Conns,
}

/// Relayed sockets with the mute flag of their connection.
type Conns = Arc<Mutex<Vec<(TcpStream, Arc<AtomicBool>)>>>;

impl Relay {
    fn start(upstream: SocketAddr) -> Relay {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let conns: Conns = Arc::default();
        let list = conns.clone();
        std::thread::spawn(move || {
            for client in listener.incoming() {
                let Ok(client) = client else { continue };
                let Ok(server) = TcpStream::connect(upstream) else { continue };
                let mute = Arc::new(AtomicBool::new(false));
                list.lock().unwrap().push((client.try_clone().unwrap(), mute.clone()));
                list.lock().unwrap().push((server.try_clone().unwrap(), mute.clone()));
                let (c2, s2) = (client.try_clone().unwrap(), server.try_clone().unwrap());
                std::thread::spawn(move || pump(client, server, None));
                std::thread::spawn(move || pump(s2, c2, Some(mute)));
            }
        });
        Relay { addr, conns }
    }

    fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// Closes every relayed connection now.
    fn cut(&self) {
        for (s, _) in self.conns.lock().unwrap().drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
    }

    /// From now on, drops what the server says on the current connections (new ones are
    /// relayed normally).
    fn mute_current(&self) {
        for (_, m) in self.conns.lock().unwrap().iter() {
            m.store(true, Ordering::SeqCst);
        }
    }
}

fn pump(mut from: TcpStream, mut to: TcpStream, mute: Option<Arc<AtomicBool>>) {
    let mut buf = [0u8; 8192];
    loop {
        let n = match from.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => n,
        };
        if mute.as_ref().is_some_and(|m| m.load(Ordering::SeqCst)) {
            continue;
        }
        if to.write_all(&buf[..n]).is_err() {
            break;
        }
    }
    let _ = to.shutdown(Shutdown::Both);
    let _ = from.shutdown(Shutdown::Both);
}

#[test]
fn cut_and_muted_connections_still_deliver_every_mark_exactly_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = Running::start(&dir.path().join("takes"));
    let relay = Relay::start(d.addr);
    let tokens = TokenSource::File(d.token_file.clone());
    let mut ctl = console(config(&d.url(), tokens.clone(), Role::Controller));
    let mut asst = console(config(&relay.url(), tokens, Role::Assistant));
    wait_until(&mut [&mut ctl, &mut asst], "controller connected", connected);
    wait_until(&mut [&mut asst, &mut ctl], "assistant connected", connected);
    ctl.key_press(Key::F5);
    wait_until(&mut [&mut asst, &mut ctl], "take seen by the assistant", |h| {
        h.state().model.take_id().is_some()
    });

    // 1. The server records the grasp but its ack never arrives: the client gives the silent
    //    connection up, reconnects and resends; the server answers "duplicate".
    relay.mute_current();
    asst.key_press(Key::P);
    wait_until(&mut [&mut ctl, &mut asst], "controller sees the grasp", |h| {
        h.state().model.held[1].is_some()
    });
    wait_until(&mut [&mut asst, &mut ctl], "grasp acknowledged after reconnect", settled);
    let stats = asst.state().client().unwrap().stats();
    assert!(stats.connections >= 2, "{stats:?}");
    assert!(stats.resent >= 1 && stats.duplicate_acks >= 1, "{stats:?}");

    // 2. Marks made while the connection is down are queued and delivered after it returns.
    relay.cut();
    asst.key_press(Key::L);
    asst.key_press(Key::Q);
    asst.key_press(Key::A);
    relay.cut();
    wait_until(&mut [&mut asst, &mut ctl], "queued marks acknowledged", |h| {
        settled(h) && connected(h)
    });
    // 3. Cuts in the middle of a burst.
    for k in 0..6 {
        asst.key_press(if k % 2 == 0 { Key::Q } else { Key::A });
        asst.step();
        if k % 2 == 1 {
            relay.cut();
        }
    }
    wait_until(&mut [&mut asst, &mut ctl], "burst acknowledged", |h| settled(h) && connected(h));
    let sent = asst.state().sent.clone();
    assert_eq!(sent.len(), 1 + 3 + 6);
    drop((ctl, asst));

    let events = d.finish();
    let marks: Vec<&SessionEvent> = events
        .iter()
        .filter(|e| matches!(e.kind, EventKind::Grasp { .. } | EventKind::Release { .. }))
        .collect();
    // Exactly one recorded event per mark sent, in the order sent.
    assert_eq!(marks.len(), sent.len(), "{marks:#?}");
    for (e, (_, body)) in marks.iter().zip(&sent) {
        let want = match body {
            ClientBody::Grasp { hand, object_id } => {
                EventKind::Grasp { hand: *hand, object_id: object_id.clone() }
            }
            ClientBody::Release { hand, object_id } => {
                EventKind::Release { hand: *hand, object_id: object_id.clone() }
            }
            other => panic!("unexpected {other:?}"),
        };
        assert_eq!(e.kind, want);
    }
}

#[test]
fn a_wrong_token_is_shown_in_words_and_the_console_keeps_running() {
    let dir = tempfile::tempdir().unwrap();
    let d = Running::start(&dir.path().join("takes"));
    let wrong = TokenSource::Literal("0".repeat(64));
    let mut asst = console(config(&d.url(), wrong, Role::Assistant));
    wait_until(&mut [&mut asst], "refusal shown", |h| {
        matches!(h.state().model.connection, Connection::Refused { .. })
    });
    asst.step();
    assert!(asst.query_by_label("Cannot join the session").is_some());
    assert!(asst.query_by_label_contains("refused the assistant token").is_some());
    assert!(asst.query_by_label_contains("wrong token").is_some());
    // Keys do nothing harmful while refused; messages wait in the queue.
    asst.key_press(Key::Q);
    asst.step();

    // The token of another role: the console says which it got.
    let tokens = lingo_capture::control::Tokens::read_dir(&d.token_file).unwrap();
    let mut actor = console(config(&d.url(), TokenSource::Literal(tokens.controller), Role::Actor));
    wait_until(&mut [&mut actor], "role mismatch shown", |h| {
        h.query_by_label_contains("the controller token; this is the actor console").is_some()
    });

    // A missing tokens file is named.
    let missing = dir.path().join("nope.json");
    let mut ctl = console(config(&d.url(), TokenSource::File(missing), Role::Controller));
    wait_until(&mut [&mut ctl], "missing file named", |h| {
        h.query_by_label_contains("nope.json").is_some()
    });
    drop((asst, actor, ctl));
    assert!(d.stop_daemon().takes.is_empty());
}

#[test]
fn server_status_and_events_change_the_controller_view() {
    let dir = tempfile::tempdir().unwrap();
    let d = Running::start(&dir.path().join("takes"));
    let tokens = TokenSource::File(d.token_file.clone());
    let mut ctl = console(config(&d.url(), tokens, Role::Controller));
    wait_until(&mut [&mut ctl], "status with both sources", |h| {
        h.state()
            .model
            .status
            .as_ref()
            .is_some_and(|s| s.sources.len() == 2 && s.sources.iter().all(|s| s.up))
    });
    assert!(ctl.query_by_label("no take running").is_some());
    assert!(ctl.query_by_label("recorder idle (no take)").is_some());
    wait_until(&mut [&mut ctl], "headset pose in the live view", |h| {
        h.state().model.live().is_some_and(|l| l.headset.is_some() && !l.markers.is_empty())
    });
    ctl.step();
    let tracked = ctl.state().model.live().unwrap().headset.as_ref().unwrap().tracked;
    let want = if tracked { "headset tracked" } else { "headset NOT tracked" };
    assert!(ctl.query_by_label(want).is_some(), "{want}");
    // A take started by the daemon side shows as recording, with recorder figures.
    ctl.get_by_label("Start take").click();
    wait_until(&mut [&mut ctl], "recording shown", |h| {
        h.query_by_label_contains("REC 2").is_some()
    });
    wait_until(&mut [&mut ctl], "recorder figures shown", |h| {
        h.query_by_label_contains("recorder lag").is_some()
    });
    ctl.key_press(Key::N);
    wait_until(&mut [&mut ctl], "instruction shown with upcoming", |h| {
        h.query_by_label("walk to the sofa").is_some()
            && h.query_by_label("then 1: sit down on the sofa").is_some()
            && h.query_by_label("Instruction 1 of 4").is_some()
    });
    drop(ctl);
    let events = d.finish();
    assert_eq!(kinds(&events, "instruction_advanced").len(), 1);
}

#[test]
fn a_daemon_restart_loses_no_mark_and_doubles_none() {
    let dir = tempfile::tempdir().unwrap();
    let takes = dir.path().join("takes");
    let first = Running::start_with(&takes, |c| c.auto_take = Some("before".into()));
    let addr = first.addr;
    // The consoles read the tokens file again on every attempt: the restarted daemon writes
    // new tokens to the same file.
    let tokens = TokenSource::File(first.token_file.clone());
    let mut asst = console(config(&first.url(), tokens, Role::Assistant));
    wait_until(&mut [&mut asst], "assistant connected", connected);
    wait_until(&mut [&mut asst], "take seen", |h| h.state().model.take_id().is_some());
    asst.key_press(Key::Q);
    asst.key_press(Key::A);
    wait_until(&mut [&mut asst], "marks acknowledged", settled);
    let before = first.stop_daemon();

    // Marks made while no daemon runs wait in the queue.
    wait_until(&mut [&mut asst], "connection loss shown", |h| !connected(h));
    assert!(
        asst.query_by_label_contains("reconnecting").is_some()
            || asst.query_by_label_contains("connecting (attempt").is_some()
    );
    asst.key_press(Key::P);
    asst.key_press(Key::L);
    asst.step();
    assert_eq!(asst.state().client().unwrap().unacknowledged(), 2);

    let second = Running::start_with(&takes, |c| {
        c.bind = addr;
        c.auto_take = Some("after".into());
    });
    wait_until(&mut [&mut asst], "queued marks delivered after the restart", |h| {
        connected(h) && settled(h)
    });
    asst.key_press(Key::Q);
    wait_until(&mut [&mut asst], "a mark after the restart", settled);
    let sent = asst.state().sent.clone();
    drop(asst);
    let after = second.finish();

    let marks = |events: &[SessionEvent]| -> Vec<EventKind> {
        events
            .iter()
            .filter(|e| matches!(e.kind, EventKind::Grasp { .. } | EventKind::Release { .. }))
            .map(|e| e.kind.clone())
            .collect()
    };
    assert_eq!(before.takes.len(), 1);
    let before_events = TakeReader::open(&before.takes[0].dir).unwrap().events().unwrap();
    let want = |b: &ClientBody| match b {
        ClientBody::Grasp { hand, object_id } => {
            EventKind::Grasp { hand: *hand, object_id: object_id.clone() }
        }
        ClientBody::Release { hand, object_id } => {
            EventKind::Release { hand: *hand, object_id: object_id.clone() }
        }
        other => panic!("unexpected {other:?}"),
    };
    let sent: Vec<EventKind> = sent.iter().map(|(_, b)| want(b)).collect();
    assert_eq!(marks(&before_events), sent[..2].to_vec());
    assert_eq!(marks(&after), sent[2..].to_vec());
}
