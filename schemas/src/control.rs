//! The control protocol between the capture daemon and the consoles (actor, controller,
//! assistant): versioned JSON messages over a WebSocket.
//!
//! A client sends an envelope [`ClientMessage`]:
//! `{"v": 1, "id": 7, "client": "controller-1", "body": {"type": "start_take", "name": "warmup"}}`.
//! `v` is [`PROTOCOL_VERSION`]; `id` is the client's own message id, increasing per client;
//! `client` is a stable client id that survives reconnects, so that a resent message (same
//! `client` and `id`) is acknowledged again with `duplicate: true` and not recorded twice.
//!
//! The server answers every message with an [`ServerMessage::Ack`] or an
//! [`ServerMessage::Error`] carrying the message id, and pushes `welcome` (on connect),
//! `status` (10 Hz), `instruction` (on every advance) and `event` messages. Every server message
//! is tagged by `type`. Bad input never closes the connection: [`parse_client_message`] sorts
//! each failure into an [`ErrorCode`].

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::event::{CorrectionAction, Instruction, LocomotionDirection, SessionEvent};
use crate::hand::Hand;
use crate::manifest::Calibration;

/// Version of the control protocol; a message with another `v` is refused (`wrong_version`).
pub const PROTOCOL_VERSION: u32 = 1;

/// Largest client message the server accepts, bytes; larger ones get `too_large`.
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 16 * 1024;

/// A console role; each has its own token and its own permissions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The actor's headset: receives instructions, may only ping.
    Actor,
    /// The controller: starts and stops takes, advances instructions, sends locomotion hints.
    Controller,
    /// The assistant: marks grasp and release and sends corrections.
    Assistant,
}

impl Role {
    /// Every role.
    pub const ALL: [Role; 3] = [Role::Actor, Role::Controller, Role::Assistant];

    /// The role's name, as used in tokens files and event origins.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Actor => "actor",
            Role::Controller => "controller",
            Role::Assistant => "assistant",
        }
    }

    /// Whether this role may send `body` (the permission table of the protocol).
    pub fn may_send(self, body: &ClientBody) -> bool {
        match body {
            ClientBody::Ping => true,
            ClientBody::StartTake { .. }
            | ClientBody::StopTake
            | ClientBody::Advance
            | ClientBody::LocomotionHint { .. } => self == Role::Controller,
            ClientBody::Grasp { .. }
            | ClientBody::Release { .. }
            | ClientBody::Correction { .. } => self == Role::Assistant,
        }
    }
}

/// The envelope of every client-to-server message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClientMessage {
    /// Protocol version, must equal [`PROTOCOL_VERSION`].
    pub v: u32,
    /// The client's message id (acknowledged by the server, used to drop duplicates).
    pub id: u64,
    /// Stable client id, the same across reconnects.
    pub client: String,
    /// What the client asks.
    pub body: ClientBody,
}

impl ClientMessage {
    /// A message of the current protocol version.
    pub fn new(id: u64, client: impl Into<String>, body: ClientBody) -> ClientMessage {
        ClientMessage { v: PROTOCOL_VERSION, id, client: client.into(), body }
    }
}

/// What a client asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientBody {
    /// Start a take (controller).
    StartTake {
        /// Human-readable take name, part of the take id.
        name: String,
    },
    /// Stop the running take (controller).
    StopTake,
    /// Advance to the next instruction (controller).
    Advance,
    /// Steer the actor's locomotion (controller).
    LocomotionHint {
        /// Direction given.
        direction: LocomotionDirection,
    },
    /// The actor grasped an object (assistant).
    Grasp {
        /// Grasping hand.
        hand: Hand,
        /// Object id in the scene.
        object_id: String,
    },
    /// The actor released an object (assistant).
    Release {
        /// Releasing hand.
        hand: Hand,
        /// Object id in the scene.
        object_id: String,
    },
    /// Amend an earlier event (assistant), by its recorded event id.
    Correction {
        /// Id of the amended event.
        of: u64,
        /// How it is amended.
        action: CorrectionAction,
    },
    /// Liveness check (any role).
    Ping,
}

/// Names of the client message types, for `unknown_message` replies.
pub const CLIENT_BODY_TYPES: &[&str] = &[
    "start_take",
    "stop_take",
    "advance",
    "locomotion_hint",
    "grasp",
    "release",
    "correction",
    "ping",
];

impl ClientBody {
    /// Whether the message only makes sense while a take runs (else `no_take`).
    pub fn needs_take(&self) -> bool {
        !matches!(self, ClientBody::StartTake { .. } | ClientBody::Ping | ClientBody::Advance)
    }

    /// The `type` tag of this body.
    pub fn type_name(&self) -> &'static str {
        match self {
            ClientBody::StartTake { .. } => "start_take",
            ClientBody::StopTake => "stop_take",
            ClientBody::Advance => "advance",
            ClientBody::LocomotionHint { .. } => "locomotion_hint",
            ClientBody::Grasp { .. } => "grasp",
            ClientBody::Release { .. } => "release",
            ClientBody::Correction { .. } => "correction",
            ClientBody::Ping => "ping",
        }
    }
}

/// Error codes of `error` replies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The text is not JSON (or not a JSON object).
    BadJson,
    /// The body `type` is not one this protocol knows.
    UnknownMessage,
    /// The message is larger than [`MAX_CLIENT_MESSAGE_BYTES`].
    TooLarge,
    /// `v` is not [`PROTOCOL_VERSION`].
    WrongVersion,
    /// The sender's role may not send this message.
    Forbidden,
    /// The message needs a running take and none runs (still acknowledged, not recorded).
    NoTake,
    /// The message is JSON of a known type but a field is missing or wrong, or the request
    /// cannot be done now (e.g. start while a take runs).
    BadRequest,
    /// The event was not recorded: the take's recorder failed (e.g. a full disk) or its
    /// event queue is full.
    NotRecorded,
}

/// A protocol-level failure, ready to send back as an `error` reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{code:?}: {message}")]
pub struct ProtocolError {
    /// The client message id, when it could be read.
    pub id: Option<u64>,
    /// What kind of failure.
    pub code: ErrorCode,
    /// Human-readable detail (names the field or value).
    pub message: String,
}

impl ProtocolError {
    /// The `error` reply of this failure.
    pub fn to_reply(&self) -> ServerMessage {
        ServerMessage::Error { id: self.id, code: self.code, message: self.message.clone() }
    }
}

/// Parses one client text message, sorting failures into error codes: size first
/// (`too_large`), then JSON (`bad_json`), version (`wrong_version`), body type
/// (`unknown_message`) and fields (`bad_request`).
pub fn parse_client_message(text: &str) -> Result<ClientMessage, ProtocolError> {
    let err = |id, code, message: String| ProtocolError { id, code, message };
    if text.len() > MAX_CLIENT_MESSAGE_BYTES {
        return Err(err(
            None,
            ErrorCode::TooLarge,
            format!("message of {} bytes, at most {MAX_CLIENT_MESSAGE_BYTES}", text.len()),
        ));
    }
    let value: Value = serde_json::from_str(text)
        .map_err(|e| err(None, ErrorCode::BadJson, format!("not JSON: {e}")))?;
    let Value::Object(obj) = &value else {
        return Err(err(None, ErrorCode::BadJson, "expected a JSON object envelope".into()));
    };
    let id = obj.get("id").and_then(Value::as_u64);
    match obj.get("v").and_then(Value::as_u64) {
        Some(v) if v == u64::from(PROTOCOL_VERSION) => {}
        Some(v) => {
            return Err(err(
                id,
                ErrorCode::WrongVersion,
                format!("protocol version {v}, this server speaks {PROTOCOL_VERSION}"),
            ));
        }
        None => {
            return Err(err(
                id,
                ErrorCode::WrongVersion,
                format!("field 'v' missing or not an integer; expected {PROTOCOL_VERSION}"),
            ));
        }
    }
    let body_type = obj.get("body").and_then(|b| b.get("type")).and_then(Value::as_str);
    match body_type {
        Some(t) if CLIENT_BODY_TYPES.contains(&t) => {}
        Some(t) => {
            return Err(err(
                id,
                ErrorCode::UnknownMessage,
                format!("unknown message type '{t}'; known: {}", CLIENT_BODY_TYPES.join("|")),
            ));
        }
        None => {
            return Err(err(
                id,
                ErrorCode::BadRequest,
                "field 'body.type' missing or not a string".into(),
            ));
        }
    }
    serde_json::from_value(value)
        .map_err(|e| err(id, ErrorCode::BadRequest, format!("bad message fields: {e}")))
}

/// A server-to-client message.
// A status goes out about once a second; boxing it would buy nothing but an allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// Sent once after the upgrade: who the server thinks the client is.
    Welcome {
        /// The role of the token used.
        role: Role,
        /// The server's protocol version.
        protocol: u32,
    },
    /// A client message was accepted.
    Ack {
        /// The client message id.
        id: u64,
        /// True when this (client, id) was seen before: not acted on or recorded again.
        duplicate: bool,
        /// The id of the event recorded for it, when one was recorded.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        event_id: Option<u64>,
        /// The take id, for `start_take` and `stop_take`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        take_id: Option<String>,
    },
    /// A client message was refused (the connection stays open).
    Error {
        /// The client message id, when it could be read.
        id: Option<u64>,
        /// What kind of failure.
        code: ErrorCode,
        /// Detail.
        message: String,
    },
    /// The periodic status report (10 Hz).
    Status(StatusReport),
    /// The current and upcoming instructions, sent on every advance and on connect.
    Instruction {
        /// The instruction shown now, if any.
        current: Option<Instruction>,
        /// What would follow.
        upcoming: Vec<Instruction>,
    },
    /// An event that was recorded (grasp, hint, take start/stop, source gap, ...).
    Event {
        /// The event as recorded.
        event: SessionEvent,
    },
}

/// What the daemon reports at 10 Hz.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct StatusReport {
    /// Host clock now, ns.
    pub host_ns: i64,
    /// The running take, if any.
    pub take: Option<TakeStatus>,
    /// One entry per source.
    pub sources: Vec<SourceStatus>,
    /// The recorder of the running take, if any.
    pub recorder: Option<RecorderStatus>,
    /// The instruction shown now.
    pub instruction: Option<Instruction>,
    /// The VR-to-VICON calibration, once done.
    pub calibration: Option<Calibration>,
    /// Consoles connected now.
    pub clients: u32,
    /// Instructions the plan holds in all (shown so far plus still to come), when the planner
    /// can tell; the actor console shows progress as "n of N".
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instructions_total: Option<u32>,
    /// The newest marker frame and headset pose, for the consoles' top-down views (boxed:
    /// it is large beside the other fields).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<Box<LiveView>>,
}

/// What the consoles draw of the body: the newest marker frame and headset pose, sent with
/// each status report (10 Hz), not every frame.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LiveView {
    /// The frame of `markers` as the marker source names it (e.g. `vicon_z_up_mm`).
    pub marker_frame: String,
    /// Labelled, unoccluded markers of the newest frame, in the source's own units.
    pub markers: Vec<LiveMarker>,
    /// The newest headset pose, in stage space (Y up, metres).
    pub headset: Option<LivePose>,
}

/// One labelled marker of a [`LiveView`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LiveMarker {
    /// Marker label (e.g. `LWRA`).
    pub name: String,
    /// Position in the source's units and frame.
    pub xyz: [f32; 3],
}

/// The headset pose of a [`LiveView`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LivePose {
    /// Position, stage space, metres.
    pub position: [f32; 3],
    /// Orientation quaternion x y z w.
    pub orientation_xyzw: [f32; 4],
    /// Whether the runtime reported both position and orientation as tracked.
    pub tracked: bool,
}

/// The running take.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TakeStatus {
    /// Take id (directory name).
    pub take_id: String,
    /// Take name given at start.
    pub name: String,
    /// Host time of the start, ns.
    pub started_host_ns: i64,
}

/// Live figures of one source.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SourceStatus {
    /// Source name.
    pub name: String,
    /// Whether the source is connected.
    pub up: bool,
    /// Samples received over the last second, Hz.
    pub rate_hz: f64,
    /// Samples received since the daemon started.
    pub received: u64,
    /// Source frame number of the last sample the source produced, if any.
    pub last_frame: Option<u64>,
    /// Frames the source reported missing (gaps).
    pub gap_frames: u64,
    /// Frames that arrived late.
    pub late_frames: u64,
}

/// Live figures of the recorder.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RecorderStatus {
    /// Records written so far in this take.
    pub frames_written: u64,
    /// Records dropped by a full queue (each recorded as a gap).
    pub frames_dropped: u64,
    /// Records waiting in the queue.
    pub queue_depth: u64,
    /// How far the durable data trails the newest record, ms.
    pub lag_ms: f64,
    /// Bytes written so far in this take.
    pub bytes_written: u64,
    /// Host time of the recorder's last completed sync, ns (-1 before the first).
    #[serde(default)]
    pub last_durable_host_ns: i64,
    /// The recorder's error once it has failed: it records nothing more of the take.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::EventKind;

    fn round_trip_client(msg: &ClientMessage) {
        let text = serde_json::to_string(msg).unwrap();
        assert_eq!(&parse_client_message(&text).unwrap(), msg, "{text}");
    }

    #[test]
    fn every_client_body_round_trips() {
        let bodies = vec![
            ClientBody::StartTake { name: "warm up".into() },
            ClientBody::StopTake,
            ClientBody::Advance,
            ClientBody::LocomotionHint { direction: LocomotionDirection::TurnLeft },
            ClientBody::Grasp { hand: Hand::Left, object_id: "cup".into() },
            ClientBody::Release { hand: Hand::Right, object_id: "cup".into() },
            ClientBody::Correction {
                of: 4,
                action: CorrectionAction::SetHand { hand: Hand::Left },
            },
            ClientBody::Ping,
        ];
        assert_eq!(bodies.len(), CLIENT_BODY_TYPES.len());
        for (k, body) in bodies.into_iter().enumerate() {
            let name = body.type_name();
            assert!(CLIENT_BODY_TYPES.contains(&name));
            let msg = ClientMessage::new(k as u64, "c1", body);
            let text = serde_json::to_string(&msg).unwrap();
            assert!(text.contains(&format!("\"type\":\"{name}\"")), "{text}");
            round_trip_client(&msg);
        }
    }

    #[test]
    fn documented_wire_form_parses() {
        let text = r#"{"v":1,"id":7,"client":"ctl","body":{"type":"start_take","name":"a"}}"#;
        let msg = parse_client_message(text).unwrap();
        assert_eq!(msg.id, 7);
        assert_eq!(msg.body, ClientBody::StartTake { name: "a".into() });
    }

    #[test]
    fn failures_get_their_codes() {
        let code = |t: &str| parse_client_message(t).unwrap_err().code;
        assert_eq!(code("{not json"), ErrorCode::BadJson);
        assert_eq!(code("[1,2]"), ErrorCode::BadJson);
        assert_eq!(
            code(r#"{"v":1,"id":1,"client":"c","body":{"type":"dance"}}"#),
            ErrorCode::UnknownMessage
        );
        let e = parse_client_message(r#"{"v":99,"id":3,"client":"c","body":{"type":"ping"}}"#)
            .unwrap_err();
        assert_eq!((e.code, e.id), (ErrorCode::WrongVersion, Some(3)));
        assert_eq!(
            code(r#"{"id":1,"client":"c","body":{"type":"ping"}}"#),
            ErrorCode::WrongVersion
        );
        assert_eq!(
            code(
                r#"{"v":1,"id":1,"client":"c","body":{"type":"grasp","hand":"middle","object_id":"x"}}"#
            ),
            ErrorCode::BadRequest
        );
        assert_eq!(code(r#"{"v":1,"client":"c","body":{"type":"ping"}}"#), ErrorCode::BadRequest);
        let big = format!(
            r#"{{"v":1,"id":1,"client":"c","body":{{"type":"start_take","name":"{}"}}}}"#,
            "x".repeat(MAX_CLIENT_MESSAGE_BYTES)
        );
        assert_eq!(code(&big), ErrorCode::TooLarge);
    }

    #[test]
    fn permissions_follow_the_roles() {
        let start = ClientBody::StartTake { name: "x".into() };
        let grasp = ClientBody::Grasp { hand: Hand::Left, object_id: "o".into() };
        assert!(Role::Controller.may_send(&start));
        assert!(!Role::Assistant.may_send(&start));
        assert!(!Role::Actor.may_send(&start));
        assert!(Role::Assistant.may_send(&grasp));
        assert!(!Role::Actor.may_send(&grasp));
        assert!(!Role::Controller.may_send(&grasp));
        for r in Role::ALL {
            assert!(r.may_send(&ClientBody::Ping));
        }
    }

    #[test]
    fn status_without_the_newer_fields_still_parses() {
        let text = r#"{"host_ns":1,"take":null,"sources":[],"recorder":null,"instruction":null,"calibration":null,"clients":2}"#;
        let s: StatusReport = serde_json::from_str(text).unwrap();
        assert_eq!((s.clients, s.instructions_total, s.live), (2, None, None));
    }

    #[test]
    fn server_messages_round_trip() {
        let instr = Instruction {
            index: 0,
            text: "sit on the sofa".into(),
            motion_type: "sit".into(),
            target_object: Some("sofa".into()),
            goal: Some([1.0, 0.0, 2.0]),
        };
        let msgs = vec![
            ServerMessage::Welcome { role: Role::Actor, protocol: PROTOCOL_VERSION },
            ServerMessage::Ack { id: 3, duplicate: true, event_id: Some(9), take_id: None },
            ServerMessage::Error { id: None, code: ErrorCode::TooLarge, message: "big".into() },
            ServerMessage::Status(StatusReport {
                host_ns: 5,
                sources: vec![SourceStatus {
                    name: "m".into(),
                    last_frame: Some(4),
                    ..Default::default()
                }],
                recorder: Some(RecorderStatus { frames_written: 2, ..Default::default() }),
                instruction: Some(instr.clone()),
                instructions_total: Some(12),
                live: Some(Box::new(LiveView {
                    marker_frame: "vicon_z_up_mm".into(),
                    markers: vec![LiveMarker { name: "LWRA".into(), xyz: [1.0, 2.0, 3.0] }],
                    headset: Some(LivePose {
                        position: [0.0, 1.7, 0.0],
                        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                        tracked: true,
                    }),
                })),
                ..Default::default()
            }),
            ServerMessage::Instruction { current: Some(instr.clone()), upcoming: vec![instr] },
            ServerMessage::Event {
                event: SessionEvent {
                    id: 1,
                    host_ns: 2,
                    origin: "assistant".into(),
                    kind: EventKind::Grasp { hand: Hand::Right, object_id: "cup".into() },
                },
            },
        ];
        for m in msgs {
            let text = serde_json::to_string(&m).unwrap();
            let back: ServerMessage = serde_json::from_str(&text).unwrap();
            assert_eq!(back, m, "{text}");
        }
    }
}
