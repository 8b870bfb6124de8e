//! Screenshots of the three consoles without a daemon or a GPU: each console is fed a sample
//! session (the same server messages a daemon sends: welcome, status with a live view,
//! instructions, recorded events) built from a scene's spec, and rendered offscreen by
//! [`crate::render`].

use std::path::{Path, PathBuf};

use lingo_scene::InteractionSpec;
use lingo_scene::spec::{Mobility, SceneObject};
use lingo_schemas::control::{
    LiveMarker, LivePose, LiveView, RecorderStatus, SourceStatus, StatusReport, TakeStatus,
};
use lingo_schemas::{
    EventKind, Hand, Instruction, LocomotionDirection, PROTOCOL_VERSION, Role, ServerMessage,
    SessionEvent,
};

use crate::client::Connection;
use crate::console::Console;
use crate::minimap::hand_marker_names;
use crate::render::{Image, ImageError, render};

/// Default screenshot size, pixels (a 720p projector).
pub const DEFAULT_SIZE: [u32; 2] = [1280, 720];

fn instruction(
    index: u32,
    text: String,
    motion: &str,
    object: Option<&str>,
    goal: Option<[f64; 3]>,
) -> Instruction {
    Instruction {
        index,
        text,
        motion_type: motion.into(),
        target_object: object.map(str::to_string),
        goal,
    }
}

/// The server messages of a sample session in `spec`'s scene: a take running, the actor
/// walking to the first static object with a hand-held one in the left hand, a locomotion hint
/// given, in the order a daemon would send them.
pub fn sample_session(spec: &InteractionSpec) -> Vec<ServerMessage> {
    let stat = spec.objects.iter().find(|o| o.mobility == Mobility::Static);
    let held = spec.objects.iter().find(|o| o.mobility == Mobility::HandHeld);
    let centre = spec.bounds.center();
    let (walk, upcoming) = sample_instructions(stat);
    // The actor between the room's centre and the goal, facing it; hands at the hips.
    let actor = [centre[0], 0.0, centre[2]];
    let status = sample_status(&walk, actor);
    let event = |id: u64, origin: &str, kind: EventKind| ServerMessage::Event {
        event: SessionEvent {
            id,
            host_ns: 12_000_000_000 + id as i64 * 4_000_000_000,
            origin: origin.into(),
            kind,
        },
    };
    let mut msgs = vec![
        ServerMessage::Welcome { role: Role::Actor, protocol: PROTOCOL_VERSION },
        event(
            1,
            "controller",
            EventKind::TakeStart { take_id: "20261214-003-kitchen".into(), name: "kitchen".into() },
        ),
    ];
    if let Some(h) = held {
        msgs.push(event(
            7,
            "assistant",
            EventKind::Grasp { hand: Hand::Left, object_id: h.id.clone() },
        ));
    }
    msgs.push(event(8, "controller", EventKind::InstructionAdvanced(walk.clone())));
    msgs.push(event(9, "daemon", EventKind::InstructionShown(walk.clone())));
    msgs.push(ServerMessage::Instruction { current: Some(walk), upcoming });
    msgs.push(event(
        10,
        "controller",
        EventKind::LocomotionHint { direction: LocomotionDirection::Right },
    ));
    msgs.push(ServerMessage::Status(status));
    msgs
}

/// The sample's current instruction (walk to the static object `stat`, or a window) and the
/// three that follow it.
fn sample_instructions(stat: Option<&SceneObject>) -> (Instruction, Vec<Instruction>) {
    let goal = stat.map(|o| {
        let c = o.aabb.center();
        [f64::from(c[0]), 0.0, f64::from(o.aabb.max[2]) + 0.5]
    });
    let target = stat.map(|o| o.id.as_str());
    let walk = instruction(
        3,
        format!("walk to the {}", stat.map_or("window", |o| o.category.as_str())),
        "walk_forward",
        target,
        goal,
    );
    let upcoming = vec![
        instruction(
            4,
            format!("sit down on the {}", stat.map_or("chair", |o| o.category.as_str())),
            "sit",
            target,
            None,
        ),
        instruction(5, "stand up".into(), "stand_up", None, None),
        instruction(6, "turn left".into(), "turn_left", None, None),
    ];
    (walk, upcoming)
}

/// Live markers (VICON frame, mm) of an actor standing at `actor`: the hand markers at the
/// hips and a column of body markers.
fn sample_markers(actor: [f32; 3]) -> Vec<LiveMarker> {
    let (hx, hz) = (actor[0], actor[2]);
    let vicon = |p: [f32; 3]| [p[0] * 1000.0, -p[2] * 1000.0, p[1] * 1000.0];
    let mut markers = Vec::new();
    for (hand, dx) in [(Hand::Left, -0.25f32), (Hand::Right, 0.25)] {
        for (k, name) in hand_marker_names(hand).iter().enumerate() {
            let p = [hx + dx, 0.9, hz - 0.03 * k as f32];
            markers.push(LiveMarker { name: (*name).into(), xyz: vicon(p) });
        }
    }
    for (k, name) in
        ["LFHD", "RFHD", "C7", "STRN", "LFWT", "RFWT", "LANK", "RANK"].iter().enumerate()
    {
        let side = if k % 2 == 0 { -0.12 } else { 0.12 };
        let height = 1.7 - 0.22 * k as f32;
        markers.push(LiveMarker {
            name: (*name).into(),
            xyz: vicon([hx + side, height.max(0.1), hz]),
        });
    }
    markers
}

/// The daemon's status mid-take: both sources up, the recorder writing, instruction `walk`
/// current, and the live view of the actor at `actor`.
fn sample_status(walk: &Instruction, actor: [f32; 3]) -> StatusReport {
    let (hx, hz) = (actor[0], actor[2]);
    StatusReport {
        host_ns: 95_000_000_000,
        take: Some(TakeStatus {
            take_id: "20261214-003-kitchen".into(),
            name: "kitchen".into(),
            started_host_ns: 12_000_000_000,
        }),
        sources: sample_sources(),
        recorder: Some(RecorderStatus {
            frames_written: 17_380,
            frames_dropped: 0,
            queue_depth: 4,
            lag_ms: 38.0,
            bytes_written: 7_340_032,
            last_durable_host_ns: 144_800_000_000,
            failure: None,
        }),
        instruction: Some(walk.clone()),
        calibration: None,
        clients: 3,
        instructions_total: Some(12),
        live: Some(Box::new(LiveView {
            marker_frame: "vicon_z_up_mm".into(),
            markers: sample_markers(actor),
            headset: Some(LivePose {
                position: [hx, 1.7, hz],
                // Facing +Z (180° about +Y from OpenXR's −Z view direction).
                orientation_xyzw: [0.0, 1.0, 0.0, 0.0],
                tracked: true,
            }),
        })),
    }
}

/// The sample's two sources: the simulated markers and headset, both up.
fn sample_sources() -> Vec<SourceStatus> {
    vec![
        SourceStatus {
            name: "sim-markers".into(),
            up: true,
            rate_hz: 120.0,
            received: 9_960,
            last_frame: Some(9_960),
            gap_frames: 3,
            late_frames: 0,
        },
        SourceStatus {
            name: "sim-headset".into(),
            up: true,
            rate_hz: 90.0,
            received: 7_470,
            last_frame: Some(7_469),
            gap_frames: 0,
            late_frames: 1,
        },
    ]
}

/// An offline console of `role` that has seen the sample session of `spec`.
pub fn sample_console(role: Role, spec: &InteractionSpec) -> Console {
    let mut c = Console::new(role, None, Some(spec.clone()));
    for m in sample_session(spec) {
        c.apply(m);
    }
    c.model.connection = Connection::Connected;
    c
}

/// Renders a console offscreen at `size` pixels (a few passes, so panels settle).
pub fn render_console(console: &mut Console, size: [u32; 2]) -> Image {
    render(size[0], size[1], 1.0, 4, |_| {}, |ui| console.ui(ui))
}

/// Writes `<dir>/<role>.png` for the three consoles showing the sample session of `spec`;
/// returns the files written.
pub fn write_screenshots(
    dir: &Path,
    spec: &InteractionSpec,
    size: [u32; 2],
) -> Result<Vec<PathBuf>, ImageError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| ImageError::Io { file: dir.display().to_string(), source })?;
    let mut out = Vec::new();
    for role in Role::ALL {
        let mut c = sample_console(role, spec);
        let img = render_console(&mut c, size);
        let path = dir.join(format!("{}.png", role.as_str()));
        img.write_png(&path)?;
        out.push(path);
    }
    Ok(out)
}
