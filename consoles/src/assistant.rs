//! The assistant console: grasp and release hotkeys per hand, the object chosen from the scene
//! spec nearest to that hand first, a log of what each hand holds, and undo of the last mark
//! within [`crate::console::UNDO_WINDOW`], sent as a correction event (never a deletion).

use std::time::Instant;

use egui::{Key, RichText};
use lingo_schemas::{ClientBody, Hand};

use crate::console::{Console, UNDO_WINDOW, keys_free, refusal_panel, top_bar};
use crate::minimap::{hand_position, objects_by_distance};
use crate::model::hand_index;
use crate::theme;

/// Grasp and release keys per hand: left hand on the left of the keyboard, right on the right.
pub const HAND_KEYS: [(Hand, Key, &str, Key, &str); 2] =
    [(Hand::Left, Key::Q, "Q", Key::A, "A"), (Hand::Right, Key::P, "P", Key::L, "L")];

/// Key of "undo the last mark".
pub const KEY_UNDO: Key = Key::Backspace;

fn hand_name(hand: Hand) -> &'static str {
    match hand {
        Hand::Left => "left",
        Hand::Right => "right",
    }
}

/// The scene's objects for `hand`, nearest first, with their distance in metres when the
/// hand's position is known.
pub fn candidates(c: &Console, hand: Hand) -> Vec<(String, f32)> {
    let Some(spec) = &c.spec else { return Vec::new() };
    let p = c.model.live().and_then(|l| hand_position(l, hand));
    objects_by_distance(spec, p)
}

/// The object a grasp by `hand` names now: the one chosen, else the nearest.
pub fn grasp_object(c: &Console, hand: Hand) -> Option<String> {
    c.view.chosen[hand_index(hand)]
        .clone()
        .or_else(|| candidates(c, hand).into_iter().next().map(|(id, _)| id))
}

/// The object a release by `hand` names: what it holds, else what a grasp would name.
pub fn release_object(c: &Console, hand: Hand) -> Option<String> {
    c.model.held[hand_index(hand)].clone().or_else(|| grasp_object(c, hand))
}

/// Marks a grasp by `hand` (no-op without an object to name).
pub fn grasp(c: &mut Console, hand: Hand) -> Option<u64> {
    let object_id = grasp_object(c, hand)?;
    Some(c.send(ClientBody::Grasp { hand, object_id }))
}

/// Marks a release by `hand`.
pub fn release(c: &mut Console, hand: Hand) -> Option<u64> {
    let object_id = release_object(c, hand)?;
    Some(c.send(ClientBody::Release { hand, object_id }))
}

fn keys(c: &mut Console, ui: &egui::Ui) {
    if !keys_free(ui) {
        return;
    }
    let pressed = |k: Key| ui.input(|i| i.key_pressed(k));
    for (hand, g, _, r, _) in HAND_KEYS {
        if pressed(g) {
            grasp(c, hand);
        }
        if pressed(r) {
            release(c, hand);
        }
    }
    if pressed(KEY_UNDO) {
        c.undo_last(Instant::now());
    }
}

/// Draws the assistant console.
pub fn show(c: &mut Console, ui: &mut egui::Ui) {
    keys(c, ui);
    top_bar(ui, &c.model);
    egui::CentralPanel::default().show(ui, |ui| {
        if refusal_panel(ui, &c.model) {
            return;
        }
        for a in c.model.alerts() {
            ui.label(RichText::new(format!("ALERT: {a}")).color(theme::BAD).strong());
        }
        if let Some(i) = &c.model.current {
            ui.label(theme::big(
                i.text.clone(),
                theme::scaled(ui, 0.04, 18.0, 48.0),
                theme::ACCENT,
            ));
        }
        let now = Instant::now();
        ui.horizontal(|ui| {
            let undo = c.undoable(now).map(|m| {
                let left = UNDO_WINDOW.saturating_sub(now.duration_since(m.at)).as_secs_f32();
                let what = if m.grasp { "grasp" } else { "release" };
                format!("Undo {what} {} ({left:.0} s left)", m.object_id)
            });
            let label = undo.clone().unwrap_or_else(|| "Undo last mark".into());
            if ui.add_enabled(undo.is_some(), egui::Button::new(label)).clicked() {
                c.undo_last(now);
            }
            ui.label(theme::key("Backspace"));
            if undo.is_some() {
                // Keep the countdown and the button's state fresh.
                ui.ctx().request_repaint_after(std::time::Duration::from_millis(250));
            }
        });
        ui.separator();
        let width = ui.available_width() / 2.0 - 8.0;
        ui.horizontal_top(|ui| {
            for (hand, _, gk, _, rk) in HAND_KEYS {
                ui.vertical(|ui| {
                    ui.set_width(width);
                    hand_column(c, ui, hand, gk, rk);
                });
            }
        });
        if let Some((code, msg)) = c.model.errors.back() {
            ui.separator();
            ui.label(RichText::new(format!("refused ({code:?}): {msg}")).color(theme::WARN));
        }
    });
}

fn hand_column(c: &mut Console, ui: &mut egui::Ui, hand: Hand, gk: &str, rk: &str) {
    let h = hand_index(hand);
    let colour = if h == 0 { theme::LEFT_HAND } else { theme::RIGHT_HAND };
    let name = hand_name(hand);
    let size = theme::scaled(ui, 0.03, 16.0, 36.0);
    ui.label(theme::big(format!("{} hand", if h == 0 { "Left" } else { "Right" }), size, colour));
    let held = c.model.held[h].clone().unwrap_or_else(|| "nothing".into());
    ui.label(theme::big(format!("holds: {held}"), size * 0.7, theme::TEXT));
    let options = candidates(c, hand);
    let shown = grasp_object(c, hand).unwrap_or_else(|| "(no scene objects)".into());
    egui::ComboBox::new(("object", h), "object").selected_text(shown).show_ui(ui, |ui| {
        ui.selectable_value(&mut c.view.chosen[h], None, "nearest");
        for (id, d) in &options {
            let text = if d.is_finite() { format!("{id}  {d:.2} m") } else { id.clone() };
            ui.selectable_value(&mut c.view.chosen[h], Some(id.clone()), text);
        }
    });
    ui.horizontal(|ui| {
        if ui.button(format!("Grasp {name}")).clicked() {
            grasp(c, hand);
        }
        ui.label(theme::key(gk));
        if ui.button(format!("Release {name}")).clicked() {
            release(c, hand);
        }
        ui.label(theme::key(rk));
    });
    ui.label(RichText::new("log").color(theme::MUTED));
    for e in c.model.hand_log[h].iter().rev().take(8) {
        ui.label(RichText::new(format!("#{} {}", e.event_id, e.text)).monospace());
    }
}
