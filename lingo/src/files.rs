//! Writing outputs that the usual tools open: `.npy` arrays (numpy) and PNG images.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use npyz::WriterBuilder;

/// Writes a C-order `u8` array of `shape` as a NumPy `.npy` file.
pub fn write_npy_u8(path: &Path, shape: &[u64], data: &[u8]) -> Result<()> {
    let expected: u64 = shape.iter().product();
    anyhow::ensure!(
        expected == data.len() as u64,
        "internal: array of {} values does not fit shape {shape:?}",
        data.len()
    );
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(BufWriter::new(file))
        .begin_nd()
        .with_context(|| format!("writing the .npy header of {}", path.display()))?;
    writer.extend(data.iter().copied()).with_context(|| format!("writing {}", path.display()))?;
    writer.finish().with_context(|| format!("finishing {}", path.display()))?;
    Ok(())
}

/// Writes an 8-bit RGB image as PNG.
pub fn write_png_rgb(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    anyhow::ensure!(
        rgb.len() == (width as usize) * (height as usize) * 3,
        "internal: {width}x{height} RGB image needs {} bytes, got {}",
        (width as usize) * (height as usize) * 3,
        rgb.len()
    );
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer =
        encoder.write_header().with_context(|| format!("writing PNG header {}", path.display()))?;
    writer.write_image_data(rgb).with_context(|| format!("writing PNG {}", path.display()))?;
    writer.finish().with_context(|| format!("finishing PNG {}", path.display()))?;
    Ok(())
}
