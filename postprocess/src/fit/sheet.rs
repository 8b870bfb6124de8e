//! A contact sheet of fitted frames for a person to check: per frame two panels, the front
//! view (top; seen from in front of the actor, the actor's left on the image's right) and the
//! side view (bottom; seen from the actor's right, facing right). The views follow each
//! frame's fitted heading and are centred on the pelvis, 1 px = 7.5 mm.
//!
//! Colours: fitted skeleton (root and 21 body joints) light blue with white joints; observed
//! markers red; the fitted model's markers green, joined to their observation by a yellow
//! line when they are more than 1 cm apart.

use std::path::Path;

use lingo_scene::preview::Image;
use nalgebra::Vector3;

use super::marker_model::FIT_JOINTS;
use super::{FrameFit, MarkerObs};

/// Panel width in pixels.
pub const PANEL_W: usize = 240;
/// Panel height in pixels.
pub const PANEL_H: usize = 300;
/// Metres per pixel.
pub const M_PER_PX: f64 = 0.0075;

/// Why a sheet could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SheetError {
    /// Creating or writing the file failed.
    #[error("writing {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("encoding PNG {file}: {reason}")]
    Encode {
        /// The file.
        file: String,
        /// The encoder's message.
        reason: String,
    },
}

fn line(img: &mut Image, a: [f64; 2], b: [f64; 2], thick: isize, c: [u8; 3]) {
    let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()).ceil() as usize).clamp(1, 4000);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let x = (a[0] + (b[0] - a[0]) * t).round() as isize;
        let y = (a[1] + (b[1] - a[1]) * t).round() as isize;
        dot(img, [x as f64, y as f64], thick / 2, c);
    }
}

fn dot(img: &mut Image, p: [f64; 2], r: isize, c: [u8; 3]) {
    let (x, y) = (p[0].round() as isize, p[1].round() as isize);
    for dy in -r..=r {
        for dx in -r..=r {
            img.put(x + dx, y + dy, c);
        }
    }
}

/// Draws the sheet: one column per frame (observed markers and its fit).
/// `parents` is the body's kinematic tree (`BodyModel::parents`).
pub fn draw(frames: &[(&MarkerObs, &FrameFit)], parents: &[Option<usize>]) -> Image {
    let cols = frames.len().max(1);
    let mut img = Image::new(cols * PANEL_W, 2 * PANEL_H, [40, 40, 44]);
    for (c, (obs, fit)) in frames.iter().enumerate() {
        let Some(pelvis) = fit.joints.first().map(|&p| Vector3::from(p)) else { continue };
        let root = match fit.pose.get(..3) {
            Some(r) => [r[0], r[1], r[2]],
            None => [0.0; 3],
        };
        let r0 = lingo_body::kinematics::axis_angle_to_matrix(root);
        let mut fwd = r0 * Vector3::z();
        fwd.y = 0.0;
        let fwd = if fwd.norm() > 1e-6 { fwd.normalize() } else { Vector3::z() };
        let up = Vector3::y();
        let left = up.cross(&fwd);
        for (row, axis) in [(0usize, left), (1, fwd)] {
            let ox = (c * PANEL_W) as f64 + PANEL_W as f64 / 2.0;
            let oy = (row * PANEL_H) as f64 + PANEL_H as f64 * 0.42;
            let proj = |p: Vector3<f64>| {
                let d = p - pelvis;
                [ox + d.dot(&axis) / M_PER_PX, oy - d.dot(&up) / M_PER_PX]
            };
            // panel frame
            let (x0, y0) = ((c * PANEL_W) as f64, (row * PANEL_H) as f64);
            let grey = [90, 90, 96];
            line(&mut img, [x0, y0], [x0 + PANEL_W as f64 - 1.0, y0], 1, grey);
            line(&mut img, [x0, y0], [x0, y0 + PANEL_H as f64 - 1.0], 1, grey);
            for j in 1..FIT_JOINTS.min(fit.joints.len()) {
                if let Some(p) = parents.get(j).copied().flatten() {
                    let a = proj(Vector3::from(fit.joints[p]));
                    let b = proj(Vector3::from(fit.joints[j]));
                    line(&mut img, a, b, 3, [120, 180, 255]);
                }
            }
            for j in 0..FIT_JOINTS.min(fit.joints.len()) {
                dot(&mut img, proj(Vector3::from(fit.joints[j])), 2, [255, 255, 255]);
            }
            for (i, m) in fit.model_markers.iter().enumerate() {
                let pm = proj(Vector3::from(*m));
                if let Some(Some(o)) = obs.get(i) {
                    let o = Vector3::from(*o);
                    let po = proj(o);
                    if (o - Vector3::from(*m)).norm() > 0.01 {
                        line(&mut img, pm, po, 1, [255, 220, 60]);
                    }
                    dot(&mut img, po, 2, [230, 50, 50]);
                }
                dot(&mut img, pm, 1, [60, 220, 90]);
            }
        }
    }
    img
}

/// Writes an image as an 8-bit RGB PNG.
pub fn write_png(path: &Path, img: &Image) -> Result<(), SheetError> {
    let file = path.display().to_string();
    let f = std::fs::File::create(path)
        .map_err(|source| SheetError::Io { file: file.clone(), source })?;
    let mut enc =
        png::Encoder::new(std::io::BufWriter::new(f), img.width as u32, img.height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let enc_err =
        |e: png::EncodingError| SheetError::Encode { file: file.clone(), reason: e.to_string() };
    let mut w = enc.write_header().map_err(enc_err)?;
    w.write_image_data(&img.rgb).map_err(enc_err)?;
    w.finish().map_err(enc_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_land_where_the_views_put_them() {
        // actor facing +Z with the pelvis at 1 m; one marker 0.3 m to its left (+X) and
        // 0.15 m in front (+Z), 0.3 m up
        let mut joints = vec![[0.0, 1.0, 0.0]; 55];
        joints[3] = [0.0, 1.1, 0.0];
        let fit = FrameFit {
            pose: vec![0.0; 165],
            trans: [0.0; 3],
            marker_rms_m: 0.0,
            marker_residual_m: vec![Some(0.0)],
            iterations: 1,
            fitted: true,
            joints,
            model_markers: vec![[0.3, 1.3, 0.15]],
        };
        let obs: MarkerObs = vec![Some([0.3, 1.3, 0.15])];
        let parents = lingo_body::BodyModel::builtin().parents().to_vec();
        let img = draw(&[(&obs, &fit)], &parents);
        assert_eq!((img.width, img.height), (PANEL_W, 2 * PANEL_H));
        let red = [230, 50, 50];
        let cx = PANEL_W as f64 / 2.0;
        let cy = PANEL_H as f64 * 0.42;
        let up = (0.3 / M_PER_PX).round();
        // front view: left of the actor is right in the image
        let (x, y) = ((cx + (0.3 / M_PER_PX).round()) as usize, (cy - up) as usize);
        let near = |img: &Image, x: usize, y: usize| {
            (x - 2..=x + 2).any(|xx| (y - 2..=y + 2).any(|yy| img.pixel(xx, yy) == Some(red)))
        };
        assert!(near(&img, x, y), "front view marker not at ({x}, {y})");
        // side view: forward is right in the image
        let (x, y) =
            ((cx + (0.15 / M_PER_PX).round()) as usize, (PANEL_H as f64 + cy - up) as usize);
        assert!(near(&img, x, y), "side view marker not at ({x}, {y})");
        // and the pelvis is drawn white at the panel centre
        assert_eq!(img.pixel(cx as usize, cy as usize), Some([255, 255, 255]));
    }

    #[test]
    fn writing_to_a_missing_directory_names_the_file() {
        let img = Image::new(4, 4, [0, 0, 0]);
        let path = std::path::Path::new("/nonexistent-dir-for-lingo/sheet.png");
        let err = write_png(path, &img).unwrap_err().to_string();
        assert!(err.contains("/nonexistent-dir-for-lingo/sheet.png"), "{err}");
    }
}
