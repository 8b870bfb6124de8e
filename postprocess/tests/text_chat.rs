//! Paraphrases from an OpenAI-compatible endpoint (a local stand-in server): invalid variants
//! are dropped, answers are cached on disk (a second ask sends no request, also from a new
//! paraphraser), and a broken reply falls back to the rules with a warning.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use lingo_planner::chat::ChatConfig;
use lingo_postprocess::text::{Paraphraser, TextConfig, paraphrase_rules};

/// Serves `content` as the chat message content to every request; counts requests.
fn serve(content: &'static str) -> (String, Arc<AtomicUsize>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let count = Arc::new(AtomicUsize::new(0));
    let c = count.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            let mut len = 0usize;
            loop {
                let mut line = String::new();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                    break;
                }
                if let Some(v) = line.to_ascii_lowercase().strip_prefix("content-length:") {
                    len = v.trim().parse().unwrap_or(0);
                }
            }
            let mut body = vec![0u8; len];
            reader.read_exact(&mut body).unwrap();
            c.fetch_add(1, Ordering::SeqCst);
            let reply = serde_json::json!({"choices": [{"message": {"role": "assistant", "content": content}}]})
                .to_string();
            let _ = write!(
                stream,
                "HTTP/1.1 200 OK\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{reply}",
                reply.len()
            );
        }
    });
    (url, count)
}

fn config(url: &str) -> TextConfig {
    TextConfig {
        variants: 4,
        chat: Some(ChatConfig {
            url: url.into(),
            model: "test-model".into(),
            api_key: None,
            timeout: Duration::from_secs(10),
        }),
        chat_model: Some("test-model".into()),
    }
}

#[test]
fn endpoint_variants_are_validated_and_cached() {
    let (url, count) =
        serve("```json\n[\"go to the cup\", \"walk to the mug\", \"head over to the cup\"]\n```");
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("paraphrases.json");
    let p = Paraphraser::new(config(&url), Some(&cache));
    let (v, warning) = p.variants("walk to the cup");
    assert_eq!(v, vec!["go to the cup", "head over to the cup"], "the mug loses the object");
    assert!(warning.is_none());
    assert_eq!(count.load(Ordering::SeqCst), 1);
    assert_eq!(p.variants("walk to the cup").0, v);
    assert_eq!(count.load(Ordering::SeqCst), 1, "second ask is answered from the cache");
    let again = Paraphraser::new(config(&url), Some(&cache));
    assert_eq!(again.variants("walk to the cup").0, v);
    assert_eq!(count.load(Ordering::SeqCst), 1, "the cache file is read by a new paraphraser");
}

#[test]
fn a_broken_reply_falls_back_to_the_rules() {
    let (url, count) = serve("Sure! Here are some ideas: go to the cup");
    let p = Paraphraser::new(config(&url), None);
    let (v, warning) = p.variants("walk to the cup");
    assert_eq!(count.load(Ordering::SeqCst), 1);
    assert_eq!(v, paraphrase_rules("walk to the cup", 4));
    assert!(warning.is_some_and(|w| w.contains("rule-based")));
}
