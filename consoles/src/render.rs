//! Offscreen rendering without a GPU: egui's own tessellation into triangles, rasterized here
//! in software (barycentric coverage with a top-left fill rule, bilinear texture sampling,
//! premultiplied-alpha blending as egui's painters do), then written as PNG.
//!
//! This is what `lingo console screenshot` and the snapshot tests use, so screenshots need no
//! graphics adapter at all (no wgpu, no GL); they differ from a GPU's output only in
//! anti-aliasing details.

use std::collections::HashMap;
use std::path::Path;

use egui::epaint::{ClippedPrimitive, ImageData, Primitive, TextureId, Vertex};
use egui::{Color32, Pos2, Rect, Vec2};

/// An RGBA image, 8 bits per channel, rows top to bottom.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `width × height × 4` bytes.
    pub rgba: Vec<u8>,
}

/// Why a PNG could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// File system error.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The error.
        source: std::io::Error,
    },
    /// PNG encoding failed.
    #[error("{file}: PNG encoding: {message}")]
    Encode {
        /// The file.
        file: String,
        /// What failed.
        message: String,
    },
    /// PNG decoding failed or the file is not 8-bit RGBA.
    #[error("{file}: {message}")]
    Decode {
        /// The file.
        file: String,
        /// What is wrong.
        message: String,
    },
}

impl Image {
    /// An image filled with `c`.
    pub fn filled(width: u32, height: u32, c: Color32) -> Image {
        let px = c.to_array();
        let rgba = px.iter().copied().cycle().take(width as usize * height as usize * 4).collect();
        Image { width, height, rgba }
    }

    /// The pixel at (x, y) as RGBA.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        let i = (y as usize * self.width as usize + x as usize) * 4;
        [self.rgba[i], self.rgba[i + 1], self.rgba[i + 2], self.rgba[i + 3]]
    }

    /// Writes the image as an 8-bit RGBA PNG.
    pub fn write_png(&self, path: &Path) -> Result<(), ImageError> {
        let file = path.display().to_string();
        let f = std::fs::File::create(path)
            .map_err(|source| ImageError::Io { file: file.clone(), source })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), self.width, self.height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let enc_err = |e: png::EncodingError| ImageError::Encode {
            file: file.clone(),
            message: e.to_string(),
        };
        let mut w = enc.write_header().map_err(enc_err)?;
        w.write_image_data(&self.rgba).map_err(enc_err)?;
        w.finish().map_err(enc_err)?;
        Ok(())
    }

    /// Reads an 8-bit RGBA PNG (as written by [`Image::write_png`]).
    pub fn read_png(path: &Path) -> Result<Image, ImageError> {
        let file = path.display().to_string();
        let f = std::fs::File::open(path)
            .map_err(|source| ImageError::Io { file: file.clone(), source })?;
        let dec_err = |message: String| ImageError::Decode { file: file.clone(), message };
        let mut reader = png::Decoder::new(std::io::BufReader::new(f))
            .read_info()
            .map_err(|e| dec_err(e.to_string()))?;
        let size = reader.output_buffer_size().ok_or_else(|| dec_err("image too large".into()))?;
        let mut buf = vec![0; size];
        let info = reader.next_frame(&mut buf).map_err(|e| dec_err(e.to_string()))?;
        if info.color_type != png::ColorType::Rgba || info.bit_depth != png::BitDepth::Eight {
            return Err(dec_err(format!(
                "expected 8-bit RGBA, found {:?} {:?}",
                info.color_type, info.bit_depth
            )));
        }
        buf.truncate(info.buffer_size());
        Ok(Image { width: info.width, height: info.height, rgba: buf })
    }
}

/// A texture as egui sent it (premultiplied sRGB).
struct Texture {
    size: [usize; 2],
    pixels: Vec<Color32>,
}

impl Texture {
    fn sample(&self, uv: Pos2) -> [f32; 4] {
        let [w, h] = self.size;
        if w == 0 || h == 0 {
            return [255.0; 4];
        }
        let x = (uv.x * w as f32 - 0.5).clamp(0.0, (w - 1) as f32);
        let y = (uv.y * h as f32 - 0.5).clamp(0.0, (h - 1) as f32);
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let at = |xx: usize, yy: usize| self.pixels[yy * w + xx].to_array().map(f32::from);
        let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
        let mut out = [0.0; 4];
        for k in 0..4 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            out[k] = top + (bottom - top) * fy;
        }
        out
    }
}

/// Renders `frames` passes of `ui` into a `width × height` pixel image at
/// `pixels_per_point`, and rasterizes the last pass. A few passes let egui settle layouts
/// that depend on the previous frame (panels, combo sizes).
pub fn render(
    width: u32,
    height: u32,
    pixels_per_point: f32,
    frames: usize,
    ctx_setup: impl FnOnce(&egui::Context),
    mut ui: impl FnMut(&mut egui::Ui),
) -> Image {
    let ctx = egui::Context::default();
    ctx_setup(&ctx);
    let mut textures: HashMap<TextureId, Texture> = HashMap::new();
    let points = Vec2::new(width as f32, height as f32) / pixels_per_point;
    let mut primitives = Vec::new();
    let mut ppp = pixels_per_point;
    for frame in 0..frames.max(1) {
        let mut input = egui::RawInput {
            screen_rect: Some(Rect::from_min_size(Pos2::ZERO, points)),
            time: Some(frame as f64 / 30.0),
            predicted_dt: 1.0 / 30.0,
            ..Default::default()
        };
        input.viewports.entry(input.viewport_id).or_default().native_pixels_per_point =
            Some(pixels_per_point);
        let mut out = ctx.run_ui(input, &mut ui);
        for (id, deltas) in &out.textures_delta.set {
            for delta in deltas {
                let ImageData::Color(img) = &delta.image;
                match delta.pos {
                    None => {
                        textures
                            .insert(*id, Texture { size: img.size, pixels: img.pixels.clone() });
                    }
                    Some([px, py]) => {
                        if let Some(t) = textures.get_mut(id) {
                            for row in 0..img.size[1] {
                                for col in 0..img.size[0] {
                                    let (tx, ty) = (px + col, py + row);
                                    if tx < t.size[0] && ty < t.size[1] {
                                        t.pixels[ty * t.size[0] + tx] =
                                            img.pixels[row * img.size[0] + col];
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
        ppp = out.pixels_per_point;
        primitives = ctx.tessellate(std::mem::take(&mut out.shapes), ppp);
        for id in &out.textures_delta.free {
            textures.remove(id);
        }
    }
    let mut image = Image::filled(width, height, Color32::BLACK);
    rasterize(&mut image, &primitives, &textures, ppp);
    image
}

fn rasterize(
    image: &mut Image,
    primitives: &[ClippedPrimitive],
    textures: &HashMap<TextureId, Texture>,
    ppp: f32,
) {
    for p in primitives {
        let Primitive::Mesh(mesh) = &p.primitive else { continue };
        let tex = textures.get(&mesh.texture_id);
        let clip = [
            (p.clip_rect.min.x * ppp).round().max(0.0) as i64,
            (p.clip_rect.min.y * ppp).round().max(0.0) as i64,
            ((p.clip_rect.max.x * ppp).round() as i64).min(i64::from(image.width)),
            ((p.clip_rect.max.y * ppp).round() as i64).min(i64::from(image.height)),
        ];
        for tri in mesh.indices.chunks_exact(3) {
            let get = |i: u32| mesh.vertices.get(i as usize).copied();
            let (Some(a), Some(b), Some(c)) = (get(tri[0]), get(tri[1]), get(tri[2])) else {
                continue;
            };
            triangle(image, clip, [a, b, c], tex, ppp);
        }
    }
}

fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Whether a pixel centre exactly on edge a→b belongs to this triangle: exactly one of the
/// two triangles sharing the edge (which run it in opposite directions) takes it.
fn owns_edge(a: [f64; 2], b: [f64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    dy > 0.0 || (dy == 0.0 && dx > 0.0)
}

fn triangle(image: &mut Image, clip: [i64; 4], v: [Vertex; 3], tex: Option<&Texture>, ppp: f32) {
    let p = v.map(|v| [f64::from(v.pos.x * ppp), f64::from(v.pos.y * ppp)]);
    let (mut i1, mut i2) = (1, 2);
    let mut area = edge(p[0], p[1], p[2]);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    if area < 0.0 {
        (i1, i2) = (2, 1);
        area = -area;
    }
    let (a, b, c) = (p[0], p[i1], p[i2]);
    let (va, vb, vc) = (v[0], v[i1], v[i2]);
    let min_x = a[0].min(b[0]).min(c[0]).floor().max(clip[0] as f64) as i64;
    let max_x = a[0].max(b[0]).max(c[0]).ceil().min(clip[2] as f64) as i64;
    let min_y = a[1].min(b[1]).min(c[1]).floor().max(clip[1] as f64) as i64;
    let max_y = a[1].max(b[1]).max(c[1]).ceil().min(clip[3] as f64) as i64;
    let (own_a, own_b, own_c) = (owns_edge(b, c), owns_edge(c, a), owns_edge(a, b));
    let ca = va.color.to_array().map(f32::from);
    let cb = vb.color.to_array().map(f32::from);
    let cc = vc.color.to_array().map(f32::from);
    for y in min_y..max_y {
        for x in min_x..max_x {
            let q = [x as f64 + 0.5, y as f64 + 0.5];
            let wa = edge(b, c, q);
            let wb = edge(c, a, q);
            let wc = edge(a, b, q);
            let inside = |w: f64, own: bool| w > 0.0 || (w == 0.0 && own);
            if !(inside(wa, own_a) && inside(wb, own_b) && inside(wc, own_c)) {
                continue;
            }
            let (la, lb, lc) = ((wa / area) as f32, (wb / area) as f32, (wc / area) as f32);
            let mut col = [0.0f32; 4];
            for k in 0..4 {
                col[k] = ca[k] * la + cb[k] * lb + cc[k] * lc;
            }
            if let Some(t) = tex {
                let uv = Pos2::new(
                    va.uv.x * la + vb.uv.x * lb + vc.uv.x * lc,
                    va.uv.y * la + vb.uv.y * lb + vc.uv.y * lc,
                );
                let s = t.sample(uv);
                for k in 0..4 {
                    col[k] = col[k] * s[k] / 255.0;
                }
            }
            blend(image, x as u32, y as u32, col);
        }
    }
}

/// Premultiplied "over": dst = src + dst × (1 − src.a).
fn blend(image: &mut Image, x: u32, y: u32, src: [f32; 4]) {
    let i = (y as usize * image.width as usize + x as usize) * 4;
    let keep = 1.0 - (src[3] / 255.0).clamp(0.0, 1.0);
    for (dst, s) in image.rgba[i..i + 4].iter_mut().zip(src) {
        *dst = (s + f32::from(*dst) * keep).round().clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_feathering(ctx: &egui::Context) {
        ctx.tessellation_options_mut(|o| o.feathering = false);
    }

    fn count(img: &Image, c: [u8; 4]) -> usize {
        img.rgba.chunks_exact(4).filter(|p| *p == c).count()
    }

    #[test]
    fn a_pixel_aligned_rectangle_covers_exactly_its_pixels() {
        let red = Color32::from_rgb(255, 0, 0);
        let img = render(64, 48, 1.0, 1, no_feathering, |ui| {
            let r = Rect::from_min_max(Pos2::new(10.0, 10.0), Pos2::new(30.0, 20.0));
            ui.painter().rect_filled(r, 0.0, red);
        });
        // 20 × 10 pixels, each exactly once (the quad's two triangles share a diagonal).
        assert_eq!(count(&img, [255, 0, 0, 255]), 200);
        assert_eq!(img.pixel(9, 9), [0, 0, 0, 255]);
        assert_eq!(img.pixel(10, 10), [255, 0, 0, 255]);
        assert_eq!(img.pixel(29, 19), [255, 0, 0, 255]);
        assert_eq!(img.pixel(30, 20), [0, 0, 0, 255]);
    }

    #[test]
    fn scaling_doubles_the_covered_pixels_per_side() {
        let img = render(64, 48, 2.0, 1, no_feathering, |ui| {
            let r = Rect::from_min_max(Pos2::new(5.0, 5.0), Pos2::new(15.0, 10.0));
            ui.painter().rect_filled(r, 0.0, Color32::WHITE);
        });
        assert_eq!(count(&img, [255, 255, 255, 255]), 20 * 10);
    }

    #[test]
    fn half_transparent_fill_blends_over_the_background() {
        // Premultiplied 50 % white over black is mid grey.
        let img = render(16, 16, 1.0, 1, no_feathering, |ui| {
            let r = Rect::from_min_max(Pos2::new(0.0, 0.0), Pos2::new(16.0, 16.0));
            ui.painter().rect_filled(r, 0.0, Color32::from_white_alpha(128));
        });
        let p = img.pixel(8, 8);
        assert_eq!(p[3], 255);
        assert!((127..=129).contains(&p[0]), "{p:?}");
    }

    #[test]
    fn text_puts_glyph_pixels_where_the_label_is() {
        let img = render(
            200,
            60,
            1.0,
            2,
            |_| {},
            |ui| {
                ui.painter().text(
                    Pos2::new(10.0, 10.0),
                    egui::Align2::LEFT_TOP,
                    "HELLO",
                    egui::FontId::proportional(30.0),
                    Color32::WHITE,
                );
            },
        );
        let bright = |x0: u32, x1: u32| {
            (0..60)
                .flat_map(|y| (x0..x1).map(move |x| (x, y)))
                .filter(|&(x, y)| img.pixel(x, y)[0] > 128)
                .count()
        };
        assert!(bright(10, 120) > 100, "glyphs drawn");
        assert_eq!(bright(150, 200), 0, "nothing right of the text");
    }

    #[test]
    fn png_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = Image::filled(5, 3, Color32::from_rgb(1, 2, 3));
        img.rgba[7] = 9;
        let path = dir.path().join("a.png");
        img.write_png(&path).unwrap();
        assert_eq!(Image::read_png(&path).unwrap(), img);
    }
}
