//! The emulator's framing in plain Rust (no SDK): a hand-rolled client that speaks the wire
//! format as the SDK's readers define it (tag, length, body; little-endian; counted strings)
//! negotiates objects, pulls and streams frames, and checks them against the CSM file, and
//! the wire helpers reject truncated or mistagged input with errors, never panics.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::time::Duration;

use lingo_capture::clock::HostClock;
use lingo_capture::emulator::wire::{self, ClientMessage, WireError, Writer, ids};
use lingo_capture::emulator::{Emulator, EmulatorConfig, Faults, TimecodeConfig};
use lingo_capture::source::csm::{CsmFile, CsmMarkerSource};
use lingo_capture::source::synthetic::{SyntheticConfig, SyntheticMarkerSource};
use lingo_schemas::TimecodeStandard;

const CSM: &str = "/usr/share/assimp/models/CSM/ThomasFechten.csm";

/// Reads a little-endian u32 at `at`.
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}
fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().unwrap())
}

/// One server packet: (tag, body) blocks, split by this test's own reader.
fn read_blocks(s: &mut TcpStream) -> Vec<(u32, Vec<u8>)> {
    let mut head = [0u8; 8];
    s.read_exact(&mut head).unwrap();
    assert_eq!(u32_at(&head, 0), 0x1a2b_0001, "packet tag");
    let mut body = vec![0u8; u32_at(&head, 4) as usize];
    s.read_exact(&mut body).unwrap();
    let mut out = Vec::new();
    let mut at = 0;
    while at < body.len() {
        let (tag, len) = (u32_at(&body, at), u32_at(&body, at + 4) as usize);
        out.push((tag, body[at + 8..at + 8 + len].to_vec()));
        at += 8 + len;
    }
    assert_eq!(at, body.len(), "blocks fill the packet exactly");
    out
}

/// The next packet that holds any object (the server sends empty heartbeat packets while
/// no frames flow).
fn read_objects(s: &mut TcpStream) -> Vec<(u32, Vec<u8>)> {
    loop {
        let b = read_blocks(s);
        if !b.is_empty() {
            return b;
        }
    }
}

fn send(s: &mut TcpStream, blocks: &[(u32, Vec<u8>)]) {
    let len: usize = blocks.iter().map(|(_, b)| 8 + b.len()).sum();
    let mut p = Vec::new();
    p.extend_from_slice(&0x1a2b_0001u32.to_le_bytes());
    p.extend_from_slice(&(len as u32).to_le_bytes());
    for (tag, b) in blocks {
        p.extend_from_slice(&tag.to_le_bytes());
        p.extend_from_slice(&(b.len() as u32).to_le_bytes());
        p.extend_from_slice(b);
    }
    s.write_all(&p).unwrap();
}

fn enums(tags: &[u32]) -> Vec<u8> {
    let mut b = (tags.len() as u32).to_le_bytes().to_vec();
    for t in tags {
        b.extend_from_slice(&t.to_le_bytes());
    }
    b
}

/// Decodes `LabeledRecons` as (subject, marker, xyz) triples.
fn labeled(body: &[u8]) -> Vec<(u32, u32, [f64; 3])> {
    let n = u32_at(body, 0) as usize;
    let rec = 4 + 4 + 8 + 24 + 72 + 4;
    assert_eq!(body.len(), 4 + n * rec, "labeled recon record size");
    (0..n)
        .map(|i| {
            let a = 4 + i * rec;
            (
                u32_at(body, a),
                u32_at(body, a + 4),
                [f64_at(body, a + 16), f64_at(body, a + 24), f64_at(body, a + 32)],
            )
        })
        .collect()
}

/// Decodes `SubjectInfo` into (id, name, marker names).
fn subject_info(body: &[u8]) -> (u32, String, Vec<String>) {
    let mut at = 0;
    let u = |at: &mut usize| {
        let v = u32_at(body, *at);
        *at += 4;
        v
    };
    let id = u(&mut at);
    let sl = u(&mut at) as usize;
    let name = String::from_utf8(body[at..at + sl].to_vec()).unwrap();
    at += sl;
    let segments = u(&mut at);
    assert_eq!(segments, 0, "CSM subjects have no segments");
    let markers = u(&mut at);
    let mut names = Vec::new();
    for m in 0..markers {
        assert_eq!(u(&mut at), m, "marker ids count from 0");
        let l = u(&mut at) as usize;
        names.push(String::from_utf8(body[at..at + l].to_vec()).unwrap());
        at += l;
    }
    assert_eq!(u(&mut at), 0, "no attachments");
    (id, name, names)
}

fn start(faults: Faults) -> Option<(CsmFile, Emulator)> {
    lingo_testdata::existing(CSM, lingo_testdata::ASSIMP_TESTMODELS)?;
    let file = CsmFile::load(Path::new(CSM)).unwrap();
    let cfg = EmulatorConfig { rate_hz: Some(1000.0), faults, ..EmulatorConfig::default() };
    let emu = Emulator::start(
        "127.0.0.1:0",
        Box::new(CsmMarkerSource::from_file(file.clone(), false)),
        cfg,
        HostClock::new(),
    )
    .unwrap();
    Some((file, emu))
}

#[test]
fn hand_rolled_client_pulls_and_streams_the_file() {
    let faults = Faults { occlude: vec!["RTOE:3-4".parse().unwrap()], ..Faults::default() };
    let Some((file, emu)) = start(faults) else { return };
    let mut s = TcpStream::connect(emu.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    // 1. The server speaks first: its ObjectEnums.
    let first = read_blocks(&mut s);
    assert_eq!(first.len(), 1);
    assert_eq!(first[0].0, ids::OBJECT_ENUMS);
    let offered: BTreeSet<u32> =
        (0..u32_at(&first[0].1, 0) as usize).map(|i| u32_at(&first[0].1, 4 + 4 * i)).collect();
    for t in [
        ids::STREAM_INFO,
        ids::SUBJECT_INFO,
        ids::FRAME_INFO,
        ids::LABELED_RECONS,
        ids::LATENCY_INFO,
    ] {
        assert!(offered.contains(&t), "offers object {t}");
    }
    // 2. Ask for objects: the server answers with the static objects at once.
    let want = [ids::STREAM_INFO, ids::SUBJECT_INFO, ids::FRAME_INFO, ids::LABELED_RECONS];
    send(&mut s, &[(ids::OBJECT_ENUMS, enums(&want))]);
    let statics = read_objects(&mut s);
    let period = statics.iter().find(|(t, _)| *t == ids::STREAM_INFO).expect("stream info");
    assert_eq!(
        i64::from_le_bytes(period.1[..8].try_into().unwrap()),
        135_000,
        "1000 Hz in 135 MHz ticks"
    );
    let (sid, name, markers) =
        subject_info(&statics.iter().find(|(t, _)| *t == ids::SUBJECT_INFO).unwrap().1);
    assert_eq!(name, file.table.subject);
    assert_eq!(markers, file.table.marker_names);
    // 3. ClientPull: a RequestFrame(false) gives the newest frame, so after a 20 ms pause the
    // next one is about 20 ids on (not the next id).
    let mut pulled = Vec::new();
    for _ in 0..2 {
        send(&mut s, &[(ids::REQUEST_FRAME, vec![0])]);
        let frame = read_objects(&mut s);
        let id = frame.iter().find(|(t, _)| *t == ids::FRAME_INFO).unwrap();
        pulled.push(u32_at(&id.1, 0));
        assert!(
            frame.iter().all(|(t, _)| *t != ids::LATENCY_INFO),
            "latency not asked for, not sent"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        pulled[1] >= pulled[0] + 10,
        "the second pull gets the newest frame, not the next: {pulled:?}"
    );
    // 4. ServerPush: frames after the last pulled one arrive on their own, none skipped;
    // compare positions with the file.
    send(&mut s, &[(ids::REQUEST_FRAME, vec![1]), (ids::PING, 77u64.to_le_bytes().to_vec())]);
    let mut saw_ping = false;
    let mut id = pulled[1] + 1;
    while id < pulled[1] + 30 {
        let blocks = read_blocks(&mut s);
        if let Some((_, p)) = blocks.iter().find(|(t, _)| *t == ids::PING) {
            assert_eq!(u64::from_le_bytes(p[..8].try_into().unwrap()), 77, "ping echoed");
            saw_ping = true;
        }
        let Some((_, f)) = blocks.iter().find(|(t, _)| *t == ids::FRAME_INFO) else { continue };
        assert_eq!(u32_at(f, 0), id, "frames in order, none skipped");
        let recons = labeled(&blocks.iter().find(|(t, _)| *t == ids::LABELED_RECONS).unwrap().1);
        let row = file.table.row(id as usize).unwrap();
        let mut seen = 0;
        for (m, expected) in row.iter().enumerate() {
            let got = recons.iter().find(|r| r.1 == m as u32);
            let hidden = file.table.marker_names[m] == "RTOE" && (3..=4).contains(&(id + 1));
            match (got, expected) {
                (Some(r), Some(e)) => {
                    assert!(!hidden, "frame {} marker {m} should be occluded", id + 1);
                    assert_eq!(r.0, sid);
                    assert_eq!(r.2, *e, "positions go through bit for bit");
                    seen += 1;
                }
                (None, _) => {
                    assert!(hidden || expected.is_none(), "marker {m} missing in frame {}", id + 1)
                }
                (Some(_), None) => panic!("marker {m} present though the file has none"),
            }
        }
        assert!(seen >= 40);
        id += 1;
    }
    assert!(saw_ping, "the ping came back");
    drop(s);
    emu.stop();
}

#[test]
fn disconnect_after_closes_the_connection_and_frames_continue() {
    let faults = Faults { disconnect_after: Some(5), ..Faults::default() };
    let Some((_file, emu)) = start(faults) else { return };
    let mut s = TcpStream::connect(emu.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    read_blocks(&mut s);
    send(&mut s, &[(ids::OBJECT_ENUMS, enums(&[ids::FRAME_INFO])), (ids::REQUEST_FRAME, vec![1])]);
    let mut ids_seen = Vec::new();
    let mut head = [0u8; 8];
    while let Ok(()) = s.read_exact(&mut head) {
        let mut body = vec![0u8; u32_at(&head, 4) as usize];
        s.read_exact(&mut body).unwrap();
        for (tag, b) in wire::objects(&body).unwrap() {
            if tag == ids::FRAME_INFO {
                ids_seen.push(u32_at(b, 0));
            }
        }
    }
    assert_eq!(ids_seen, vec![0, 1, 2, 3, 4], "closed right after the fifth frame");
    // A new connection gets later frames: numbering goes on.
    let mut s = TcpStream::connect(emu.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    read_blocks(&mut s);
    send(&mut s, &[(ids::OBJECT_ENUMS, enums(&[ids::FRAME_INFO])), (ids::REQUEST_FRAME, vec![1])]);
    let next = loop {
        let b = read_blocks(&mut s);
        if let Some((_, f)) = b.iter().find(|(t, _)| *t == ids::FRAME_INFO) {
            break u32_at(f, 0);
        }
    };
    assert!(next > 4, "frame id {next} continues after 4");
    assert_eq!(emu.stats().disconnects, 1);
    emu.stop();
}

#[test]
fn writer_and_cursor_round_trip_and_reject_bad_input() {
    let mut w = Writer::new();
    let m = w.begin(ids::OBJECT_ENUMS);
    w.set(&[3u32, 1, 2].into_iter().collect());
    w.end(m);
    let r = w.begin(ids::REQUEST_FRAME);
    w.u8(1);
    w.end(r);
    let p = w.begin(ids::PING);
    w.u64(u64::MAX - 5);
    w.end(p);
    let bytes = w.into_bytes();
    // Layout by hand: tag, length 16, count 3, 1, 2, 3 (a set is sorted).
    assert_eq!(u32_at(&bytes, 0), ids::OBJECT_ENUMS);
    assert_eq!(u32_at(&bytes, 4), 16);
    assert_eq!(
        [u32_at(&bytes, 8), u32_at(&bytes, 12), u32_at(&bytes, 16), u32_at(&bytes, 20)],
        [3, 1, 2, 3]
    );
    let msgs = wire::client_messages(&bytes).unwrap();
    assert_eq!(
        msgs,
        vec![
            ClientMessage::ObjectEnums([1, 2, 3].into_iter().collect()),
            ClientMessage::RequestFrame { streaming: true },
            ClientMessage::Ping(u64::MAX - 5),
        ]
    );
    // Every truncation fails with an error.
    for cut in 0..bytes.len() {
        if let Ok(m) = wire::client_messages(&bytes[..cut]) {
            // A cut on a block boundary is a shorter, valid packet.
            assert!(m.len() < 3, "cut at {cut} kept every message");
        }
    }
    // A set count larger than its block is refused before allocating.
    let mut huge = ids::OBJECT_ENUMS.to_le_bytes().to_vec();
    huge.extend_from_slice(&4u32.to_le_bytes());
    huge.extend_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(wire::client_messages(&huge), Err(WireError::Truncated { .. })));
    // Packet header checks.
    let mut bad = 0xdead_beefu32.to_le_bytes().to_vec();
    bad.extend_from_slice(&0u32.to_le_bytes());
    assert!(matches!(wire::read_packet(&mut bad.as_slice(), 1024), Err(WireError::BadTag { .. })));
    let mut long = ids::OBJECTS.to_le_bytes().to_vec();
    long.extend_from_slice(&5000u32.to_le_bytes());
    assert!(matches!(
        wire::read_packet(&mut long.as_slice(), 1024),
        Err(WireError::TooLong { .. })
    ));
}

#[test]
fn fault_specs_parse_and_reject() {
    use lingo_capture::emulator::{FrameRange, Occlusion};
    let o: Occlusion = "LFHD:10-20".parse().unwrap();
    assert!(
        o.hides("LFHD", 10) && o.hides("LFHD", 20) && !o.hides("LFHD", 21) && !o.hides("RFHD", 15)
    );
    let all: Occlusion = "*:7".parse().unwrap();
    assert!(all.hides("anything", 7) && !all.hides("anything", 8));
    assert_eq!("5".parse::<FrameRange>().unwrap(), FrameRange { first: 5, last: 5 });
    for bad in ["", "x", "9-3", "-4", "LFHD", ":1-2"] {
        assert!(bad.parse::<Occlusion>().is_err(), "{bad:?} accepted");
    }
}

#[test]
fn timecode_object_has_the_sdk_layout() {
    // 120 Hz against film (24 fps): 5 subframes per timecode frame, from 01:02:03:04.
    let clock = HostClock::new();
    let synth =
        SyntheticMarkerSource::new(SyntheticConfig { pace: false, ..SyntheticConfig::default() });
    let mut timecode: TimecodeConfig = "film@01:02:03:04".parse().unwrap();
    timecode.user_bits = 0x0102_0304;
    let cfg = EmulatorConfig {
        rate_hz: Some(120.0),
        timecode: Some(timecode),
        ..EmulatorConfig::default()
    };
    let emu = Emulator::start("127.0.0.1:0", Box::new(synth), cfg, clock).unwrap();
    let mut s = TcpStream::connect(emu.local_addr()).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let offered = read_blocks(&mut s);
    let n = u32_at(&offered[0].1, 0) as usize;
    assert!((0..n).any(|i| u32_at(&offered[0].1, 4 + 4 * i) == ids::TIMECODE), "offers timecode");
    send(&mut s, &[(ids::OBJECT_ENUMS, enums(&[ids::FRAME_INFO, ids::TIMECODE, ids::CONTENTS]))]);
    // No static object is asked for, so the answer to the enums is an empty packet.
    send(&mut s, &[(ids::REQUEST_FRAME, vec![1])]);
    let mut seen = 0;
    while seen < 20 {
        let blocks = read_blocks(&mut s);
        let Some((_, f)) = blocks.iter().find(|(t, _)| *t == ids::FRAME_INFO) else { continue };
        let k = u32_at(f, 0);
        let (_, tc) = blocks.iter().find(|(t, _)| *t == ids::TIMECODE).expect("a timecode object");
        // Timecode.h's VTimecode::Write: u8 h, m, s, f; u16 subframe, subframes per frame;
        // u32 standard (ETimecodeFilm = 3), user bits; u8 field flag.
        assert_eq!(tc.len(), 4 + 2 + 2 + 4 + 4 + 1, "frame id {k}");
        let frames = 4 + k / 5; // 24 fps timecode frames since 01:02:03:04
        assert_eq!(&tc[..4], &[1, 2, 3 + (frames / 24) as u8, (frames % 24) as u8], "id {k}");
        assert_eq!(u16::from_le_bytes([tc[4], tc[5]]), (k % 5) as u16, "subframe, id {k}");
        assert_eq!(u16::from_le_bytes([tc[6], tc[7]]), 5, "subframes per frame");
        assert_eq!(u32_at(tc, 8), 3, "ETimecodeFilm");
        assert_eq!(u32_at(tc, 12), 0x0102_0304, "user bits");
        assert_eq!(tc[16], 0, "field flag");
        let contents = &blocks.iter().find(|(t, _)| *t == ids::CONTENTS).unwrap().1;
        let listed: Vec<u32> =
            (0..u32_at(contents, 0) as usize).map(|i| u32_at(contents, 4 + 8 * i)).collect();
        assert!(listed.contains(&ids::TIMECODE), "contents lists the timecode: {listed:?}");
        seen += 1;
    }
    drop(s);
    emu.stop();
}

#[test]
fn timecode_specs_parse_and_reject() {
    let t: TimecodeConfig = "pal@10:00:00:00".parse().unwrap();
    assert_eq!((t.standard, t.start), (TimecodeStandard::Pal, [10, 0, 0, 0]));
    let t: TimecodeConfig = "ntsc".parse().unwrap();
    assert_eq!((t.standard, t.start), (TimecodeStandard::Ntsc, [0, 0, 0, 0]));
    for bad in ["", "none", "ntsc_drop", "pal@24:00:00:00", "pal@00:00:00:25", "film@1:2:3", "x"] {
        assert!(bad.parse::<TimecodeConfig>().is_err(), "{bad:?} accepted");
    }
}
