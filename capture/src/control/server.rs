//! The WebSocket control server: authenticates each console at the upgrade, then reads its
//! JSON messages, hands accepted ones to the [`Session`] and forwards broadcasts (status,
//! instructions, recorded events) to it.
//!
//! A refused upgrade gets HTTP 401 with the reason in the body. After the upgrade, nothing a
//! client sends closes the connection or disturbs the recording: malformed JSON, unknown
//! messages, oversize messages and wrong versions each get an `error` reply.

use std::net::SocketAddr;
use std::ops::ControlFlow;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use futures_util::{SinkExt, StreamExt};
use lingo_schemas::control::{MAX_CLIENT_MESSAGE_BYTES, ProtocolError, parse_client_message};
use lingo_schemas::{ErrorCode, PROTOCOL_VERSION, Role, ServerMessage};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, watch};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{StatusCode, header};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;

use crate::clock::HostClock;
use crate::control::auth::{Tokens, presented_token};
use crate::control::limits::{
    AcceptBackoff, Admitted, ServerLimits, Slots, connection_budget, open_fds, soft_fd_limit,
};
use crate::control::oversize::{OversizeGuard, OversizeLog};
use crate::session::{Handled, Session};

/// Largest message the WebSocket layer is given; larger than [`MAX_CLIENT_MESSAGE_BYTES`] so
/// that a message just over the protocol's limit is read whole. A longer one is cut as it
/// arrives (by an [`OversizeGuard`] under the WebSocket layer, never buffered) and answered
/// with `too_large`; either way the connection stays open.
pub const MAX_WS_MESSAGE_BYTES: usize = 1 << 20;

/// What every connection shares.
pub struct ServerShared {
    /// The role tokens.
    pub tokens: Tokens,
    /// The session the messages act on.
    pub session: Arc<Mutex<Session>>,
    /// Broadcasts to every console (status, instructions, events).
    pub broadcast: broadcast::Sender<ServerMessage>,
    /// The host clock that stamps accepted messages.
    pub clock: HostClock,
    /// Consoles connected now.
    pub clients: AtomicU32,
    /// Handshake deadline and connection caps.
    pub limits: ServerLimits,
}

/// Accepts consoles on `listener` until `shutdown` turns true, within the connection limits
/// of `shared.limits` and the descriptor budget (see [`crate::control::limits`]).
pub async fn serve(
    listener: TcpListener,
    shared: Arc<ServerShared>,
    mut shutdown: watch::Receiver<bool>,
) {
    let budget = connection_budget(&shared.limits, soft_fd_limit(), open_fds());
    let slots = Slots::new(&shared.limits, budget);
    tracing::info!(connections = budget, "control server connection cap");
    let mut backoff = AcceptBackoff::default();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    let ended = backoff.succeeded();
                    if ended > 1 {
                        tracing::warn!("accept recovered after {ended} failures");
                    }
                    // Over a cap: closed at once (the descriptor is freed by the drop).
                    let Some(admitted) = slots.admit() else {
                        tracing::debug!(%peer, held = slots.held(), "connection over the cap closed");
                        continue;
                    };
                    let shared = shared.clone();
                    let stop = shutdown.clone();
                    tokio::spawn(async move {
                        connection(stream, peer, admitted, shared, stop).await;
                    });
                }
                Err(e) => {
                    let (wait, log) = backoff.failed(Instant::now());
                    if log {
                        tracing::warn!(
                            failures = backoff.failures(),
                            "accept failed: {e}; retrying with backoff (up to 1 s)"
                        );
                    }
                    tokio::time::sleep(wait).await;
                }
            },
            changed = shutdown.changed() => {
                if changed.is_err() || *shutdown.borrow() {
                    break;
                }
            }
        }
    }
}

/// Decides the role of an upgrade request, or the 401 reason.
fn authenticate(tokens: &Tokens, request: &Request) -> Result<Role, &'static str> {
    let authorization = request.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok());
    let Some(token) = presented_token(authorization, request.uri().query()) else {
        return Err("missing token: send 'Authorization: Bearer <token>' or '?token=<token>'");
    };
    tokens.role_of(&token).ok_or("wrong token")
}

fn refused(status: StatusCode, reason: &str) -> ErrorResponse {
    let mut resp = ErrorResponse::new(Some(reason.to_string()));
    *resp.status_mut() = status;
    resp
}

/// The WebSocket a console upgraded to, over the guard that cuts oversize messages.
type ConsoleSocket = tokio_tungstenite::WebSocketStream<OversizeGuard<TcpStream>>;

/// Serves one console: the authenticated upgrade, the hello messages, then its messages and
/// the broadcasts until either side closes or the server shuts down.
async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    mut admitted: Admitted,
    shared: Arc<ServerShared>,
    shutdown: watch::Receiver<bool>,
) {
    let _ = stream.set_nodelay(true);
    let oversize = OversizeLog::default();
    let Some((ws, role)) = handshake(stream, peer, &mut admitted, &shared, &oversize).await else {
        return;
    };
    admitted.handshake_done();
    let Some(role) = role else { return };
    tracing::info!(%peer, role = role.as_str(), "console connected");
    shared.clients.fetch_add(1, Ordering::Relaxed);
    serve_console(ws, peer, role, &shared, &oversize, shutdown).await;
    shared.clients.fetch_sub(1, Ordering::Relaxed);
    tracing::info!(%peer, role = role.as_str(), "console disconnected");
}

/// The WebSocket upgrade within the handshake deadline, with the role its token claimed
/// (`None` when refused); `None` when the handshake failed or timed out.
async fn handshake(
    stream: TcpStream,
    peer: SocketAddr,
    admitted: &mut Admitted,
    shared: &ServerShared,
    oversize: &OversizeLog,
) -> Option<(ConsoleSocket, Option<Role>)> {
    let mut role = None;
    let callback = |req: &Request, resp: Response| -> Result<Response, ErrorResponse> {
        match authenticate(&shared.tokens, req) {
            Ok(r) if admitted.claim_role(r) => {
                role = Some(r);
                Ok(resp)
            }
            Ok(r) => {
                let reason = format!(
                    "{} consoles of role {} are connected already (the cap)",
                    admitted.role_cap(),
                    r.as_str()
                );
                tracing::warn!(%peer, reason = %reason, "console refused");
                Err(refused(StatusCode::SERVICE_UNAVAILABLE, &reason))
            }
            Err(reason) => {
                tracing::warn!(%peer, reason, "console refused");
                Err(refused(StatusCode::UNAUTHORIZED, reason))
            }
        }
    };
    // The guard hands the WebSocket layer at most MAX_WS_MESSAGE_BYTES of any message, so
    // these limits are never reached by a client; they stay as a second bound.
    let stream = OversizeGuard::new(stream, MAX_WS_MESSAGE_BYTES, oversize.clone());
    let config = WebSocketConfig::default()
        .max_message_size(Some(2 * MAX_WS_MESSAGE_BYTES))
        .max_frame_size(Some(2 * MAX_WS_MESSAGE_BYTES));
    let deadline = shared.limits.handshake_timeout();
    let handshake = tokio_tungstenite::accept_hdr_async_with_config(stream, callback, Some(config));
    let ws = match tokio::time::timeout(deadline, handshake).await {
        Ok(Ok(ws)) => ws,
        Ok(Err(e)) => {
            tracing::debug!(%peer, "handshake failed: {e}");
            return None;
        }
        Err(_) => {
            tracing::debug!(%peer, ?deadline, "no handshake within the deadline: closed");
            return None;
        }
    };
    Some((ws, role))
}

/// Sends the welcome and the current instruction, then answers the console's messages and
/// forwards the broadcasts until the console closes, a send fails or the server shuts down.
async fn serve_console(
    ws: ConsoleSocket,
    peer: SocketAddr,
    role: Role,
    shared: &ServerShared,
    oversize: &OversizeLog,
    mut shutdown: watch::Receiver<bool>,
) {
    let mut rx = shared.broadcast.subscribe();
    let (mut tx, mut incoming) = ws.split();
    let instruction = lock(&shared.session).instruction_message();
    let hello = [ServerMessage::Welcome { role, protocol: PROTOCOL_VERSION }, instruction];
    let mut ok = true;
    for m in &hello {
        ok &= send(&mut tx, m).await;
    }
    while ok {
        tokio::select! {
            msg = incoming.next() => {
                let Some(msg) = msg else { break };
                let ControlFlow::Continue(reply) = reply_to(msg, peer, role, shared, oversize).await
                else {
                    break;
                };
                if let Some(reply) = reply {
                    ok = send(&mut tx, &reply).await;
                }
            }
            pushed = rx.recv() => match pushed {
                Ok(m) => ok = send(&mut tx, &m).await,
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    tracing::debug!(%peer, "console lagged, {n} broadcasts skipped");
                }
                Err(broadcast::error::RecvError::Closed) => break,
            },
            changed = shutdown.changed() => {
                if changed.is_err() || *shutdown.borrow() {
                    let _ = tx.send(Message::Close(None)).await;
                    break;
                }
            }
        }
    }
}

/// The reply to one WebSocket message from the console (`None`: nothing to send), or
/// `Break` when it closed the connection or the read failed.
async fn reply_to(
    msg: Result<Message, tokio_tungstenite::tungstenite::Error>,
    peer: SocketAddr,
    role: Role,
    shared: &ServerShared,
    oversize: &OversizeLog,
) -> ControlFlow<(), Option<ServerMessage>> {
    let cut = match &msg {
        Ok(Message::Text(_) | Message::Binary(_)) => oversize.take_if_oversize(),
        _ => None,
    };
    ControlFlow::Continue(match msg {
        Ok(Message::Text(_) | Message::Binary(_)) if cut.is_some() => {
            let size = cut.unwrap_or_default();
            Some(
                ProtocolError {
                    id: None,
                    code: ErrorCode::TooLarge,
                    message: format!("message of {size} bytes, at most {MAX_CLIENT_MESSAGE_BYTES}"),
                }
                .to_reply(),
            )
        }
        Ok(Message::Text(text)) => Some(answer(shared, role, text.as_str()).await),
        // Text frames arrive as binary (see `oversize`): UTF-8 is checked here.
        Ok(Message::Binary(bytes)) => Some(match std::str::from_utf8(&bytes) {
            Ok(text) => answer(shared, role, text).await,
            Err(_) => ProtocolError {
                id: None,
                code: ErrorCode::BadJson,
                message: "message is not UTF-8 JSON".into(),
            }
            .to_reply(),
        }),
        Ok(Message::Close(_)) => return ControlFlow::Break(()),
        Ok(_) => None,
        Err(e) => {
            tracing::debug!(%peer, "read failed: {e}");
            return ControlFlow::Break(());
        }
    })
}

fn lock(session: &Mutex<Session>) -> std::sync::MutexGuard<'_, Session> {
    // A poisoned session lock means a handler panicked; the state is still usable for the
    // remaining consoles, and refusing everything would stop the take from being stopped.
    session.lock().unwrap_or_else(|p| p.into_inner())
}

/// The reply to one text message: parse, stamp on the host clock, act. A take's start or
/// stop does its blocking part (files, fsyncs, the writer's join) on tokio's blocking pool
/// without the session lock, so the runtime and the other consoles carry on meanwhile.
async fn answer(shared: &ServerShared, role: Role, text: &str) -> ServerMessage {
    let host_ns = shared.clock.now_ns();
    if text.len() > MAX_CLIENT_MESSAGE_BYTES {
        // Checked before parsing so that a huge message costs no JSON work.
        return ProtocolError {
            id: None,
            code: ErrorCode::TooLarge,
            message: format!("message of {} bytes, at most {MAX_CLIENT_MESSAGE_BYTES}", text.len()),
        }
        .to_reply();
    }
    let msg = match parse_client_message(text) {
        Ok(msg) => msg,
        Err(e) => return e.to_reply(),
    };
    let id = msg.id;
    let job = match lock(&shared.session).dispatch(role, msg, host_ns) {
        Handled::Reply(reply) => return reply,
        Handled::Blocking(job) => job,
    };
    match tokio::task::spawn_blocking(move || job.run()).await {
        Ok(done) => lock(&shared.session).complete(done),
        Err(e) => {
            tracing::error!("take start/stop failed: {e}");
            lock(&shared.session).job_lost();
            ServerMessage::Error {
                id: Some(id),
                code: ErrorCode::BadRequest,
                message: format!("the take's start or stop failed: {e}"),
            }
        }
    }
}

async fn send<S>(tx: &mut S, msg: &ServerMessage) -> bool
where
    S: SinkExt<Message> + Unpin,
{
    match serde_json::to_string(msg) {
        Ok(text) => tx.send(Message::text(text)).await.is_ok(),
        Err(e) => {
            tracing::error!("cannot encode server message: {e}");
            true
        }
    }
}
