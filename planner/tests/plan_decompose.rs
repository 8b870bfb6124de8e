//! Task decomposition on the built-in room: the paper's watch-TV example, a drink, and the
//! chat endpoint against a local stub server (never the network).
#![allow(clippy::unwrap_used)]

use std::io::{Read, Write};
use std::net::TcpListener;
use std::sync::OnceLock;
use std::thread;
use std::time::Duration;

use lingo_planner::chat::{ChatConfig, Source, decompose_with, prompt};
use lingo_planner::decompose::{Stage, StageCategory, decompose};
use lingo_scene::builtin;
use lingo_scene::scene::Scene;
use lingo_scene::spec::{Affordance, AnchorKind};
use lingo_schemas::Hand;

fn scene() -> &'static Scene {
    static S: OnceLock<Scene> = OnceLock::new();
    S.get_or_init(|| builtin::load("living_room").unwrap())
}

fn summary(stages: &[Stage]) -> Vec<(u32, String, StageCategory)> {
    stages.iter().map(|s| (s.step_id, s.step.clone(), s.category)).collect()
}

/// The paper's output for "watch TV" (appendix, Task Planner), except that sitting down is
/// an interaction with the scene here (the paper lists it as locomotion; the catalogue and
/// the store's clip stages make it an interaction, see `decompose`'s documentation).
fn papers_five() -> Vec<(u32, String, StageCategory)> {
    use StageCategory::*;
    vec![
        (1, "walk to the sofa".into(), Locomotion),
        (2, "sit down on the sofa".into(), Interaction),
        (3, "pick up remote with left hand".into(), Grasp),
        (4, "turn on TV with left hand".into(), Interaction),
        (5, "watch TV".into(), Interaction),
    ]
}

#[test]
fn watch_tv_gives_the_papers_five_stages() {
    let s = scene();
    for text in ["watch TV", "watch TV on the sofa", "Watch the television on the couch."] {
        let stages = decompose(text, s).unwrap();
        assert_eq!(summary(&stages), papers_five(), "{text}");
        // Objects, hands and goals from the room's spec.
        let obj = |id: &str| s.spec.object(id).unwrap();
        let sofa = obj("sofa_0");
        let remote = obj("remote_0");
        assert_eq!(stages[0].object.as_deref(), Some("sofa_0"));
        assert_eq!(stages[2].object.as_deref(), Some("remote_0"));
        assert_eq!(stages[3].object.as_deref(), Some("tv_0"));
        assert_eq!(stages[4].object.as_deref(), Some("tv_0"));
        assert_eq!(stages[2].hand, Some(Hand::Left));
        assert_eq!(stages[3].hand, Some(Hand::Left));
        // The walk ends on a sofa stand anchor, the seat is a sofa pelvis anchor within arm's
        // reach of the remote, and the grasp targets the remote's hand anchor.
        let g = |k: usize| stages[k].goal.unwrap().map(|c| c as f32);
        assert!(sofa.anchors(Affordance::Sit, AnchorKind::Stand).any(|a| a.position == g(0)));
        assert!(sofa.anchors(Affordance::Sit, AnchorKind::Pelvis).any(|a| a.position == g(1)));
        let hand = remote.anchors(Affordance::PickUp, AnchorKind::Hand).next().unwrap().position;
        assert_eq!(g(2), hand);
        let reach = ((g(1)[0] - hand[0]).powi(2) + (g(1)[2] - hand[2]).powi(2)).sqrt();
        assert!(reach < 0.8, "remote {reach} m from the seat");
        assert!(stages[3].goal.is_none() && stages[4].goal.is_none());
    }
}

#[test]
fn drink_from_the_cup_walks_to_the_table_and_grasps_it() {
    let s = scene();
    let stages = decompose("drink from the cup on the table with the right hand", s).unwrap();
    use StageCategory::*;
    assert_eq!(
        summary(&stages),
        vec![
            (1, "walk to the table".into(), Locomotion),
            (2, "pick up cup with right hand".into(), Grasp),
            (3, "drink from cup with right hand".into(), Interaction),
        ]
    );
    assert_eq!(stages[1].object.as_deref(), Some("cup_0"));
    assert_eq!(stages[1].hand, Some(Hand::Right));
    // The walk's goal is within arm's reach of the cup.
    let cup = s.spec.object("cup_0").unwrap().aabb.center();
    let g = stages[0].goal.unwrap();
    let d = ((g[0] as f32 - cup[0]).powi(2) + (g[2] as f32 - cup[2]).powi(2)).sqrt();
    assert!(d < 0.8, "{d}");
    // Lying down and unknown activities.
    let lie = decompose("lie on the bed", s).unwrap();
    assert_eq!(lie.len(), 2);
    assert_eq!(lie[1].step, "lie down on the bed");
    let e = decompose("dance a waltz", s).unwrap_err().to_string();
    assert!(e.contains("no activity"), "{e}");
    let e = decompose("play the piano", s).unwrap_err().to_string();
    assert!(e.contains("has no"), "{e}");
}

/// A stub chat endpoint on 127.0.0.1 that answers each connection with the next canned
/// response (status line and body), recording the requests.
fn stub(responses: Vec<(u16, String)>) -> (String, thread::JoinHandle<Vec<String>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let h = thread::spawn(move || {
        let mut seen = Vec::new();
        for (status, body) in responses {
            let (mut conn, _) = listener.accept().unwrap();
            conn.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let mut buf = Vec::new();
            let mut chunk = [0u8; 4096];
            // Read the headers, then the body by its Content-Length.
            loop {
                let n = conn.read(&mut chunk).unwrap();
                buf.extend_from_slice(&chunk[..n]);
                let text = String::from_utf8_lossy(&buf).to_string();
                if let Some(end) = text.find("\r\n\r\n") {
                    let len = text[..end]
                        .lines()
                        .find_map(|l| {
                            l.to_ascii_lowercase()
                                .strip_prefix("content-length:")
                                .map(|v| v.trim().parse::<usize>().unwrap())
                        })
                        .unwrap_or(0);
                    if buf.len() >= end + 4 + len || n == 0 {
                        break;
                    }
                }
                if n == 0 {
                    break;
                }
            }
            seen.push(String::from_utf8_lossy(&buf).to_string());
            let reply = format!(
                "HTTP/1.1 {status} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            conn.write_all(reply.as_bytes()).unwrap();
        }
        seen
    });
    (url, h)
}

fn completion(content: &str) -> String {
    serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]})
        .to_string()
}

fn cfg(url: &str) -> ChatConfig {
    ChatConfig {
        url: url.to_string(),
        model: "stub-model".into(),
        api_key: Some("sk-test".into()),
        timeout: Duration::from_secs(10),
    }
}

#[test]
fn a_valid_reply_is_used_as_is() {
    let s = scene();
    let content = r#"[{"step": "walk to the sofa", "step_id": 1, "category": "locomotion"},
        {"step": "sit down on the sofa", "step_id": 2, "category": "locomotion"},
        {"step": "pick up remote with right hand", "step_id": 3, "category": "grasp"},
        {"step": "watch TV", "step_id": 4, "category": "interaction"}]"#;
    let (url, h) = stub(vec![(200, completion(content))]);
    let d = decompose_with("watch TV", s, Some(&cfg(&url))).unwrap();
    let requests = h.join().unwrap();
    assert_eq!(d.source, Source::Chat { model: "stub-model".into() });
    assert_eq!(d.fallback_reason, None);
    use StageCategory::*;
    assert_eq!(
        summary(&d.stages),
        vec![
            (1, "walk to the sofa".into(), Locomotion),
            (2, "sit down on the sofa".into(), Locomotion),
            (3, "pick up remote with right hand".into(), Grasp),
            (4, "watch TV".into(), Interaction),
        ]
    );
    assert_eq!(d.stages[2].hand, Some(Hand::Right));
    assert_eq!(d.stages[2].object.as_deref(), Some("remote_0"));
    // The request went to the chat-completions path with the key and the paper's prompt.
    let r = &requests[0];
    assert!(r.starts_with("POST /v1/chat/completions "), "{r}");
    assert!(r.to_ascii_lowercase().contains("authorization: bearer sk-test"), "{r}");
    assert!(r.contains("The target action is: watch TV."), "{r}");
    assert!(prompt("watch TV", &s.spec).contains("locomotion, grasp, and interaction"));
}

#[test]
fn invalid_replies_fall_back_to_the_rules_and_say_why() {
    let s = scene();
    let cases: Vec<(u16, String, &str)> = vec![
        (
            200,
            completion("[{\"step\": \"walk to the sofa\", \"step_id\": 1,"),
            "content is not JSON",
        ),
        (200, "this is not json".into(), "body is not JSON"),
        (200, r#"{"choices": []}"#.into(), "no choices[0].message.content"),
        (
            200,
            completion(r#"[{"step": "walk to the sofa", "step_id": 1, "category": "walking"}]"#),
            "category Some(\"walking\")",
        ),
        (
            200,
            completion(
                r#"[{"step": "walk to the sofa", "step_id": 1, "category": "locomotion"},
                    {"step": "watch TV", "step_id": 3, "category": "interaction"}]"#,
            ),
            "step_id 3, expected 2",
        ),
        (
            200,
            completion(
                r#"[{"step": "walk to the sofa", "step_id": 1, "category": "locomotion"},
                    {"step": "pick up the gamepad with left hand", "step_id": 2, "category": "grasp"}]"#,
            ),
            "the scene has no gamepad",
        ),
        (
            200,
            completion(
                r#"[{"step": "walk to the sofa", "step_id": 1, "category": "locomotion", "hand": "left"}]"#,
            ),
            "expected category, step, step_id",
        ),
        (500, r#"{"error": "boom"}"#.into(), "500"),
    ];
    let (url, h) = stub(cases.iter().map(|(st, b, _)| (*st, b.clone())).collect());
    let rules = decompose("watch TV", s).unwrap();
    for (_, body, why) in &cases {
        let d = decompose_with("watch TV", s, Some(&cfg(&url))).unwrap();
        assert_eq!(d.source, Source::Rules, "{body}");
        let reason = d.fallback_reason.unwrap();
        assert!(reason.contains(why), "reply {body}: reason '{reason}' lacks '{why}'");
        assert_eq!(d.stages, rules);
    }
    h.join().unwrap();
}

#[test]
fn an_unreachable_or_silent_endpoint_falls_back_too() {
    let s = scene();
    // Nothing listens on this port once the listener is dropped.
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let d = decompose_with("watch TV", s, Some(&cfg(&format!("http://127.0.0.1:{port}")))).unwrap();
    assert_eq!(d.source, Source::Rules);
    assert!(d.fallback_reason.unwrap().contains("request to"));
    // A server that accepts and never answers: the timeout ends the wait.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let h = thread::spawn(move || {
        let (conn, _) = listener.accept().unwrap();
        thread::sleep(Duration::from_secs(3));
        drop(conn);
    });
    let mut c = cfg(&url);
    c.timeout = Duration::from_millis(300);
    let d = decompose_with("watch TV", s, Some(&c)).unwrap();
    assert_eq!(d.source, Source::Rules);
    let reason = d.fallback_reason.unwrap();
    assert!(reason.contains("timeout"), "{reason}");
    h.join().unwrap();
    // An https address is refused before any connection (no TLS in this build).
    let d = decompose_with("watch TV", s, Some(&cfg("https://127.0.0.1:9"))).unwrap();
    assert!(d.fallback_reason.unwrap().contains("only plain http://"));
    // Without an endpoint the rules answer and no reason is given.
    let d = decompose_with("watch TV", s, None).unwrap();
    assert_eq!((d.source, d.fallback_reason), (Source::Rules, None));
}
