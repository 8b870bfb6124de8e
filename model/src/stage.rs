//! The autonomous stage scheduler: does the current stage end inside this window? A pre-norm
//! encoder over the frame-embedded text token, the two goal tokens and the window's frames,
//! mean-pooled to one logit (paper §3.5, App. A).

use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Tensor, activation};

use crate::config::ModelConfig;
use crate::denoiser::Conditions;
use crate::embed::{Mlp2, TextToken};
use crate::text::TEXT_DIM;

/// Condition tokens of the scheduler (text, hand goal, pelvis goal).
const SCHED_COND: usize = 3;

/// The stage-end classifier.
#[derive(Module, Debug)]
pub struct StageScheduler {
    /// Frame-embedded text token.
    pub text: TextToken,
    /// Hand goal token.
    pub hand: Mlp2,
    /// Pelvis goal token.
    pub pelvis: Mlp2,
    /// Frame features to tokens.
    pub frame_in: Linear,
    /// Position embedding of the 3 + W tokens.
    pub pos: Param<Tensor<2>>,
    /// The encoder.
    pub encoder: TransformerEncoder,
    /// Final LayerNorm.
    pub norm: LayerNorm,
    /// Pooled token to a logit.
    pub head: Linear,
}

impl StageScheduler {
    /// A randomly initialised scheduler of the config's size.
    pub fn new(cfg: &ModelConfig, device: &Device) -> StageScheduler {
        let s = &cfg.scheduler;
        let d = s.d_model;
        StageScheduler {
            text: TextToken::new(TEXT_DIM, d, cfg.text.frame_embedding, device),
            hand: Mlp2::new(3, d, d, device),
            pelvis: Mlp2::new(2, d, d, device),
            frame_in: LinearConfig::new(cfg.features(), d).init(device),
            pos: Param::from_tensor(Tensor::random(
                [SCHED_COND + cfg.motion.window, d],
                Distribution::Normal(0.0, 0.02),
                device,
            )),
            encoder: TransformerEncoderConfig::new(d, s.ff, s.heads, s.layers)
                .with_dropout(s.dropout)
                .with_norm_first(true)
                .init(device),
            norm: LayerNormConfig::new(d).init(device),
            head: LinearConfig::new(d, 1).init(device),
        }
    }

    /// Logits `[B]` that the stage ends in each window of clean frames `[B, W, F]`.
    pub fn logits(&self, frames: Tensor<3>, c: &Conditions) -> Tensor<1> {
        let [b, _, _] = frames.dims();
        let text = self.text.forward(c.text.clone(), &c.frames);
        let hand = self.hand.forward(c.hand_goal.clone()) * c.hand_mask.clone();
        let pelvis = self.pelvis.forward(c.pelvis_goal.clone()) * c.pelvis_mask.clone();
        let cond = Tensor::stack(vec![text, hand, pelvis], 1);
        let tokens = Tensor::cat(vec![cond, self.frame_in.forward(frames)], 1)
            + self.pos.val().unsqueeze::<3>();
        let y = self.norm.forward(self.encoder.forward(TransformerEncoderInput::new(tokens)));
        self.head.forward(y.mean_dim(1)).reshape([b])
    }

    /// Probabilities `[B]` that the stage ends in each window.
    pub fn probability(&self, frames: Tensor<3>, c: &Conditions) -> Tensor<1> {
        activation::sigmoid(self.logits(frames, c))
    }
}

/// Binary cross-entropy on logits, positives weighted by `pos_weight` (stable form).
pub fn bce_with_logits(logits: Tensor<1>, labels: Tensor<1>, pos_weight: f32) -> Tensor<1> {
    // log(1 + e^-|z|) + max(z, 0) - z·y, with the positive term scaled
    let soft = (logits.clone().abs().neg().exp() + 1.0).log();
    let neg_part = logits.clone().clamp_min(0.0) + soft.clone() - logits.clone();
    let pos_loss = neg_part; // −log σ(z) = softplus(−z)
    let neg_loss = logits.clamp_min(0.0) + soft; // −log(1 − σ(z)) = softplus(z)
    let w = labels.clone() * pos_weight;
    (pos_loss * w + neg_loss * (labels.neg() + 1.0)).mean()
}
