//! The scene encoder: the paper's ViT over the dual voxel grids (height as channels), or the
//! "flattened voxel" ablation's MLP.

use burn::module::{Module, Param};
use burn::nn::transformer::{
    TransformerEncoder, TransformerEncoderConfig, TransformerEncoderInput,
};
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Tensor};

use crate::config::{ModelConfig, SceneEncoderKind};
use crate::embed::Mlp2;

/// A Vision Transformer over `[B, C, G, G]` voxel images.
#[derive(Module, Debug)]
pub struct Vit {
    /// Patch embedding: `C·p·p → dim`.
    pub patch: Linear,
    /// Class token, `[1, dim]`.
    pub cls: Param<Tensor<2>>,
    /// Position embedding, `[1 + N, dim]`.
    pub pos: Param<Tensor<2>>,
    /// Pre-norm encoder.
    pub encoder: TransformerEncoder,
    /// Final LayerNorm.
    pub norm: LayerNorm,
    /// Class token to d.
    pub head: Linear,
    /// Patch size.
    pub p: usize,
}

impl Vit {
    fn new(cfg: &ModelConfig, device: &Device) -> Vit {
        let s = &cfg.scene;
        let c = cfg.voxel_channels();
        let n = (s.grid / s.patch).pow(2);
        Vit {
            patch: LinearConfig::new(c * s.patch * s.patch, s.dim).init(device),
            cls: Param::from_tensor(Tensor::random(
                [1, s.dim],
                Distribution::Normal(0.0, 0.02),
                device,
            )),
            pos: Param::from_tensor(Tensor::random(
                [n + 1, s.dim],
                Distribution::Normal(0.0, 0.02),
                device,
            )),
            encoder: TransformerEncoderConfig::new(s.dim, s.mlp, s.heads, s.depth)
                .with_dropout(s.dropout)
                .with_norm_first(true)
                .init(device),
            norm: LayerNormConfig::new(s.dim).init(device),
            head: LinearConfig::new(s.dim, cfg.denoiser.d_model).init(device),
            p: s.patch,
        }
    }

    /// `[B, C, G, G]` to `[B, d]`.
    pub fn forward(&self, voxels: Tensor<4>) -> Tensor<2> {
        let [b, c, g, _] = voxels.dims();
        let (p, k) = (self.p, g / self.p);
        let patches = voxels.reshape([b, c, k, p, k, p]).permute([0, 2, 4, 1, 3, 5]).reshape([
            b,
            k * k,
            c * p * p,
        ]);
        let x = self.patch.forward(patches);
        let dim = x.dims()[2];
        let cls = self.cls.val().unsqueeze::<3>().expand([b, 1, dim]);
        let x = Tensor::cat(vec![cls, x], 1) + self.pos.val().unsqueeze::<3>();
        let x = self.norm.forward(self.encoder.forward(TransformerEncoderInput::new(x)));
        let cls_out = x.slice([0..b, 0..1, 0..dim]).reshape([b, dim]);
        self.head.forward(cls_out)
    }
}

/// The scene token: ViT or the flat MLP, by config.
#[derive(Module, Debug)]
pub struct SceneEncoder {
    /// The paper's encoder.
    pub vit: Option<Vit>,
    /// The ablation: an MLP on the flattened grid.
    pub flat: Option<Mlp2>,
}

impl SceneEncoder {
    /// The encoder the config asks for.
    pub fn new(cfg: &ModelConfig, device: &Device) -> SceneEncoder {
        match cfg.scene.encoder {
            SceneEncoderKind::Vit => SceneEncoder { vit: Some(Vit::new(cfg, device)), flat: None },
            SceneEncoderKind::Flat => {
                let n = cfg.voxel_channels() * cfg.scene.grid * cfg.scene.grid;
                SceneEncoder {
                    vit: None,
                    flat: Some(Mlp2::new(n, cfg.scene.dim, cfg.denoiser.d_model, device)),
                }
            }
        }
    }

    /// `[B, C, G, G]` voxels to `[B, d]`.
    pub fn forward(&self, voxels: Tensor<4>) -> Tensor<2> {
        match (&self.vit, &self.flat) {
            (Some(v), _) => v.forward(voxels),
            (None, Some(f)) => {
                let [b, c, g, h] = voxels.dims();
                f.forward(voxels.reshape([b, c * g * h]))
            }
            (None, None) => unreachable!("a scene encoder has one of its two forms"),
        }
    }
}
