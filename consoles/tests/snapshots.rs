//! Rendered snapshots of the three consoles showing the sample session, drawn by the crate's
//! software renderer (no graphics adapter is involved, so these never need to be skipped).
//!
//! Each image is checked for properties that hold whatever the exact pixels are (theme
//! background, the instruction in the accent colour where the layout puts it), then compared
//! with `tests/snapshots/<role>.png`. `UPDATE_SNAPSHOTS=1` (or a missing file) writes the
//! reference; a mismatch writes `<role>.new.png` beside it and fails.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use std::path::PathBuf;

use lingo_consoles::render::Image;
use lingo_consoles::screenshot::{DEFAULT_SIZE, render_console, sample_console};
use lingo_consoles::theme;
use lingo_schemas::Role;

/// A pixel differs when a channel is off by more than this.
const CHANNEL_TOLERANCE: u8 = 40;
/// Largest share of differing pixels that still matches (font hinting, float rounding).
const PIXEL_SHARE: f64 = 0.003;

fn snapshot_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots")
}

fn close(a: [u8; 4], b: egui::Color32, tol: u8) -> bool {
    let b = b.to_array();
    (0..3).all(|k| a[k].abs_diff(b[k]) <= tol)
}

/// Pixels of `colour` (within a tolerance) inside the box `x0..x1 × y0..y1`.
fn count(img: &Image, colour: egui::Color32, x0: u32, x1: u32, y0: u32, y1: u32) -> usize {
    (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| close(img.pixel(x, y), colour, 30))
        .count()
}

fn check_against_reference(role: Role, img: &Image) {
    let dir = snapshot_dir();
    let path = dir.join(format!("{}.png", role.as_str()));
    let update = std::env::var_os("UPDATE_SNAPSHOTS").is_some_and(|v| v != "0");
    if update || !path.exists() {
        std::fs::create_dir_all(&dir).unwrap();
        img.write_png(&path).unwrap();
        println!("snapshot {}: written (UPDATE_SNAPSHOTS or first run)", path.display());
        return;
    }
    let reference = Image::read_png(&path).unwrap();
    assert_eq!((reference.width, reference.height), (img.width, img.height), "snapshot size");
    let differing = img
        .rgba
        .chunks_exact(4)
        .zip(reference.rgba.chunks_exact(4))
        .filter(|(a, b)| (0..4).any(|k| a[k].abs_diff(b[k]) > CHANNEL_TOLERANCE))
        .count();
    let share = differing as f64 / (img.width as f64 * img.height as f64);
    if share > PIXEL_SHARE {
        let new = dir.join(format!("{}.new.png", role.as_str()));
        img.write_png(&new).unwrap();
        panic!(
            "{} differs from its snapshot in {:.2} % of pixels; see {} (UPDATE_SNAPSHOTS=1 accepts it)",
            role.as_str(),
            share * 100.0,
            new.display()
        );
    }
    println!(
        "snapshot {}: {:.3} % pixels differ, within {:.1} %",
        role.as_str(),
        share * 100.0,
        PIXEL_SHARE * 100.0
    );
}

fn render(role: Role) -> Image {
    println!("rendering with the crate's software rasterizer (no GPU adapter needed)");
    let spec = lingo_scene::builtin::spec("living_room").unwrap();
    let mut c = sample_console(role, &spec);
    render_console(&mut c, DEFAULT_SIZE)
}

#[test]
fn actor_snapshot() {
    let img = render(Role::Actor);
    let [w, h] = DEFAULT_SIZE;
    // Theme background in the empty bottom-left corner.
    assert!(close(img.pixel(5, h - 5), theme::BACKGROUND, 2), "{:?}", img.pixel(5, h - 5));
    // The instruction: many accent pixels in the left 60 %, top half.
    let accent = count(&img, theme::ACCENT, 0, w * 6 / 10, 0, h / 2);
    assert!(accent > 2_000, "instruction text in the accent colour: {accent} px");
    // The mini-map on the right: black map area with the goal ring in the accent colour.
    let ring = count(&img, theme::ACCENT, w * 6 / 10, w, 0, h);
    assert!(ring > 50, "goal drawn on the map: {ring} px");
    check_against_reference(Role::Actor, &img);
}

#[test]
fn controller_snapshot() {
    let img = render(Role::Controller);
    let [w, h] = DEFAULT_SIZE;
    // Key labels and the instruction in the accent colour on the left; status colours right.
    assert!(count(&img, theme::ACCENT, 0, w / 2, 0, h) > 500);
    assert!(count(&img, theme::OK, w / 2, w, 0, h / 3) > 50, "sources 'up' in green");
    check_against_reference(Role::Controller, &img);
}

#[test]
fn assistant_snapshot() {
    let img = render(Role::Assistant);
    let [w, h] = DEFAULT_SIZE;
    // Left-hand heading in its colour on the left half, right-hand on the right half.
    assert!(count(&img, theme::LEFT_HAND, 0, w / 2, 0, h / 3) > 100);
    assert!(count(&img, theme::RIGHT_HAND, w / 2, w, 0, h / 3) > 100);
    assert_eq!(count(&img, theme::LEFT_HAND, w / 2, w, 0, h / 3), 0);
    check_against_reference(Role::Assistant, &img);
}

/// Red pixels in the top band (the top bar) of a console's image.
fn red_in_top_band(img: &Image) -> usize {
    count(img, theme::BAD, 0, img.width, 0, 90)
}

#[test]
fn a_failed_recorder_is_a_red_line_on_every_console() {
    // issue 15 item 2: a failed recorder showed nowhere; the take looked as if it ran on.
    let spec = lingo_scene::builtin::spec("living_room").unwrap();
    for role in Role::ALL {
        let mut c = sample_console(role, &spec);
        let before = red_in_top_band(&render_console(&mut c, DEFAULT_SIZE));
        let status = c.model.status.as_mut().unwrap();
        status.recorder.as_mut().unwrap().failure =
            Some("markers-000.arrows: No space left on device (os error 28)".into());
        let img = render_console(&mut c, DEFAULT_SIZE);
        let after = red_in_top_band(&img);
        assert!(
            after > before + 300,
            "{}: red pixels in the top bar {before} -> {after}",
            role.as_str()
        );
        assert!(c.model.alerts().iter().any(|a| a.contains("RECORDER FAILED")));
    }
}
