//! The controller console: starts and stops named takes, shows the current and upcoming
//! instructions with "next instruction" as a button and a key, sends locomotion hints with the
//! arrow keys, and shows live status (source rates, drops, recorder lag, headset tracking,
//! calibration residual), alerts and the top-down view with markers and headset pose.

use egui::{Key, RichText};
use lingo_schemas::{ClientBody, LocomotionDirection};

use crate::console::{Console, keys_free, refusal_panel, top_bar};
use crate::minimap::{self, MapContent};
use crate::theme;

/// Key of "next instruction".
pub const KEY_NEXT: Key = Key::N;
/// Key that starts a take.
pub const KEY_START: Key = Key::F5;
/// Key that stops the take.
pub const KEY_STOP: Key = Key::F8;

/// The locomotion hint keys: arrows walk, Q and E turn, X stops.
pub const HINT_KEYS: [(Key, LocomotionDirection, &str); 7] = [
    (Key::ArrowUp, LocomotionDirection::Forward, "↑"),
    (Key::ArrowDown, LocomotionDirection::Backward, "↓"),
    (Key::ArrowLeft, LocomotionDirection::Left, "←"),
    (Key::ArrowRight, LocomotionDirection::Right, "→"),
    (Key::Q, LocomotionDirection::TurnLeft, "Q"),
    (Key::E, LocomotionDirection::TurnRight, "E"),
    (Key::X, LocomotionDirection::Stop, "X"),
];

fn direction_label(d: LocomotionDirection) -> &'static str {
    match d {
        LocomotionDirection::Forward => "Forward",
        LocomotionDirection::Backward => "Backward",
        LocomotionDirection::Left => "Left",
        LocomotionDirection::Right => "Right",
        LocomotionDirection::TurnLeft => "Turn left",
        LocomotionDirection::TurnRight => "Turn right",
        LocomotionDirection::Stop => "Stop",
    }
}

fn start(c: &mut Console) {
    let name = c.view.take_name.trim().to_string();
    let name = if name.is_empty() { "take".to_string() } else { name };
    c.send(ClientBody::StartTake { name });
}

/// Reads the controller's keys (when no text field has focus).
fn keys(c: &mut Console, ui: &egui::Ui) {
    if !keys_free(ui) {
        return;
    }
    let pressed = |k: Key| ui.input(|i| i.key_pressed(k));
    if pressed(KEY_NEXT) {
        c.send(ClientBody::Advance);
    }
    if pressed(KEY_START) {
        start(c);
    }
    if pressed(KEY_STOP) {
        c.send(ClientBody::StopTake);
    }
    for (k, d, _) in HINT_KEYS {
        if pressed(k) {
            c.send(ClientBody::LocomotionHint { direction: d });
        }
    }
}

/// Draws the controller console.
pub fn show(c: &mut Console, ui: &mut egui::Ui) {
    keys(c, ui);
    top_bar(ui, &c.model);
    egui::Panel::bottom("events").show(ui, |ui| events(c, ui));
    egui::Panel::right("status")
        .default_size(ui.ctx().content_rect().width() * 0.4)
        .show(ui, |ui| status(c, ui));
    egui::CentralPanel::default().show(ui, |ui| {
        if refusal_panel(ui, &c.model) {
            return;
        }
        for a in c.model.alerts() {
            ui.label(RichText::new(format!("ALERT: {a}")).color(theme::BAD).strong());
        }
        takes(c, ui);
        ui.separator();
        instructions(c, ui);
        ui.separator();
        hints(c, ui);
    });
}

fn takes(c: &mut Console, ui: &mut egui::Ui) {
    ui.horizontal(|ui| {
        let label = ui.label("Take name");
        ui.add(egui::TextEdit::singleline(&mut c.view.take_name).desired_width(180.0))
            .labelled_by(label.id);
        let running = c.model.take_id().is_some();
        if ui.add_enabled(!running, egui::Button::new("Start take")).clicked() {
            start(c);
        }
        ui.label(theme::key("F5"));
        if ui.add_enabled(running, egui::Button::new("Stop take")).clicked() {
            c.send(ClientBody::StopTake);
        }
        ui.label(theme::key("F8"));
    });
}

fn instructions(c: &mut Console, ui: &mut egui::Ui) {
    let size = theme::scaled(ui, 0.035, 18.0, 44.0);
    let m = &c.model;
    let progress = match m.progress() {
        Some((n, Some(t))) => format!("Instruction {n} of {t}"),
        Some((n, None)) => format!("Instruction {n}"),
        None => "No instruction shown yet".into(),
    };
    ui.label(RichText::new(progress).color(theme::MUTED));
    match &m.current {
        Some(i) => ui.label(theme::big(i.text.clone(), size, theme::ACCENT)),
        None => ui.label(theme::big("—", size, theme::MUTED)),
    };
    for (k, i) in m.upcoming.iter().enumerate() {
        ui.label(RichText::new(format!("then {}: {}", k + 1, i.text)).color(theme::MUTED));
    }
    ui.horizontal(|ui| {
        if ui.button(RichText::new("Next instruction").size(size * 0.6)).clicked() {
            c.send(ClientBody::Advance);
        }
        ui.label(theme::key("N"));
    });
}

fn hints(c: &mut Console, ui: &mut egui::Ui) {
    ui.label(RichText::new("Locomotion hints to the actor").strong());
    egui::Grid::new("hints").num_columns(2).show(ui, |ui| {
        for (_, d, key) in HINT_KEYS {
            if ui.button(direction_label(d)).clicked() {
                c.send(ClientBody::LocomotionHint { direction: d });
            }
            ui.label(theme::key(key));
            ui.end_row();
        }
    });
}

fn status(c: &mut Console, ui: &mut egui::Ui) {
    let m = &c.model;
    ui.heading("Live status");
    match &m.status {
        None => {
            ui.label(RichText::new("no status yet").color(theme::MUTED));
        }
        Some(s) => {
            egui::Grid::new("sources").num_columns(5).striped(true).show(ui, |ui| {
                for h in ["source", "state", "rate", "gaps", "late"] {
                    ui.label(RichText::new(h).color(theme::MUTED));
                }
                ui.end_row();
                for src in &s.sources {
                    ui.label(&src.name);
                    if src.up {
                        ui.label(RichText::new("up").color(theme::OK));
                    } else {
                        ui.label(RichText::new("DOWN").color(theme::BAD).strong());
                    }
                    ui.label(format!("{:.0} Hz", src.rate_hz));
                    ui.label(src.gap_frames.to_string());
                    ui.label(src.late_frames.to_string());
                    ui.end_row();
                }
            });
            match &s.recorder {
                Some(r) => {
                    let lag = if r.lag_ms > 500.0 { theme::BAD } else { theme::TEXT };
                    ui.label(format!(
                        "recorder: {} written, {} dropped, queue {}",
                        r.frames_written, r.frames_dropped, r.queue_depth
                    ));
                    ui.label(RichText::new(format!("recorder lag {:.0} ms", r.lag_ms)).color(lag));
                    if let Some(f) = &r.failure {
                        let text = format!("recorder FAILED: {f}");
                        ui.label(RichText::new(text).color(theme::BAD).strong());
                    }
                }
                None => {
                    ui.label(RichText::new("recorder idle (no take)").color(theme::MUTED));
                }
            }
            let headset = s.live.as_ref().and_then(|l| l.headset.as_ref());
            match headset {
                Some(h) if h.tracked => ui.label(RichText::new("headset tracked").color(theme::OK)),
                Some(_) => ui.label(RichText::new("headset NOT tracked").color(theme::BAD)),
                None => ui.label(RichText::new("no headset pose").color(theme::WARN)),
            };
            match &s.calibration {
                Some(cal) => {
                    ui.label(format!("calibration residual {:.1} mm", cal.rms_residual_m * 1000.0))
                }
                None => ui.label(RichText::new("not calibrated").color(theme::WARN)),
            };
            ui.label(format!("consoles connected: {}", s.clients));
        }
    }
    ui.separator();
    let side = ui.available_width().min(ui.available_height() - 8.0).max(80.0);
    let content = MapContent {
        spec: c.spec.as_ref(),
        live: m.live(),
        goal: m.current.as_ref().and_then(|i| i.goal),
        target: m.current.as_ref().and_then(|i| i.target_object.as_deref()),
        markers: true,
    };
    minimap::show(ui, egui::vec2(side, side), &content);
}

fn events(c: &mut Console, ui: &mut egui::Ui) {
    ui.label(RichText::new("Recorded events").color(theme::MUTED));
    for e in c.model.events.iter().rev().take(4) {
        ui.label(
            RichText::new(format!("#{} {} {}", e.id, e.origin, e.kind.name())).monospace().small(),
        );
    }
    if let Some((code, msg)) = c.model.errors.back() {
        ui.label(RichText::new(format!("refused ({code:?}): {msg}")).color(theme::WARN));
    }
}
