//! The report's pictures: each metric as bars with their 95% intervals, one bar per protocol,
//! and a top-down map of the locomotion trajectories with the frames that penetrate the
//! scene marked.

use std::path::Path;

use lingo_scene::grid::OccupancyGrid;
use lingo_scene::preview::{TopDownOverlay, top_down};
use lingo_scene::walkable::WalkableMap;
use plotters::prelude::*;

use crate::error::EvalError;
use crate::protocol::{Trial, TrialTrack};

fn plot_err(path: &Path, e: impl std::fmt::Display) -> EvalError {
    EvalError::Protocol(format!("{}: drawing: {e}", path.display()))
}

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // egui's bundled Ubuntu Light, so the plot needs no system fonts
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            epaint_default_fonts::UBUNTU_LIGHT,
        );
    });
}

/// One bar: a group label (the protocol), a value and its 95% half-width.
pub type Bar = (String, f64, f64);

/// Draws `metrics` (name and its bars) as a grid of bar charts into `path` (PNG).
pub fn metric_bars(path: &Path, metrics: &[(String, Vec<Bar>)]) -> Result<(), EvalError> {
    register_font();
    let cols = 4;
    let rows = metrics.len().div_ceil(cols).max(1);
    let root = BitMapBackend::new(path, (1200, 300 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(path, e))?;
    let cells = root.split_evenly((rows, cols));
    for ((name, bars), cell) in metrics.iter().zip(cells.iter()) {
        let finite: Vec<&Bar> = bars.iter().filter(|b| b.1.is_finite()).collect();
        let top = finite.iter().map(|b| b.1 + b.2.max(0.0)).fold(0.0, f64::max).max(1e-9) * 1.2;
        let mut chart = ChartBuilder::on(cell)
            .caption(name, ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(28)
            .y_label_area_size(52)
            .build_cartesian_2d(-0.5f64..bars.len().max(1) as f64 - 0.5, 0f64..top)
            .map_err(|e| plot_err(path, e))?;
        let labels: Vec<String> = bars.iter().map(|b| b.0.clone()).collect();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(bars.len().max(1))
            .x_label_formatter(&|x| {
                let near = (x - x.round()).abs() < 1e-6 && *x >= 0.0;
                if near {
                    labels.get(x.round() as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(|e| plot_err(path, e))?;
        for (i, b) in bars.iter().enumerate().filter(|(_, b)| b.1.is_finite()) {
            let x = i as f64;
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.3, 0.0), (x + 0.3, b.1)],
                    BLUE.mix(0.6).filled(),
                )))
                .map_err(|e| plot_err(path, e))?;
            let (lo, hi) = ((b.1 - b.2).max(0.0), b.1 + b.2);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    BLACK.stroke_width(2),
                )))
                .map_err(|e| plot_err(path, e))?;
        }
    }
    root.present().map_err(|e| plot_err(path, e))
}

/// Draws the locomotion `tracks` over the top-down map of `grid` into `path` (PNG): each
/// pelvis path in blue, its frames inside the scene as red dots, the start as a black dot and
/// the goal as a green ring.
pub fn trajectories(
    path: &Path,
    grid: &OccupancyGrid,
    walkable: &WalkableMap,
    tracks: &[(Trial, TrialTrack)],
) -> Result<(), EvalError> {
    let s = 2usize;
    let mut img = top_down(grid, Some(walkable), &TopDownOverlay::default(), s);
    let (o, cell) = (grid.origin(), grid.cell());
    let px = |x: f32, z: f32| [(x - o[0]) / cell * s as f32, (z - o[2]) / cell * s as f32];
    for (trial, track) in tracks {
        for w in track.pelvis.windows(2) {
            img.line(px(w[0][0], w[0][2]), px(w[1][0], w[1][2]), 2, [40, 80, 230]);
        }
        for (p, hit) in track.pelvis.iter().zip(&track.penetrating) {
            if *hit {
                img.disc(px(p[0], p[2]), 3.0, [220, 30, 30]);
            }
        }
        let [x, z] = trial.start.0;
        img.disc(px(x, z), 4.0, [0, 0, 0]);
        let g = px(trial.goal[0], trial.goal[2]);
        img.disc(g, 6.0, [20, 160, 40]);
        img.disc(g, 3.0, [255, 255, 255]);
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|e| plot_err(path, e))?;
        w.write_image_data(&img.rgb).map_err(|e| plot_err(path, e))?;
    }
    std::fs::write(path, bytes).map_err(|e| plot_err(path, e))
}
