//! The actor console: what the headset mirror or a desktop shows the actor. The instruction
//! in large high-contrast text, the next step, progress (n of N), the controller's locomotion
//! hint, and for instructions with a goal a top-down mini-map with the goal and the actor.

use lingo_schemas::LocomotionDirection;

use crate::console::{Console, refusal_panel, top_bar};
use crate::minimap::{self, MapContent};
use crate::theme;

/// The words shown for a locomotion hint.
pub fn hint_text(d: LocomotionDirection) -> &'static str {
    match d {
        LocomotionDirection::Forward => "walk forward",
        LocomotionDirection::Backward => "walk backward",
        LocomotionDirection::Left => "walk to the left",
        LocomotionDirection::Right => "walk to the right",
        LocomotionDirection::TurnLeft => "turn left",
        LocomotionDirection::TurnRight => "turn right",
        LocomotionDirection::Stop => "stop",
    }
}

/// Draws the actor console.
pub fn show(c: &mut Console, ui: &mut egui::Ui) {
    top_bar(ui, &c.model);
    egui::CentralPanel::default().show(ui, |ui| {
        if refusal_panel(ui, &c.model) {
            return;
        }
        let m = &c.model;
        let goal = m.current.as_ref().and_then(|i| i.goal);
        let map_wanted = goal.is_some() && (c.spec.is_some() || m.live().is_some());
        let full = ui.available_size();
        let text_width = if map_wanted { full.x * 0.6 } else { full.x };
        let big = theme::scaled(ui, 0.085, 28.0, 120.0);
        ui.horizontal_top(|ui| {
            ui.vertical(|ui| {
                ui.set_width(text_width);
                if let Some((n, total)) = m.progress() {
                    let p = match total {
                        Some(t) => format!("Step {n} of {t}"),
                        None => format!("Step {n}"),
                    };
                    ui.label(theme::big(p, big * 0.35, theme::MUTED));
                }
                ui.add_space(big * 0.2);
                match &m.current {
                    Some(i) => {
                        ui.label(theme::big(i.text.clone(), big, theme::ACCENT));
                    }
                    None => {
                        ui.label(theme::big(
                            "Waiting for the first instruction",
                            big * 0.6,
                            theme::MUTED,
                        ));
                    }
                }
                ui.add_space(big * 0.4);
                if let Some((d, _)) = m.hint {
                    ui.label(theme::big(hint_text(d), big * 0.7, theme::OK));
                    ui.add_space(big * 0.3);
                }
                if let Some(next) = m.upcoming.first() {
                    ui.label(theme::big(format!("Next: {}", next.text), big * 0.4, theme::MUTED));
                }
            });
            if map_wanted {
                let side = (full.x - text_width - 16.0).min(full.y - 8.0).max(64.0);
                let content = MapContent {
                    spec: c.spec.as_ref(),
                    live: m.live(),
                    goal,
                    target: m.current.as_ref().and_then(|i| i.target_object.as_deref()),
                    markers: false,
                };
                minimap::show(ui, egui::vec2(side, side), &content);
            }
        });
    });
}
