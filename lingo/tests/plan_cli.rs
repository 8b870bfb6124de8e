//! `lingo plan` end to end: a plan as text and JSON, and the watch-TV decomposition.
#![allow(clippy::unwrap_used)]

use std::process::{Command, Output};

fn lingo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lingo"))
        .args(args)
        .env_remove("LINGO_CHAT_URL")
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn plan_writes_the_instructions_and_their_counts() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("plan.json");
    let o = lingo(&[
        "plan",
        "--scene",
        "living_room",
        "--count",
        "200",
        "--seed",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let steps = v["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 200);
    // The counts are those of the listed instructions.
    let counts = v["stats"]["counts"].as_object().unwrap();
    let sum: u64 = counts.values().map(|c| c.as_u64().unwrap()).sum();
    assert_eq!(sum, 200);
    let walks = steps.iter().filter(|s| s["instruction"]["motion_type"] == "walk_forward").count();
    assert_eq!(counts["walk_forward"].as_u64().unwrap() as usize, walks);
    // Same seed, same plan, on stdout as JSON too.
    let o2 = lingo(&["plan", "--count", "200", "--seed", "5", "--json"]);
    let v2: serde_json::Value = serde_json::from_str(&stdout(&o2)).unwrap();
    assert_eq!(v2["steps"], v["steps"]);
    // Text output lists one line per instruction plus the summary.
    let t = stdout(&lingo(&["plan", "--count", "7", "--seed", "1"]));
    assert_eq!(t.lines().count(), 8, "{t}");
    assert!(t.contains("total variation"), "{t}");
}

#[test]
fn plan_decompose_gives_the_papers_watch_tv_stages() {
    let o = lingo(&["plan", "--decompose", "watch TV", "--scene", "living_room"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = stdout(&o);
    assert!(t.contains("stages by rules"), "{t}");
    for step in [
        "walk to the sofa",
        "sit down on the sofa",
        "pick up remote with left hand",
        "turn on TV with left hand",
        "watch TV",
    ] {
        assert!(t.contains(step), "{step} missing in {t}");
    }
    let o = lingo(&["plan", "--decompose", "watch TV", "--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["source"]["kind"], "rules");
    assert_eq!(v["stages"].as_array().unwrap().len(), 5);
    assert_eq!(v["stages"][2]["category"], "grasp");
    let bad = lingo(&["plan", "--decompose", "dance a waltz"]);
    assert!(!bad.status.success());
}
