//! The DataStream wire format, as the SDK's `ViconCGStream` reads and writes it: a packet is a
//! block tagged [`ids::OBJECTS`] holding object blocks, and every block is `u32 tag, u32
//! length, body`. Values are little-endian; strings, vectors, sets and maps carry a `u32`
//! count first. Only the objects the emulator serves or reads are encoded here.

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};

/// Object tags (`ViconCGStreamEnum`).
pub mod ids {
    /// The tag of a whole packet.
    pub const OBJECTS: u32 = 0x1a2b_0001;
    /// The set of object kinds a side offers (server) or wants (client).
    pub const OBJECT_ENUMS: u32 = 100_001;
    /// Client: start or stop streaming, or pull one frame.
    pub const REQUEST_FRAME: u32 = 100_002;
    /// Keep-alive, ignored.
    pub const KEEP_ALIVE: u32 = 100_003;
    /// Which objects a packet holds and which are unchanged.
    pub const CONTENTS: u32 = 100_004;
    /// Client: a subject/camera filter, ignored.
    pub const FILTER: u32 = 100_007;
    /// Client (pre-fetch mode): send the next frame.
    pub const REQUEST_NEXT_FRAME: u32 = 100_008;
    /// The frame period in 135 MHz ticks.
    pub const STREAM_INFO: u32 = 1;
    /// A subject's name, segments and markers.
    pub const SUBJECT_INFO: u32 = 2;
    /// The frame id (SDK frame number minus one).
    pub const FRAME_INFO: u32 = 5;
    /// Labeled marker positions.
    pub const LABELED_RECONS: u32 = 6;
    /// Unlabeled marker positions.
    pub const UNLABELED_RECONS: u32 = 7;
    /// Segment poses relative to their parents (not served).
    pub const LOCAL_SEGMENTS: u32 = 8;
    /// Segment poses in the world.
    pub const GLOBAL_SEGMENTS: u32 = 9;
    /// Timecode (`VTimecode`, served when the emulator has a timecode source).
    pub const TIMECODE: u32 = 23;
    /// Named latency samples, seconds; the SDK sums them.
    pub const LATENCY_INFO: u32 = 26;
    /// Apex haptics, ignored.
    pub const APEX_HAPTICS: u32 = 35;
    /// The camera system's own frame counter.
    pub const HARDWARE_FRAME_INFO: u32 = 36;
    /// The server's axis orientation (Z up or Y up).
    pub const APPLICATION_INFO: u32 = 37;
    /// Ping, echoed back so the SDK can measure network latency.
    pub const PING: u32 = 42;
}

/// Ticks per second of `StreamInfo`'s frame period (the SDK divides 135,000,000 by it).
pub const TICKS_PER_SECOND: f64 = 135_000_000.0;

/// The largest packet accepted from a client (clients send a few hundred bytes).
pub const MAX_CLIENT_PACKET: u32 = 1 << 20;

/// A malformed or unreadable packet.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The connection failed or closed while reading.
    #[error("reading a DataStream packet: {0}")]
    Io(#[from] std::io::Error),
    /// The packet did not start with the packet tag.
    #[error("DataStream packet tag {found:#x}, expected {expected:#x}")]
    BadTag {
        /// Found tag.
        found: u32,
        /// Expected tag.
        expected: u32,
    },
    /// The declared length is over the limit.
    #[error("DataStream packet of {len} bytes, more than the {max} accepted")]
    TooLong {
        /// Declared length.
        len: u32,
        /// Limit.
        max: u32,
    },
    /// A block or value ran past its end.
    #[error("DataStream {what}: needs {needed} bytes at offset {offset}, block has {have}")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes needed.
        needed: usize,
        /// Where.
        offset: usize,
        /// Bytes in the block.
        have: usize,
    },
}

/// Builds a packet: nested blocks whose lengths are patched when they close.
#[derive(Debug, Default, Clone)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// An empty writer.
    pub fn new() -> Writer {
        Writer::default()
    }

    /// Opens a block with `tag`; pass the returned mark to [`Writer::end`].
    pub fn begin(&mut self, tag: u32) -> usize {
        self.u32(tag);
        let mark = self.buf.len();
        self.u32(0);
        mark
    }

    /// Closes the block opened at `mark`, writing its length.
    pub fn end(&mut self, mark: usize) {
        let len = (self.buf.len() - mark - 4) as u32;
        self.buf[mark..mark + 4].copy_from_slice(&len.to_le_bytes());
    }

    /// Writes one byte.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    /// Writes a `u16`.
    pub fn u16(&mut self, v: u16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes a `u32`.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes a `u64`.
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes an `i64`.
    pub fn i64(&mut self, v: i64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes an `f32`.
    pub fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes an `f64`.
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Writes a count (of a string, vector, set or map).
    pub fn count(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }
    /// Writes a string: count then bytes.
    pub fn str(&mut self, s: &str) {
        self.count(s.len());
        self.buf.extend_from_slice(s.as_bytes());
    }
    /// Writes a set of tags.
    pub fn set(&mut self, tags: &BTreeSet<u32>) {
        self.count(tags.len());
        for t in tags {
            self.u32(*t);
        }
    }
    /// The bytes written so far.
    pub fn bytes(&self) -> &[u8] {
        &self.buf
    }
    /// The bytes, consuming the writer.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads values from one block body, failing (never panicking) when it runs short.
#[derive(Debug, Clone)]
pub struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    /// A cursor at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Cursor<'a> {
        Cursor { bytes, at: 0 }
    }

    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], WireError> {
        let end = self.at.checked_add(n).filter(|e| *e <= self.bytes.len()).ok_or(
            WireError::Truncated { what, needed: n, offset: self.at, have: self.bytes.len() },
        )?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    /// Reads one byte.
    pub fn u8(&mut self, what: &'static str) -> Result<u8, WireError> {
        Ok(self.take(1, what)?[0])
    }
    /// Reads a `u32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, WireError> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// Reads a `u64`.
    pub fn u64(&mut self, what: &'static str) -> Result<u64, WireError> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }
    /// Reads an `i64`.
    pub fn i64(&mut self, what: &'static str) -> Result<i64, WireError> {
        Ok(self.u64(what)? as i64)
    }
    /// Reads an `f64`.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, WireError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    /// Reads an `f32`.
    pub fn f32(&mut self, what: &'static str) -> Result<f32, WireError> {
        Ok(f32::from_bits(self.u32(what)?))
    }
    /// Reads a string.
    pub fn str(&mut self, what: &'static str) -> Result<String, WireError> {
        let n = self.u32(what)? as usize;
        Ok(String::from_utf8_lossy(self.take(n, what)?).into_owned())
    }
    /// Reads a set of tags.
    pub fn set(&mut self, what: &'static str) -> Result<BTreeSet<u32>, WireError> {
        let n = self.u32(what)? as usize;
        // Each element takes 4 bytes: reject a count the block cannot hold before allocating.
        self.check_room(n, 4, what)?;
        (0..n).map(|_| self.u32(what)).collect()
    }
    /// Reads a map of tag to count (`Contents`).
    pub fn tag_map(&mut self, what: &'static str) -> Result<BTreeMap<u32, u32>, WireError> {
        let n = self.u32(what)? as usize;
        self.check_room(n, 8, what)?;
        (0..n).map(|_| Ok((self.u32(what)?, self.u32(what)?))).collect()
    }
    /// Fails unless `n` elements of at least `size` bytes fit in what is left.
    pub fn check_room(&self, n: usize, size: usize, what: &'static str) -> Result<(), WireError> {
        let needed = n.saturating_mul(size);
        if needed > self.bytes.len() - self.at {
            return Err(WireError::Truncated {
                what,
                needed,
                offset: self.at,
                have: self.bytes.len(),
            });
        }
        Ok(())
    }
    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }
}

/// Splits a packet body (after the packet header) into `(tag, body)` object blocks.
pub fn objects(body: &[u8]) -> Result<Vec<(u32, &[u8])>, WireError> {
    let mut c = Cursor::new(body);
    let mut out = Vec::new();
    while c.remaining() > 0 {
        let tag = c.u32("object tag")?;
        let len = c.u32("object length")? as usize;
        out.push((tag, c.take(len, "object body")?));
    }
    Ok(out)
}

/// Reads one whole packet from `r` and returns its body (the object blocks).
pub fn read_packet(r: &mut impl Read, max: u32) -> Result<Vec<u8>, WireError> {
    let mut head = [0u8; 8];
    r.read_exact(&mut head)?;
    let tag = u32::from_le_bytes([head[0], head[1], head[2], head[3]]);
    let len = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
    if tag != ids::OBJECTS {
        return Err(WireError::BadTag { found: tag, expected: ids::OBJECTS });
    }
    if len > max {
        return Err(WireError::TooLong { len, max });
    }
    let mut body = vec![0u8; len as usize];
    r.read_exact(&mut body)?;
    Ok(body)
}

/// Writes a packet whose objects `fill` adds, and returns its size.
pub fn write_packet(w: &mut impl Write, fill: impl FnOnce(&mut Writer)) -> std::io::Result<usize> {
    let mut p = Writer::new();
    let m = p.begin(ids::OBJECTS);
    fill(&mut p);
    p.end(m);
    w.write_all(p.bytes())?;
    Ok(p.bytes().len())
}

/// A message a client sends, decoded from one object block.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMessage {
    /// The object kinds the client wants.
    ObjectEnums(BTreeSet<u32>),
    /// `RequestFrame`: `true` starts streaming (ServerPush), `false` asks for one frame.
    RequestFrame {
        /// Streaming flag.
        streaming: bool,
    },
    /// `RequestNextFrame` (ClientPullPreFetch): send this many frames.
    RequestNextFrame(u32),
    /// A ping to echo.
    Ping(u64),
    /// Any other object (filter, haptics, multicast requests, keep-alive), ignored.
    Other(u32),
}

/// Decodes the objects of one client packet body.
pub fn client_messages(body: &[u8]) -> Result<Vec<ClientMessage>, WireError> {
    objects(body)?
        .into_iter()
        .map(|(tag, b)| {
            let mut c = Cursor::new(b);
            Ok(match tag {
                ids::OBJECT_ENUMS => ClientMessage::ObjectEnums(c.set("ObjectEnums")?),
                ids::REQUEST_FRAME => {
                    ClientMessage::RequestFrame { streaming: c.u8("RequestFrame")? != 0 }
                }
                ids::REQUEST_NEXT_FRAME => {
                    ClientMessage::RequestNextFrame(c.u32("RequestNextFrame")?)
                }
                ids::PING => ClientMessage::Ping(c.u64("Ping")?),
                other => ClientMessage::Other(other),
            })
        })
        .collect()
}
