//! Colours and text sizes that read on a projector: near-black background, white and yellow
//! text, saturated status colours that also carry a word (never colour alone), and text that
//! scales with the window.

use egui::{Color32, FontId, RichText, Visuals};

/// Background of every console.
pub const BACKGROUND: Color32 = Color32::from_rgb(8, 8, 12);
/// Panels and frames.
pub const PANEL: Color32 = Color32::from_rgb(28, 30, 38);
/// Main text.
pub const TEXT: Color32 = Color32::WHITE;
/// The instruction and other things the eye must find first.
pub const ACCENT: Color32 = Color32::from_rgb(255, 214, 10);
/// Secondary text (next step, labels).
pub const MUTED: Color32 = Color32::from_rgb(170, 176, 190);
/// Good state.
pub const OK: Color32 = Color32::from_rgb(60, 220, 110);
/// Warning state.
pub const WARN: Color32 = Color32::from_rgb(255, 150, 30);
/// Bad state and alerts.
pub const BAD: Color32 = Color32::from_rgb(255, 70, 70);
/// The left hand (assistant, mini-map).
pub const LEFT_HAND: Color32 = Color32::from_rgb(80, 170, 255);
/// The right hand.
pub const RIGHT_HAND: Color32 = Color32::from_rgb(255, 110, 200);

/// Applies the dark high-contrast visuals and larger default text to `ctx` (both themes, so
/// a light desktop theme cannot undo it).
pub fn apply(ctx: &egui::Context) {
    let mut v = Visuals::dark();
    v.panel_fill = BACKGROUND;
    v.window_fill = PANEL;
    v.extreme_bg_color = Color32::BLACK;
    v.override_text_color = Some(TEXT);
    v.widgets.inactive.weak_bg_fill = Color32::from_rgb(45, 50, 64);
    v.widgets.hovered.weak_bg_fill = Color32::from_rgb(65, 72, 92);
    v.selection.bg_fill = Color32::from_rgb(40, 90, 170);
    ctx.all_styles_mut(|s| {
        s.visuals = v.clone();
        for (style, font) in s.text_styles.iter_mut() {
            font.size = match style {
                egui::TextStyle::Small => 14.0,
                egui::TextStyle::Heading => 26.0,
                _ => 18.0,
            };
        }
        s.spacing.button_padding = egui::vec2(10.0, 6.0);
    });
}

/// A text size that is `fraction` of the window's shorter side, kept within `[min, max]`
/// points, so layouts scale from a laptop to a projector.
pub fn scaled(ui: &egui::Ui, fraction: f32, min: f32, max: f32) -> f32 {
    let r = ui.ctx().content_rect();
    (r.width().min(r.height()) * fraction).clamp(min, max)
}

/// Text of `size` points in `colour`.
pub fn big(text: impl Into<String>, size: f32, colour: Color32) -> RichText {
    RichText::new(text).font(FontId::proportional(size)).color(colour)
}

/// The key label shown beside a control, e.g. `[N]`.
pub fn key(text: &str) -> RichText {
    RichText::new(format!("[{text}]")).monospace().color(ACCENT)
}
