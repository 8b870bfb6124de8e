//! Sinusoidal embeddings (timesteps, frame indices) and the small MLPs of the condition tokens.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor, TensorData, activation};

/// `[sin(p·w_i)…, cos(p·w_i)…]`, `w_i = 10000^(-2i/d)`, for each position: `n × d` values.
pub fn sinusoid(positions: &[f32], d: usize) -> Vec<f32> {
    let half = d / 2;
    let mut out = vec![0f32; positions.len() * d];
    for (row, &p) in out.chunks_mut(d).zip(positions) {
        for i in 0..half {
            let w = (10000f64).powf(-2.0 * i as f64 / d as f64);
            let a = p as f64 * w;
            row[i] = a.sin() as f32;
            row[half + i] = a.cos() as f32;
        }
    }
    out
}

/// [`sinusoid`] as a `[n, d]` tensor, optionally scaled.
pub fn sinusoid_tensor(positions: &[f32], d: usize, scale: f32, device: &Device) -> Tensor<2> {
    let mut v = sinusoid(positions, d);
    if scale != 1.0 {
        v.iter_mut().for_each(|x| *x *= scale);
    }
    Tensor::from_data(TensorData::new(v, [positions.len(), d]), device)
}

/// Linear · GELU · Linear.
#[derive(Module, Debug)]
pub struct Mlp2 {
    /// First layer.
    pub l1: Linear,
    /// Second layer.
    pub l2: Linear,
}

impl Mlp2 {
    /// `input → hidden → output`.
    pub fn new(input: usize, hidden: usize, output: usize, device: &Device) -> Mlp2 {
        Mlp2 {
            l1: LinearConfig::new(input, hidden).init(device),
            l2: LinearConfig::new(hidden, output).init(device),
        }
    }

    /// Applies it to the last axis.
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.l2.forward(activation::gelu(self.l1.forward(x)))
    }
}

/// The frame-embedded text token: `out(inp(e) + pe(frame)/sqrt(d/2))` (paper §3.3).
#[derive(Module, Debug)]
pub struct TextToken {
    /// Projection of the sentence embedding to d.
    pub inp: Mlp2,
    /// The layer after the sum.
    pub out: Linear,
    /// Token width.
    pub d: usize,
    /// Whether the frame embedding is added (off in the ablation).
    pub frame_embedding: bool,
}

impl TextToken {
    /// For sentence embeddings of `text_dim` values.
    pub fn new(text_dim: usize, d: usize, frame_embedding: bool, device: &Device) -> TextToken {
        TextToken {
            inp: Mlp2::new(text_dim, d, d, device),
            out: LinearConfig::new(d, d).init(device),
            d,
            frame_embedding,
        }
    }

    /// `[B, text_dim]` embeddings and B frame indices to `[B, d]` tokens.
    pub fn forward(&self, text: Tensor<2>, frames: &[f32]) -> Tensor<2> {
        let mut x = self.inp.forward(text);
        if self.frame_embedding {
            let scale = 1.0 / (self.d as f32 / 2.0).sqrt();
            x = x + sinusoid_tensor(frames, self.d, scale, &self_device(&self.out));
        }
        self.out.forward(x)
    }
}

/// The device a Linear's weight lives on.
pub fn self_device(l: &Linear) -> Device {
    l.weight.val().device()
}

#[cfg(test)]
mod tests {
    use super::sinusoid;

    #[test]
    fn sinusoid_is_sin_then_cos_with_unit_pairs() {
        let v = sinusoid(&[0.0, 3.0], 8);
        assert_eq!(&v[..8], &[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
        assert!((v[8] - 3f32.sin()).abs() < 1e-6);
        assert!((v[12] - 3f32.cos()).abs() < 1e-6);
        // each (sin, cos) pair has unit norm, so the row's squared norm is d/2
        let n: f32 = v[8..].iter().map(|x| x * x).sum();
        assert!((n - 4.0).abs() < 1e-5);
    }
}
