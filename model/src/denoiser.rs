//! The denoiser `eps(x_t, t, c)`: four condition tokens (scene, text, hand goal, pelvis goal)
//! and the window's frame tokens through a pre-norm transformer encoder (paper §3, App. A).

use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Tensor};

use crate::config::ModelConfig;
use crate::embed::{Mlp2, TextToken, sinusoid_tensor};
use crate::text::TEXT_DIM;
use crate::vit::SceneEncoder;

/// Number of condition tokens before the frames.
pub const COND_TOKENS: usize = 4;

/// The conditions of a batch of windows, on the model's device.
#[derive(Debug, Clone)]
pub struct Conditions {
    /// `[B, C, 32, 32]` voxel images (0/1), C = 64 dual or 32 single.
    pub voxels: Tensor<4>,
    /// `[B, 1]`: 1 to use the scene token, 0 to mask it (scene-free interactions).
    pub scene_mask: Tensor<2>,
    /// `[B, 384]` sentence embeddings.
    pub text: Tensor<2>,
    /// Frame index since the stage began, per window (0 for locomotion).
    pub frames: Vec<f32>,
    /// `[B, 3]` hand goal in the canonical frame (normalised as the config says).
    pub hand_goal: Tensor<2>,
    /// `[B, 1]`: 1 when the hand goal applies.
    pub hand_mask: Tensor<2>,
    /// `[B, 2]` pelvis goal (x, z) in the canonical frame.
    pub pelvis_goal: Tensor<2>,
    /// `[B, 1]`: 1 when the pelvis goal applies.
    pub pelvis_mask: Tensor<2>,
}

/// The diffusion model's network.
#[derive(Module, Debug)]
pub struct Denoiser {
    /// Scene token.
    pub scene: SceneEncoder,
    /// Frame-embedded text token.
    pub text: TextToken,
    /// Hand goal token.
    pub hand: Mlp2,
    /// Pelvis goal token.
    pub pelvis: Mlp2,
    /// Timestep embedding MLP.
    pub time: Mlp2,
    /// Frame features to tokens.
    pub frame_in: Linear,
    /// Learned position embedding of the 4 + W tokens.
    pub pos: Param<Tensor<2>>,
    /// The encoder.
    pub encoder: TransformerEncoder,
    /// Final LayerNorm.
    pub norm: LayerNorm,
    /// Tokens back to frame features.
    pub frame_out: Linear,
    /// Token width.
    pub d: usize,
}

impl Denoiser {
    /// A randomly initialised denoiser of the config's size.
    pub fn new(cfg: &ModelConfig, device: &Device) -> Denoiser {
        let dn = &cfg.denoiser;
        let d = dn.d_model;
        let f = cfg.features();
        Denoiser {
            scene: SceneEncoder::new(cfg, device),
            text: TextToken::new(TEXT_DIM, d, cfg.text.frame_embedding, device),
            hand: Mlp2::new(3, dn.goal_hidden, d, device),
            pelvis: Mlp2::new(2, dn.goal_hidden, d, device),
            time: Mlp2::new(d, d, d, device),
            frame_in: LinearConfig::new(f, d).init(device),
            pos: Param::from_tensor(Tensor::random(
                [COND_TOKENS + cfg.motion.window, d],
                Distribution::Normal(0.0, 0.02),
                device,
            )),
            encoder: TransformerEncoderConfig::new(d, dn.ff, dn.heads, dn.layers)
                .with_dropout(dn.dropout)
                .with_norm_first(true)
                .init(device),
            norm: LayerNormConfig::new(d).init(device),
            frame_out: LinearConfig::new(d, f).init(device),
            d,
        }
    }

    /// The four condition tokens `[B, 4, d]`; computed once per window when sampling.
    pub fn encode_conditions(&self, c: &Conditions) -> Tensor<3> {
        let scene = self.scene.forward(c.voxels.clone()) * c.scene_mask.clone();
        let text = self.text.forward(c.text.clone(), &c.frames);
        let hand = self.hand.forward(c.hand_goal.clone()) * c.hand_mask.clone();
        let pelvis = self.pelvis.forward(c.pelvis_goal.clone()) * c.pelvis_mask.clone();
        Tensor::stack(vec![scene, text, hand, pelvis], 1)
    }

    /// Predicted noise `[B, W, F]` for noised frames `x_t` at timesteps `t` (one per window).
    pub fn forward_with(&self, x_t: Tensor<3>, t: &[f32], cond: Tensor<3>) -> Tensor<3> {
        let [b, w, _] = x_t.dims();
        let device = x_t.device();
        let temb = self.time.forward(sinusoid_tensor(t, self.d, 1.0, &device));
        let frames = self.frame_in.forward(x_t);
        let tokens = Tensor::cat(vec![cond, frames], 1)
            + self.pos.val().unsqueeze::<3>()
            + temb.reshape([b, 1, self.d]);
        let y = self.norm.forward(self.encoder.forward(TransformerEncoderInput::new(tokens)));
        self.frame_out.forward(y.slice([0..b, COND_TOKENS..COND_TOKENS + w, 0..self.d]))
    }

    /// [`Denoiser::encode_conditions`] then [`Denoiser::forward_with`].
    pub fn forward(&self, x_t: Tensor<3>, t: &[f32], c: &Conditions) -> Tensor<3> {
        let cond = self.encode_conditions(c);
        self.forward_with(x_t, t, cond)
    }
}
