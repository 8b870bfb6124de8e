//! What a run tells its user: an indicatif progress bar, metrics as JSON lines in
//! `RUN/metrics.jsonl`, and a PNG of the loss curves (`RUN/loss.png`) at the end.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use serde_json::json;

use crate::error::TrainError;

/// The metrics file name.
pub const METRICS: &str = "metrics.jsonl";
/// The loss plot.
pub const LOSS_PNG: &str = "loss.png";

/// Appends JSON lines to `RUN/metrics.jsonl`.
pub struct Metrics {
    file: File,
    path: PathBuf,
}

impl Metrics {
    /// Opens the file: truncated for a new run, appended to on resume.
    pub fn open(dir: &Path, resume: bool) -> Result<Metrics, TrainError> {
        let path = dir.join(METRICS);
        let file = OpenOptions::new()
            .create(true)
            .write(true)
            .append(resume)
            .truncate(!resume)
            .open(&path)
            .map_err(|e| TrainError::Run {
                dir: path.display().to_string(),
                message: e.to_string(),
            })?;
        Ok(Metrics { file, path })
    }

    fn line(&mut self, v: serde_json::Value) -> Result<(), TrainError> {
        writeln!(self.file, "{v}").map_err(|e| TrainError::Run {
            dir: self.path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// One training step.
    pub fn step(
        &mut self,
        step: usize,
        loss: f32,
        sched: Option<f32>,
        lr: f64,
        steps_per_s: f64,
        batch: usize,
    ) -> Result<(), TrainError> {
        self.line(json!({
            "step": step, "loss": loss, "scheduler_loss": sched, "lr": lr,
            "steps_per_s": steps_per_s, "windows_per_s": steps_per_s * batch as f64,
        }))
    }

    /// A validation loss (none without a validation split).
    pub fn val(&mut self, step: usize, loss: Option<f32>) -> Result<(), TrainError> {
        match loss {
            Some(l) => self.line(json!({ "step": step, "val_loss": l })),
            None => Ok(()),
        }
    }
}

/// A bar over steps with the loss and speed as its message; hidden when not wanted.
pub fn progress(show: bool, at: usize, target: usize) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(target as u64);
    bar.set_position(at as u64);
    if let Ok(style) =
        ProgressStyle::with_template("train {bar:30} {pos}/{len} steps  {msg}  eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

/// (step, value) points of a curve.
pub type Series = Vec<(f64, f64)>;

/// The training and validation loss series of a metrics file.
pub fn read_losses(path: &Path) -> (Series, Series) {
    let (mut train, mut val) = (Vec::new(), Vec::new());
    let Ok(f) = File::open(path) else { return (train, val) };
    for line in BufReader::new(f).lines().map_while(Result::ok) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&line) else { continue };
        let step = v["step"].as_f64().unwrap_or(0.0);
        if let Some(l) = v["loss"].as_f64() {
            train.push((step, l));
        }
        if let Some(l) = v["val_loss"].as_f64() {
            val.push((step, l));
        }
    }
    (train, val)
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

/// Draws `RUN/loss.png`: training loss (and its running mean) and validation loss by step.
pub fn loss_plot(dir: &Path) -> Result<PathBuf, String> {
    register_font();
    let (train, val) = read_losses(&dir.join(METRICS));
    if train.is_empty() {
        return Err("no training steps in metrics.jsonl".into());
    }
    let out = dir.join(LOSS_PNG);
    let root = BitMapBackend::new(&out, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let xmax = train.iter().chain(&val).map(|p| p.0).fold(1.0, f64::max);
    let pos = |v: f64| v.max(1e-6);
    let ymax = train.iter().chain(&val).map(|p| pos(p.1)).fold(0.0, f64::max) * 1.25;
    let mut chart = ChartBuilder::on(&root)
        .caption("lingo train: loss", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xmax, 0f64..ymax)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("step")
        .y_desc("Huber loss on the noise")
        .draw()
        .map_err(|e| e.to_string())?;
    let smooth = running_mean(&train, 20);
    chart
        .draw_series(LineSeries::new(
            train.iter().map(|p| (p.0, pos(p.1))),
            RGBColor(190, 200, 230),
        ))
        .map_err(|e| e.to_string())?
        .label("train (per step)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(190, 200, 230)));
    chart
        .draw_series(LineSeries::new(
            smooth.into_iter().map(|p| (p.0, pos(p.1))),
            BLUE.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?
        .label("train (running mean of 20)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
    if !val.is_empty() {
        chart
            .draw_series(LineSeries::new(val.iter().map(|p| (p.0, pos(p.1))), RED.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label("validation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())?;
    Ok(dir.join(LOSS_PNG))
}

fn running_mean(v: &[(f64, f64)], n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for (i, p) in v.iter().enumerate() {
        sum += p.1;
        if i >= n {
            sum -= v[i - n].1;
        }
        out.push((p.0, sum / (i + 1).min(n) as f64));
    }
    out
}
