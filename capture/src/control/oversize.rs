//! A guard between the TCP socket and the WebSocket layer that keeps an oversize client
//! message from dropping the connection.
//!
//! The WebSocket layer buffers a whole message before handing it over, and on a message over
//! its limit it fails the stream: the console saw close code 1006 and no reply. This reader
//! parses the client's frame headers as the bytes pass (after the HTTP upgrade request) and,
//! once a data message's payload passes [`OversizeGuard`]'s limit, discards the rest of that
//! message's payload without buffering it, passing on empty frames in its place. The server
//! asks [`OversizeLog::take_if_oversize`] for each message it receives and answers a
//! truncated one with a `too_large` error, on a connection that stays open.
//!
//! Text frames are passed on as binary ones, so that the WebSocket layer never fails a
//! stream on a text message whose UTF-8 was cut (or was never valid); the server checks the
//! UTF-8 itself and answers `bad_json`.

use std::collections::VecDeque;
use std::io;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// Which of a connection's data messages (counted from 0, in arrival order) were cut.
#[derive(Debug, Clone, Default)]
pub struct OversizeLog {
    inner: Arc<Mutex<LogInner>>,
}

#[derive(Debug, Default)]
struct LogInner {
    /// Indices of cut messages whose last frame has been read, oldest first.
    cut: VecDeque<u64>,
    /// Full payload length of each cut message, in the order of `cut`.
    sizes: VecDeque<u64>,
    /// Data messages the server has received so far.
    received: u64,
}

impl OversizeLog {
    fn lock(&self) -> std::sync::MutexGuard<'_, LogInner> {
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn push(&self, index: u64, size: u64) {
        let mut l = self.lock();
        l.cut.push_back(index);
        l.sizes.push_back(size);
    }

    /// Called once per data message the server receives, in order: its full size in bytes
    /// when that message was cut for being oversize, else `None`.
    pub fn take_if_oversize(&self) -> Option<u64> {
        let mut l = self.lock();
        let index = l.received;
        l.received += 1;
        if l.cut.front() == Some(&index) {
            l.cut.pop_front();
            return l.sizes.pop_front();
        }
        None
    }
}

#[derive(Debug)]
enum State {
    /// The HTTP upgrade request, passed through until its blank line; `matched` counts the
    /// bytes of "\r\n\r\n" seen so far.
    Http { matched: usize },
    /// Collecting a frame header.
    Header,
    /// Inside a frame's payload.
    Payload { remaining: u64, discard: bool },
}

/// An [`AsyncRead`] + [`AsyncWrite`] over the server side of a WebSocket connection that cuts
/// data messages whose payload exceeds `limit` bytes (see the module doc).
#[derive(Debug)]
pub struct OversizeGuard<S> {
    inner: S,
    limit: u64,
    log: OversizeLog,
    state: State,
    /// Header bytes collected so far.
    header: Vec<u8>,
    /// Bytes read from `inner` and not yet processed.
    input: Vec<u8>,
    input_pos: usize,
    /// Processed bytes not yet handed to the reader.
    output: Vec<u8>,
    output_pos: usize,
    /// Payload bytes of the data message in progress (all of its frames so far).
    message_len: u64,
    /// Whether the message in progress is being cut.
    message_cut: bool,
    /// Data messages whose last frame header has been read.
    messages: u64,
}

const READ_CHUNK: usize = 16 * 1024;

impl<S> OversizeGuard<S> {
    /// Guards `inner`; messages over `limit` payload bytes are cut and logged in `log`.
    pub fn new(inner: S, limit: usize, log: OversizeLog) -> Self {
        OversizeGuard {
            inner,
            limit: u64::try_from(limit).unwrap_or(u64::MAX),
            log,
            state: State::Http { matched: 0 },
            header: Vec::with_capacity(14),
            input: Vec::with_capacity(READ_CHUNK),
            input_pos: 0,
            output: Vec::with_capacity(READ_CHUNK),
            output_pos: 0,
            message_len: 0,
            message_cut: false,
            messages: 0,
        }
    }

    /// Length of the header collected so far once it is whole, else `None`.
    fn header_len(&self) -> Option<usize> {
        let h = &self.header;
        if h.len() < 2 {
            return None;
        }
        let ext = match h[1] & 0x7F {
            126 => 2,
            127 => 8,
            _ => 0,
        };
        let mask = if h[1] & 0x80 != 0 { 4 } else { 0 };
        let need = 2 + ext + mask;
        (h.len() >= need).then_some(need)
    }

    /// Acts on a whole header in `self.header`.
    fn on_header(&mut self) {
        let h = std::mem::take(&mut self.header);
        let fin = h[0] & 0x80 != 0;
        let opcode = h[0] & 0x0F;
        let len = match h[1] & 0x7F {
            126 => u64::from(u16::from_be_bytes([h[2], h[3]])),
            127 => u64::from_be_bytes([h[2], h[3], h[4], h[5], h[6], h[7], h[8], h[9]]),
            n => u64::from(n),
        };
        let masked = h[1] & 0x80 != 0;
        let data = opcode <= 2;
        if !data {
            // Control frames (close, ping, pong) and reserved opcodes pass unchanged.
            self.output.extend_from_slice(&h);
            self.state = State::Payload { remaining: len, discard: false };
        } else {
            let mut first = h[0];
            if opcode == 1 {
                first = (first & 0xF0) | 2;
            }
            if opcode != 0 {
                self.message_len = 0;
                self.message_cut = false;
            }
            self.message_len = self.message_len.saturating_add(len);
            if self.message_len > self.limit {
                self.message_cut = true;
            }
            if self.message_cut {
                // An empty frame in its place (masked with a zero key, as a client's must be).
                self.output.push(first);
                if masked {
                    self.output.extend_from_slice(&[0x80, 0, 0, 0, 0]);
                } else {
                    self.output.push(0);
                }
                self.state = State::Payload { remaining: len, discard: true };
            } else {
                self.output.push(first);
                self.output.extend_from_slice(&h[1..]);
                self.state = State::Payload { remaining: len, discard: false };
            }
            if fin {
                if self.message_cut {
                    self.log.push(self.messages, self.message_len);
                }
                self.messages += 1;
            }
        }
        if let State::Payload { remaining: 0, .. } = self.state {
            self.state = State::Header;
        }
    }

    /// Processes buffered input into output.
    fn process(&mut self) {
        while self.input_pos < self.input.len() {
            let avail = &self.input[self.input_pos..];
            match &mut self.state {
                State::Http { matched } => {
                    const END: &[u8] = b"\r\n\r\n";
                    let mut used = 0;
                    let mut done = false;
                    for &b in avail {
                        used += 1;
                        *matched = if b == END[*matched] {
                            *matched + 1
                        } else if b == b'\r' {
                            1
                        } else {
                            0
                        };
                        if *matched == END.len() {
                            done = true;
                            break;
                        }
                    }
                    self.output.extend_from_slice(&avail[..used]);
                    self.input_pos += used;
                    if done {
                        self.state = State::Header;
                    }
                }
                State::Header => {
                    self.header.push(avail[0]);
                    self.input_pos += 1;
                    if self.header_len().is_some() {
                        self.on_header();
                    }
                }
                State::Payload { remaining, discard } => {
                    let n = usize::try_from(*remaining).unwrap_or(usize::MAX).min(avail.len());
                    if !*discard {
                        self.output.extend_from_slice(&avail[..n]);
                    }
                    self.input_pos += n;
                    *remaining -= n as u64;
                    if *remaining == 0 {
                        self.state = State::Header;
                    }
                }
            }
        }
        self.input.clear();
        self.input_pos = 0;
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for OversizeGuard<S> {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        loop {
            if this.output_pos < this.output.len() {
                let n = (this.output.len() - this.output_pos).min(buf.remaining());
                buf.put_slice(&this.output[this.output_pos..this.output_pos + n]);
                this.output_pos += n;
                if this.output_pos == this.output.len() {
                    this.output.clear();
                    this.output_pos = 0;
                }
                return Poll::Ready(Ok(()));
            }
            let mut chunk = [0u8; READ_CHUNK];
            let mut rb = ReadBuf::new(&mut chunk);
            match Pin::new(&mut this.inner).poll_read(cx, &mut rb) {
                Poll::Ready(Ok(())) => {
                    let filled = rb.filled();
                    if filled.is_empty() {
                        return Poll::Ready(Ok(())); // end of stream
                    }
                    this.input.extend_from_slice(filled);
                    this.process();
                }
                Poll::Ready(Err(e)) => return Poll::Ready(Err(e)),
                Poll::Pending => return Poll::Pending,
            }
        }
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for OversizeGuard<S> {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().inner).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use tokio::io::AsyncReadExt;

    fn frame(fin: bool, opcode: u8, payload: &[u8]) -> Vec<u8> {
        let mut f = vec![if fin { 0x80 } else { 0 } | opcode];
        let len = payload.len();
        if len < 126 {
            f.push(0x80 | len as u8);
        } else if len <= 0xFFFF {
            f.push(0x80 | 126);
            f.extend_from_slice(&(len as u16).to_be_bytes());
        } else {
            f.push(0x80 | 127);
            f.extend_from_slice(&(len as u64).to_be_bytes());
        }
        f.extend_from_slice(&[0, 0, 0, 0]);
        f.extend_from_slice(payload);
        f
    }

    #[tokio::test]
    async fn cuts_only_messages_over_the_limit_and_logs_them_in_order() {
        let mut wire = b"GET / HTTP/1.1\r\nHost: x\r\n\r\n".to_vec();
        wire.extend(frame(true, 1, b"small"));
        wire.extend(frame(true, 2, &[7u8; 300]));
        wire.extend(frame(false, 1, &[1u8; 60]));
        wire.extend(frame(true, 9, b"ping"));
        wire.extend(frame(true, 0, &[2u8; 60]));
        wire.extend(frame(true, 1, b"after"));
        let log = OversizeLog::default();
        let mut g = OversizeGuard::new(&wire[..], 100, log.clone());
        let mut out = Vec::new();
        g.read_to_end(&mut out).await.unwrap();
        let mut want = b"GET / HTTP/1.1\r\nHost: x\r\n\r\n".to_vec();
        want.extend(frame(true, 2, b"small"));
        want.extend(frame(true, 2, b""));
        want.extend(frame(false, 2, &[1u8; 60]));
        want.extend(frame(true, 9, b"ping"));
        want.extend(frame(true, 0, b""));
        want.extend(frame(true, 2, b"after"));
        assert_eq!(out, want);
        assert_eq!(log.take_if_oversize(), None);
        assert_eq!(log.take_if_oversize(), Some(300));
        assert_eq!(log.take_if_oversize(), Some(120));
        assert_eq!(log.take_if_oversize(), None);
    }
}
