//! The WebSocket client every console uses: it keeps one connection to the control server
//! alive, reconnecting with backoff, and guarantees that each message the console sends is
//! recorded exactly once.
//!
//! Every message gets the next id of this client (ids increase over the client's life, across
//! reconnects) and stays in a queue until the server acknowledges it (`ack`, or an `error`
//! naming its id). After a reconnect, everything still queued is sent again in order; the
//! server answers a (client, id) it has seen with `duplicate: true` instead of acting twice.
//! A connection on which the server says nothing for [`ClientConfig::silence_timeout`] (it
//! sends status at 10 Hz) counts as lost and is replaced.
//!
//! The network runs on a thread of its own with a small tokio runtime; the console reads what
//! arrived with [`Client::drain`] once per frame, and a repaint callback wakes the UI when
//! something arrives, so a server event shows within one frame.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use lingo_schemas::{ClientBody, ClientMessage, Role, ServerMessage};
use tokio::net::TcpStream;
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::{Error as WsError, Message};
use tokio_tungstenite::{MaybeTlsStream, WebSocketStream};

/// Where the client finds its token.
#[derive(Debug, Clone)]
pub enum TokenSource {
    /// This role's tokens file (`<role>.token`, `{"role": .., "token": ..}`) or the daemon's
    /// tokens directory (only `<role>.token` in it is read), read again before every
    /// connection attempt, so a restarted daemon's new tokens are picked up.
    File(PathBuf),
    /// A token given directly (tests).
    Literal(String),
}

/// How a client connects.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// Server URL, `ws://HOST:PORT`.
    pub url: String,
    /// The token.
    pub token: TokenSource,
    /// The role this console is; a token of another role is refused by the console.
    pub role: Role,
    /// Stable client id sent with every message (survives reconnects).
    pub client_id: String,
    /// First wait after a failed attempt; doubles up to `backoff_max`.
    pub backoff_initial: Duration,
    /// Longest wait between attempts.
    pub backoff_max: Duration,
    /// A connection silent this long is dropped and replaced.
    pub silence_timeout: Duration,
}

impl ClientConfig {
    /// A config with the default timings (backoff 100 ms doubling to 2 s, silence 2 s) and a
    /// fresh random client id `<role>-<8 hex digits>`.
    pub fn new(url: impl Into<String>, token: TokenSource, role: Role) -> ClientConfig {
        let mut bytes = [0u8; 4];
        // No randomness only makes the id less unique; the role prefix still tells consoles apart.
        let _ = getrandom::fill(&mut bytes);
        ClientConfig {
            url: url.into(),
            token,
            role,
            client_id: format!("{}-{}", role.as_str(), hex::encode(bytes)),
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(2),
            silence_timeout: Duration::from_secs(2),
        }
    }
}

/// The state of the connection, as the console shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum Connection {
    /// Trying to connect (attempt number, from 1).
    Connecting {
        /// Attempt number since the last good connection.
        attempt: u32,
    },
    /// Connected and welcomed by the server.
    Connected,
    /// The server (or the tokens file) refused this console; retried slowly.
    Refused {
        /// Why, in words for the operator.
        reason: String,
    },
    /// The connection was lost or could not be made; retrying.
    Lost {
        /// Why.
        reason: String,
    },
}

impl Connection {
    /// Whether messages can flow now.
    pub fn is_connected(&self) -> bool {
        matches!(self, Connection::Connected)
    }
}

/// Counters of the client's delivery work, for the status line and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeliveryStats {
    /// Messages queued by the console.
    pub queued: u64,
    /// Messages written to a socket (first sends and resends).
    pub sent: u64,
    /// Messages written again after a reconnect.
    pub resent: u64,
    /// Acks the server marked as duplicates (a resend of something it had recorded).
    pub duplicate_acks: u64,
    /// Connections made.
    pub connections: u64,
}

struct Shared {
    next_id: u64,
    pending: VecDeque<ClientMessage>,
    inbox: VecDeque<ServerMessage>,
    state: Connection,
    stats: DeliveryStats,
    highest_sent: u64,
    repaint: Option<Arc<dyn Fn() + Send + Sync>>,
}

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // The network thread never panics while holding the lock; a poisoned lock still holds
    // consistent queues.
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// A console's connection to the control server (see the module doc).
pub struct Client {
    cfg: ClientConfig,
    shared: Arc<Mutex<Shared>>,
    wake: mpsc::UnboundedSender<()>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client").field("url", &self.cfg.url).field("role", &self.cfg.role).finish()
    }
}

impl Client {
    /// Starts the client's network thread; it connects at once and keeps reconnecting.
    pub fn start(cfg: ClientConfig) -> std::io::Result<Client> {
        let shared = Arc::new(Mutex::new(Shared {
            next_id: 1,
            pending: VecDeque::new(),
            inbox: VecDeque::new(),
            state: Connection::Connecting { attempt: 1 },
            stats: DeliveryStats::default(),
            highest_sent: 0,
            repaint: None,
        }));
        let (wake, wake_rx) = mpsc::unbounded_channel();
        let stop = Arc::new(AtomicBool::new(false));
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        let thread = {
            let (cfg, shared, stop) = (cfg.clone(), shared.clone(), stop.clone());
            std::thread::Builder::new()
                .name(format!("console-{}", cfg.role.as_str()))
                .spawn(move || runtime.block_on(network(cfg, shared, wake_rx, stop)))?
        };
        Ok(Client { cfg, shared, wake, stop, thread: Some(thread) })
    }

    /// The configuration this client runs with.
    pub fn config(&self) -> &ClientConfig {
        &self.cfg
    }

    /// Queues `body` for delivery and returns its message id (the id of its `ack`).
    pub fn send(&self, body: ClientBody) -> u64 {
        let id = {
            let mut s = lock(&self.shared);
            let id = s.next_id;
            s.next_id += 1;
            s.pending.push_back(ClientMessage::new(id, self.cfg.client_id.clone(), body));
            s.stats.queued += 1;
            id
        };
        let _ = self.wake.send(());
        id
    }

    /// Everything the server sent since the last call, in order.
    pub fn drain(&self) -> Vec<ServerMessage> {
        lock(&self.shared).inbox.drain(..).collect()
    }

    /// The connection state now.
    pub fn connection(&self) -> Connection {
        lock(&self.shared).state.clone()
    }

    /// Messages sent but not yet acknowledged.
    pub fn unacknowledged(&self) -> usize {
        lock(&self.shared).pending.len()
    }

    /// Delivery counters.
    pub fn stats(&self) -> DeliveryStats {
        lock(&self.shared).stats
    }

    /// Called (from the network thread) whenever a message arrives or the state changes;
    /// a GUI passes `ctx.request_repaint`.
    pub fn set_repaint(&self, repaint: impl Fn() + Send + Sync + 'static) {
        lock(&self.shared).repaint = Some(Arc::new(repaint));
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = self.wake.send(());
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn notify(shared: &Mutex<Shared>) {
    let repaint = lock(shared).repaint.clone();
    if let Some(r) = repaint {
        r();
    }
}

fn set_state(shared: &Mutex<Shared>, state: Connection) {
    {
        let mut s = lock(shared);
        if s.state == state {
            return;
        }
        s.state = state;
    }
    notify(shared);
}

/// The token to present, or why there is none. A file is this role's tokens file
/// (`{"role", "token"}`, which must name this role), a directory is the daemon's tokens
/// directory (only `<role>.token` is read), and a combined `{actor, controller, assistant}`
/// file of an older daemon gives its entry for this role.
fn read_token(source: &TokenSource, role: Role) -> Result<String, String> {
    match source {
        TokenSource::Literal(t) => Ok(t.clone()),
        TokenSource::File(path) => {
            let file = if path.is_dir() {
                path.join(format!("{}.token", role.as_str()))
            } else {
                path.clone()
            };
            let text = std::fs::read_to_string(&file)
                .map_err(|e| format!("cannot read tokens file {}: {e}", file.display()))?;
            let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                format!(
                    "tokens file {} is not JSON ({e}); expected the daemon's {}.token",
                    file.display(),
                    role.as_str()
                )
            })?;
            if let (Some(r), Some(t)) = (value.get("role"), value.get("token")) {
                return match (r.as_str(), t.as_str()) {
                    (Some(r), Some(t)) if r == role.as_str() => Ok(t.to_string()),
                    (Some(r), _) => Err(format!(
                        "tokens file {} is the {r}'s, not the {}'s",
                        file.display(),
                        role.as_str()
                    )),
                    _ => Err(format!("tokens file {} has no token", file.display())),
                };
            }
            value.get(role.as_str()).and_then(|v| v.as_str()).map(str::to_string).ok_or_else(|| {
                format!("tokens file {} has no '{}' token", file.display(), role.as_str())
            })
        }
    }
}

/// Sleeps `d` unless a stop is asked for first (checked every 50 ms).
async fn pause(d: Duration, stop: &AtomicBool) {
    let step = Duration::from_millis(50);
    let mut left = d;
    while !left.is_zero() && !stop.load(Ordering::Relaxed) {
        let s = left.min(step);
        tokio::time::sleep(s).await;
        left -= s;
    }
}

async fn network(
    cfg: ClientConfig,
    shared: Arc<Mutex<Shared>>,
    mut wake: mpsc::UnboundedReceiver<()>,
    stop: Arc<AtomicBool>,
) {
    let mut backoff = cfg.backoff_initial;
    let mut attempt = 1u32;
    while !stop.load(Ordering::Relaxed) {
        if !matches!(lock(&shared).state, Connection::Refused { .. } | Connection::Lost { .. }) {
            set_state(&shared, Connection::Connecting { attempt });
        }
        let outcome = match read_token(&cfg.token, cfg.role) {
            Err(reason) => Err(Connection::Refused { reason }),
            Ok(token) => connect_and_serve(&cfg, &token, &shared, &mut wake, &stop).await,
        };
        match outcome {
            // A connection that was up: start over quickly.
            Ok(reason) => {
                backoff = cfg.backoff_initial;
                attempt = 1;
                set_state(&shared, Connection::Lost { reason });
            }
            Err(state) => {
                let refused = matches!(state, Connection::Refused { .. });
                set_state(&shared, state);
                attempt = attempt.saturating_add(1);
                // A refusal is not cured by hammering; wait at least a second.
                let wait = if refused { backoff.max(Duration::from_secs(1)) } else { backoff };
                pause(wait, &stop).await;
                backoff = (backoff * 2).min(cfg.backoff_max);
                continue;
            }
        }
        pause(cfg.backoff_initial, &stop).await;
    }
}

/// One connection: returns `Ok(reason it ended)` after a good connection, or `Err(state)`
/// when it could not be made or was refused.
async fn connect_and_serve(
    cfg: &ClientConfig,
    token: &str,
    shared: &Mutex<Shared>,
    wake: &mut mpsc::UnboundedReceiver<()>,
    stop: &AtomicBool,
) -> Result<String, Connection> {
    let ws = open_socket(cfg, token).await?;
    let (mut tx, mut rx) = ws.split();
    lock(shared).stats.connections += 1;
    // Highest id written on this connection; everything queued above it still has to go.
    let mut sent_upto = 0u64;
    let mut welcomed = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            let _ = tx.send(Message::Close(None)).await;
            return Ok("console closed".into());
        }
        if welcomed && let Err(reason) = send_pending(&mut tx, shared, &mut sent_upto).await {
            return Ok(reason);
        }
        tokio::select! {
            _ = wake.recv() => {}
            msg = tokio::time::timeout(cfg.silence_timeout, rx.next()) => {
                let msg = match msg {
                    Err(_) => {
                        return Ok(format!(
                            "server silent for {:.1} s", cfg.silence_timeout.as_secs_f64()
                        ));
                    }
                    Ok(None) => return Ok("server closed the connection".into()),
                    Ok(Some(Err(e))) => return Ok(format!("connection broke: {e}")),
                    Ok(Some(Ok(m))) => m,
                };
                if let Some(end) = receive(msg, cfg, shared, &mut tx, &mut welcomed).await {
                    return end;
                }
            }
        }
    }
}

/// Opens the WebSocket to the daemon with the role's token; a bad address, a token a header
/// cannot carry, or the daemon's 401 are refusals, the rest a lost connection.
async fn open_socket(
    cfg: &ClientConfig,
    token: &str,
) -> Result<WebSocketStream<MaybeTlsStream<TcpStream>>, Connection> {
    let lost = |reason: String| Connection::Lost { reason };
    let mut request = cfg.url.as_str().into_client_request().map_err(|e| Connection::Refused {
        reason: format!("bad server address '{}': {e} (expected ws://HOST:PORT)", cfg.url),
    })?;
    let header = HeaderValue::from_str(&format!("Bearer {token}")).map_err(|_| {
        Connection::Refused { reason: "the token holds characters a header cannot carry".into() }
    })?;
    request.headers_mut().insert("authorization", header);
    let connect = tokio_tungstenite::connect_async(request);
    match tokio::time::timeout(Duration::from_secs(3), connect).await {
        Err(_) => Err(lost(format!("no answer from {} within 3 s", cfg.url))),
        Ok(Err(tokio_tungstenite::tungstenite::Error::Http(resp))) => {
            let body = resp
                .body()
                .as_ref()
                .map(|b| String::from_utf8_lossy(b).into_owned())
                .unwrap_or_default();
            Err(if resp.status().as_u16() == 401 {
                Connection::Refused {
                    reason: format!(
                        "the daemon refused the {} token ({}): check --token-file points at this daemon's {}.token",
                        cfg.role.as_str(),
                        if body.is_empty() { "no reason given".into() } else { body },
                        cfg.role.as_str(),
                    ),
                }
            } else {
                lost(format!("server answered HTTP {} {body}", resp.status()))
            })
        }
        Ok(Err(e)) => Err(lost(format!("cannot connect to {}: {e}", cfg.url))),
        Ok(Ok((ws, _))) => Ok(ws),
    }
}

/// Writes the queued messages above `sent_upto`, counting resends; `Err(reason)` when the
/// socket fails (the connection is then over).
async fn send_pending(
    tx: &mut (impl futures_util::Sink<Message, Error = WsError> + Unpin),
    shared: &Mutex<Shared>,
    sent_upto: &mut u64,
) -> Result<(), String> {
    let outgoing: Vec<ClientMessage> =
        lock(shared).pending.iter().filter(|m| m.id > *sent_upto).cloned().collect();
    for m in outgoing {
        let text = match serde_json::to_string(&m) {
            Ok(t) => t,
            Err(e) => {
                tracing::error!("cannot encode message {}: {e}", m.id);
                continue;
            }
        };
        if let Err(e) = tx.send(Message::text(text)).await {
            return Err(format!("send failed: {e}"));
        }
        *sent_upto = m.id;
        let mut s = lock(shared);
        s.stats.sent += 1;
        if m.id <= s.highest_sent {
            s.stats.resent += 1;
        } else {
            s.highest_sent = m.id;
        }
    }
    Ok(())
}

/// Handles one frame from the server: checks the welcome's role, drops acknowledged
/// messages from the queue and hands the message to the console. `Some` ends the connection.
async fn receive(
    msg: Message,
    cfg: &ClientConfig,
    shared: &Mutex<Shared>,
    tx: &mut (impl futures_util::Sink<Message, Error = WsError> + Unpin),
    welcomed: &mut bool,
) -> Option<Result<String, Connection>> {
    let text = match msg {
        Message::Text(t) => t.as_str().to_string(),
        Message::Close(_) => return Some(Ok("server closed the connection".into())),
        _ => return None,
    };
    let parsed: ServerMessage = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(e) => {
            tracing::warn!("unreadable server message ({e}): {text:.200}");
            return None;
        }
    };
    match &parsed {
        ServerMessage::Welcome { role, .. } => {
            if *role != cfg.role {
                let _ = tx.send(Message::Close(None)).await;
                return Some(Err(Connection::Refused {
                    reason: format!(
                        "the token is the {} token; this is the {} console",
                        role.as_str(),
                        cfg.role.as_str()
                    ),
                }));
            }
            *welcomed = true;
            set_state(shared, Connection::Connected);
        }
        ServerMessage::Ack { id, duplicate, .. } => {
            let mut s = lock(shared);
            s.pending.retain(|m| m.id != *id);
            s.stats.duplicate_acks += u64::from(*duplicate);
        }
        ServerMessage::Error { id: Some(id), .. } => {
            lock(shared).pending.retain(|m| m.id != *id);
        }
        _ => {}
    }
    lock(shared).inbox.push_back(parsed);
    notify(shared);
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_file_gives_the_role_token_or_a_clear_reason() {
        let dir = tempfile::tempdir().unwrap();
        // A role file, and the directory holding it.
        let role_file = dir.path().join("controller.token");
        std::fs::write(&role_file, r#"{"role":"controller","token":"c2"}"#).unwrap();
        let src = TokenSource::File(role_file.clone());
        assert_eq!(read_token(&src, Role::Controller).unwrap(), "c2");
        let err = read_token(&src, Role::Assistant).unwrap_err();
        assert!(err.contains("controller's, not the assistant's"), "{err}");
        let in_dir = TokenSource::File(dir.path().to_path_buf());
        assert_eq!(read_token(&in_dir, Role::Controller).unwrap(), "c2");
        assert!(read_token(&in_dir, Role::Actor).unwrap_err().contains("actor.token"));
        // A combined file of an older daemon.
        let path = dir.path().join("tokens.json");
        std::fs::write(&path, r#"{"actor":"a1","controller":"c2","assistant":"s3"}"#).unwrap();
        let src = TokenSource::File(path.clone());
        assert_eq!(read_token(&src, Role::Controller).unwrap(), "c2");
        assert_eq!(read_token(&src, Role::Assistant).unwrap(), "s3");
        std::fs::write(&path, r#"{"actor":"a1"}"#).unwrap();
        let err = read_token(&src, Role::Controller).unwrap_err();
        assert!(err.contains("no 'controller' token"), "{err}");
        std::fs::write(&path, "not json").unwrap();
        assert!(read_token(&src, Role::Actor).unwrap_err().contains("not JSON"));
        let missing = TokenSource::File(dir.path().join("nope.json"));
        assert!(read_token(&missing, Role::Actor).unwrap_err().contains("nope.json"));
    }

    #[test]
    fn ids_increase_and_stay_queued_until_acknowledged() {
        // Nothing listens on port 9 of localhost: the client keeps the queue.
        let mut cfg = ClientConfig::new(
            "ws://127.0.0.1:9",
            TokenSource::Literal("x".into()),
            Role::Assistant,
        );
        cfg.backoff_max = Duration::from_millis(200);
        let client = Client::start(cfg).unwrap();
        let a = client.send(ClientBody::Ping);
        let b = client.send(ClientBody::StopTake);
        assert_eq!((a, b), (1, 2));
        assert_eq!(client.unacknowledged(), 2);
        assert!(client.config().client_id.starts_with("assistant-"));
    }
}
