//! The network (burn 0.22, flex CPU backend): a set encoder shared by all
//! observations of a pixel, mean/max pooling with the fraction of valid
//! observations, then either a patch CNN over the pooled features and the height
//! slopes (variant `patch`, dilated residual blocks, receptive field 31 px) or the
//! same depth of pixel-wise layers (variant `pixel`, the seed's ablation). Heads
//! with activations that keep every parameter inside docs/model.md#parameter-maps's ranges.
//!
//! The losses live here too: the parameter loss against label maps and the
//! rendering loss through docs/model.md#measurement-model's measurement model, written with tensor
//! operations (the differentiable twin of `model::measurement`; a test compares
//! the two).

use super::tokens::TOKEN_FEATURES;
use crate::model::ward::{SIGMA_MAX, SIGMA_MIN};
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::{relu, sigmoid};
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Which network follows the set encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Patch CNN: 3x3 convolutions over the pooled features and height slopes.
    Patch,
    /// Pixel-wise MLP (1x1 convolutions): the ablation of the seed's Figure 1.
    Pixel,
}

impl Variant {
    /// The name used on the command line and in model files.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Patch => "patch",
            Self::Pixel => "pixel",
        }
    }

    /// Parses a name.
    #[must_use]
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "patch" => Some(Self::Patch),
            "pixel" => Some(Self::Pixel),
            _ => None,
        }
    }
}

/// The shape of a network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Patch or pixel.
    pub variant: Variant,
    /// Width of the per-observation encoder.
    pub encoder_width: usize,
    /// Channels of the CNN / MLP.
    pub channels: usize,
    /// Residual blocks.
    pub blocks: usize,
}

impl NetConfig {
    /// The shipped shape for a variant.
    #[must_use]
    pub fn standard(variant: Variant) -> Self {
        Self {
            variant,
            encoder_width: ENCODER_WIDTH,
            channels: 32,
            blocks: 3,
        }
    }

    /// Channels after pooling: mean and max of the encoder, and the valid fraction.
    #[must_use]
    pub fn pooled(&self) -> usize {
        2 * self.encoder_width + 1
    }
}

/// Width of the set encoder of every shipped shape (the fused inference pass is
/// written for it; model files with another width are refused).
pub const ENCODER_WIDTH: usize = 32;

/// Per-pixel inputs besides the pooled tokens: dH/dx, dH/dy, the Lambertian
/// and the lobe estimates of [`super::tokens::pixel_inputs`].
pub const EXTRA_INPUTS: usize = super::tokens::PIXEL_INPUTS;
/// Raw output channels (see [`heads`]).
pub const RAW_OUTPUTS: usize = 13;

/// One residual block.
#[derive(Module, Debug)]
pub struct Block {
    a: Conv2d,
    b: Conv2d,
}

/// The network.
#[derive(Module, Debug)]
pub struct Net {
    /// The shared per-observation layer (`TOKEN_FEATURES` -> `encoder_width`, ReLU).
    pub encoder: Linear,
    stem: Conv2d,
    blocks: Vec<Block>,
    head: Conv2d,
}

fn conv(cin: usize, cout: usize, kernel: usize, dilation: usize, device: &Device) -> Conv2d {
    Conv2dConfig::new([cin, cout], [kernel, kernel])
        .with_dilation([dilation, dilation])
        .with_padding(if kernel == 1 {
            PaddingConfig2d::Valid
        } else {
            PaddingConfig2d::Explicit(dilation, dilation, dilation, dilation)
        })
        .init(device)
}

/// Touches every float parameter, which makes burn initialise it now.
struct ForceInit;

impl burn::module::ModuleVisitor for ForceInit {
    fn visit_float<const D: usize>(
        &mut self,
        param: &burn::module::Param<burn::tensor::Tensor<D>>,
    ) {
        let _ = param.val();
    }
}

impl Net {
    /// A freshly initialised network from the device's random state (see
    /// [`Net::seeded`] for a reproducible one).
    #[must_use]
    pub fn new(config: &NetConfig, device: &Device) -> Self {
        let k = match config.variant {
            Variant::Patch => 3,
            Variant::Pixel => 1,
        };
        let c = config.channels;
        let blocks = (0..config.blocks)
            .map(|i| {
                let d = if k == 3 { 1 << i.min(3) } else { 1 };
                Block {
                    a: conv(c, c, k, d, device),
                    b: conv(c, c, k, d, device),
                }
            })
            .collect();
        Self {
            encoder: LinearConfig::new(TOKEN_FEATURES, config.encoder_width).init(device),
            stem: conv(config.pooled() + EXTRA_INPUTS, c, k, 1, device),
            blocks,
            // Zero-initialised: the untrained network returns the prior of
            // `prior_raw` exactly and learns corrections to it.
            head: Conv2dConfig::new([c, RAW_OUTPUTS], [1, 1])
                .with_initializer(burn::nn::Initializer::Zeros)
                .init(device),
        }
    }

    /// A network initialised from `seed`, reproducibly: burn's device seed may
    /// be process-global, so seeding and initialising happen under one lock
    /// that every caller of this function shares.
    #[must_use]
    pub fn seeded(config: &NetConfig, device: &Device, seed: u64) -> Self {
        static INIT: std::sync::Mutex<()> = std::sync::Mutex::new(());
        let _guard = INIT
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        device.seed(seed);
        let net = Self::new(config, device);
        // burn initialises parameters lazily, at first use: draw them now,
        // under the lock, or another thread's use of the generator in between
        // changes them.
        net.visit(&mut ForceInit);
        net
    }

    /// Encodes and pools tokens: `tokens` [B, K, P, P, F], `mask` [B, K, P, P]
    /// (1 valid, 0 masked) -> [B, 2E + 1, P, P].
    #[must_use]
    pub fn encode(&self, tokens: Tensor<5>, mask: Tensor<4>) -> Tensor<4> {
        let [_, k, _, _, _] = tokens.dims();
        let m = mask.unsqueeze_dim::<5>(4);
        let e = relu(self.encoder.forward(tokens)) * m.clone();
        let count = m.sum_dim(1);
        let mean = e.clone().sum_dim(1) / count.clone().clamp_min(1.0);
        let max = e.max_dim(1);
        let frac = count / k as f32;
        Tensor::cat(vec![mean, max, frac], 4)
            .squeeze_dim::<4>(1)
            .permute([0, 3, 1, 2])
    }

    /// The CNN on pooled features [B, 2E + 1, P, P] and the per-pixel inputs
    /// [B, EXTRA_INPUTS, P, P]: raw outputs [B, 13, P, P].
    #[must_use]
    pub fn forward_pooled(&self, pooled: Tensor<4>, extra: Tensor<4>) -> Tensor<4> {
        let prior = prior_raw(&extra);
        let mut x = relu(self.stem.forward(Tensor::cat(vec![pooled, extra], 1)));
        for b in &self.blocks {
            let y = b.b.forward(relu(b.a.forward(x.clone())));
            x = relu(x + y);
        }
        self.head.forward(x) + prior
    }
}

/// One convolution's weights and shape as plain arrays (the GPU path's
/// input, `learned::infer::gpu`).
#[derive(Clone, Debug, PartialEq)]
pub struct ConvWeights {
    /// Input and output channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel edge (1 or 3).
    pub k: usize,
    /// Dilation.
    pub dilation: usize,
    /// Zero padding on every side (the output has the input's size).
    pub pad: usize,
    /// `[cout][cin][k][k]`, then one bias per output channel.
    pub weights: Vec<f32>,
}

impl ConvWeights {
    fn of(conv: &Conv2d) -> Self {
        let [cout, cin, k, _] = conv.weight.val().dims();
        let mut weights = conv
            .weight
            .val()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        match &conv.bias {
            Some(b) => weights.extend(b.val().into_data().try_to_vec::<f32>().unwrap_or_default()),
            None => weights.extend(std::iter::repeat_n(0.0, cout)),
        }
        let pad = match conv.padding {
            PaddingConfig2d::Explicit(p, ..) => p,
            _ => 0,
        };
        Self {
            cin,
            cout,
            k,
            dilation: conv.dilation[0],
            pad,
            weights,
        }
    }
}

impl Net {
    /// The CNN's convolutions in the order [`Net::forward_pooled`] applies them:
    /// the stem (then ReLU), each block's two (ReLU after the first, the
    /// residual and ReLU after the second), the head (plus [`prior_raw`]).
    #[must_use]
    pub fn conv_weights(&self) -> (ConvWeights, Vec<[ConvWeights; 2]>, ConvWeights) {
        (
            ConvWeights::of(&self.stem),
            self.blocks
                .iter()
                .map(|b| [ConvWeights::of(&b.a), ConvWeights::of(&b.b)])
                .collect(),
            ConvWeights::of(&self.head),
        )
    }
}

/// The raw outputs that the analytic per-pixel inputs imply: the Lambertian
/// albedo through the inverse sigmoid, the normal as slopes `n_x / n_z`,
/// `n_y / n_z`, and the lobe estimate's a_s F0 (grey), ln sigma and anisotropy
/// angle through the inverses of [`heads`]' activations (F0 raw 0). The
/// network's head adds its correction to these, so it starts from photometric
/// stereo plus the closed-form lobe and learns what they miss (shadows,
/// masking, Fresnel, the lobes the closed form cannot see).
#[must_use]
pub fn prior_raw(extra: &Tensor<4>) -> Tensor<4> {
    let [b, _, h, w] = extra.dims();
    let device = extra.device();
    let logit = |x: Tensor<4>| (x.clone() / (x.neg() + 1.0)).log();
    let albedo = ch(extra, 2, 3).clamp(0.01, 0.99);
    let (nx, ny) = (ch(extra, 5, 1), ch(extra, 6, 1));
    let nz = ((nx.clone().square() + ny.clone().square()).neg() + 1.0)
        .clamp_min(0.04)
        .sqrt();
    let lobe = 2 + super::tokens::LAMBERT_FEATURES;
    let spec = logit(ch(extra, lobe, 1).exp().clamp(1e-4, 0.99));
    let (lo, hi) = (SIGMA_MIN.ln(), SIGMA_MAX.ln());
    let sigma = logit(((ch(extra, lobe + 1, 2) - lo) / (hi - lo)).clamp(0.02, 0.98));
    Tensor::cat(
        vec![
            logit(albedo),
            spec.clone(),
            spec.clone(),
            spec,
            Tensor::zeros([b, 1, h, w], &device),
            sigma,
            nx / nz.clone(),
            ny / nz,
            ch(extra, lobe + 3, 2),
        ],
        1,
    )
}

/// The parameters a network predicts, as tensors [B, c, P, P] inside docs/model.md#parameter-maps's
/// ranges.
#[derive(Clone, Debug)]
pub struct Heads {
    /// a_d in (0, 1), 3 channels.
    pub diffuse: Tensor<4>,
    /// a_s * F0 in (0, 1), 3 channels (a_s = this / F0, so a_s F0 <= 1).
    pub spec_f0: Tensor<4>,
    /// F0 in (0.001, 0.999).
    pub f0: Tensor<4>,
    /// ln sigma_x, ln sigma_y inside (ln 0.01, ln 1).
    pub log_sigma: Tensor<4>,
    /// Unit shading normal with z > 0, 3 channels.
    pub normal: Tensor<4>,
    /// (cos 2 alpha, sin 2 alpha), unit length.
    pub rot: Tensor<4>,
}

fn ch(x: &Tensor<4>, from: usize, n: usize) -> Tensor<4> {
    x.clone().narrow(1, from, n)
}

/// Applies the activations to raw outputs [B, 13, P, P]: channels 0-2 a_d,
/// 3-5 a_s F0, 6 F0, 7-8 ln sigma, 9-10 normal slopes (n = normalize(p, q, 1)),
/// 11-12 the doubled anisotropy angle as a vector.
#[must_use]
pub fn heads(raw: &Tensor<4>) -> Heads {
    let (lo, hi) = (SIGMA_MIN.ln(), SIGMA_MAX.ln());
    let pq = ch(raw, 9, 2);
    let [b, _, h, w] = raw.dims();
    let one = Tensor::<4>::ones([b, 1, h, w], &raw.device());
    let n = Tensor::cat(vec![pq, one], 1);
    let n_len = n.clone().square().sum_dim(1).sqrt();
    let rot = ch(raw, 11, 2);
    let rot_len = (rot.clone().square().sum_dim(1) + 1e-6).sqrt();
    Heads {
        diffuse: sigmoid(ch(raw, 0, 3)),
        spec_f0: sigmoid(ch(raw, 3, 3)),
        f0: sigmoid(ch(raw, 6, 1)) * 0.998 + 0.001,
        log_sigma: sigmoid(ch(raw, 7, 2)) * (hi - lo) + lo,
        normal: n / n_len,
        rot: rot / rot_len,
    }
}

/// Channels of a label tensor: a_d (3), a_s F0 (3), F0, ln sigma_x, ln sigma_y,
/// normal (3), alpha.
pub const LABELS: usize = 13;

/// The parameter loss per pixel, averaged: L1 on a_d, a_s F0 and F0, L1 on the
/// normal's components (about the angle in radians), and for the lobe the better
/// of the two equivalent assignments `(sx, sy, alpha)` and `(sy, sx, alpha + pi/2)`
/// with L1 on ln sigma and `1 - cos 2(alpha - alpha*)` weighted by the label's
/// anisotropy.
#[must_use]
pub fn parameter_loss(p: &Heads, labels: &Tensor<4>) -> Tensor<1> {
    let l1 = |a: Tensor<4>, b: Tensor<4>| (a - b).abs().sum_dim(1);
    let diffuse = l1(p.diffuse.clone(), ch(labels, 0, 3)) / 3.0;
    let spec = l1(p.spec_f0.clone(), ch(labels, 3, 3)) / 3.0;
    let f0 = l1(p.f0.clone(), ch(labels, 6, 1));
    let normal = l1(p.normal.clone(), ch(labels, 9, 3));
    let (sx, sy) = (ch(&p.log_sigma, 0, 1), ch(&p.log_sigma, 1, 1));
    let (gx, gy) = (ch(labels, 7, 1), ch(labels, 8, 1));
    let alpha = ch(labels, 12, 1) * 2.0;
    let cos_d = ch(&p.rot, 0, 1) * alpha.clone().cos() + ch(&p.rot, 1, 1) * alpha.sin();
    let aniso = (gx.clone() - gy.clone()).abs().clamp_max(1.0) * 0.5;
    let straight = (sx.clone() - gx.clone()).abs()
        + (sy.clone() - gy.clone()).abs()
        + aniso.clone() * (cos_d.clone().neg() + 1.0);
    let swapped = (sx - gy).abs() + (sy - gx).abs() + aniso * (cos_d + 1.0);
    let lobe = straight.min_pair(swapped) * 0.5;
    let total = diffuse * 3.0 + spec * 2.0 + f0 * 0.5 + normal * 2.0 + lobe;
    total.mean()
}

/// The tokens of a batch beside their features, for the rendering loss: each
/// [B, K, P, P].
#[derive(Clone, Debug)]
pub struct RenderInputs {
    /// Light direction components.
    pub l: [Tensor<4>; 3],
    /// View direction components.
    pub v: [Tensor<4>; 3],
    /// Measured values: RGB for colour tokens, `[y, 0, 0]` for grey ones.
    pub target: [Tensor<4>; 3],
    /// RGB-to-grey weights of grey tokens.
    pub weights: [Tensor<4>; 3],
    /// 1 for colour tokens.
    pub colour: Tensor<4>,
    /// Confidence of docs/model.md#measurement-model times the valid mask.
    pub confidence: Tensor<4>,
    /// Geometric tangent per pixel, [B, 3, P, P].
    pub tangent: Tensor<4>,
}

/// The reflectance factor `m(l, v)` of docs/model.md#measurement-model for every token and colour
/// channel: the tensor twin of `Surface::reflectance_factor` (per-pixel maps
/// [B, 1, P, P] broadcast over the K tokens).
#[must_use]
pub fn reflectance_factor(p: &Heads, r: &RenderInputs) -> [Tensor<4>; 3] {
    let n = [
        ch(&p.normal, 0, 1),
        ch(&p.normal, 1, 1),
        ch(&p.normal, 2, 1),
    ];
    let tg = [
        ch(&r.tangent, 0, 1),
        ch(&r.tangent, 1, 1),
        ch(&r.tangent, 2, 1),
    ];
    let dot3 = |a: &[Tensor<4>; 3], b: &[Tensor<4>; 3]| {
        a[0].clone() * b[0].clone() + a[1].clone() * b[1].clone() + a[2].clone() * b[2].clone()
    };
    // Gram-Schmidt against n, b = n x t, rotate by alpha (half-angle of rot).
    let tn = dot3(&tg, &n);
    let t0: [Tensor<4>; 3] = std::array::from_fn(|i| tg[i].clone() - n[i].clone() * tn.clone());
    let t_len = (dot3(&t0, &t0) + 1e-8).sqrt();
    let t0: [Tensor<4>; 3] = std::array::from_fn(|i| t0[i].clone() / t_len.clone());
    let b0 = [
        n[1].clone() * t0[2].clone() - n[2].clone() * t0[1].clone(),
        n[2].clone() * t0[0].clone() - n[0].clone() * t0[2].clone(),
        n[0].clone() * t0[1].clone() - n[1].clone() * t0[0].clone(),
    ];
    let c2 = ch(&p.rot, 0, 1);
    let s2 = ch(&p.rot, 1, 1);
    let cos_a = ((c2.clone() + 1.0) * 0.5 + 1e-6).sqrt();
    let sin_a = ((c2.neg() + 1.0) * 0.5 + 1e-6).sqrt() * s2.sign();
    let t: [Tensor<4>; 3] =
        std::array::from_fn(|i| t0[i].clone() * cos_a.clone() + b0[i].clone() * sin_a.clone());
    let b: [Tensor<4>; 3] =
        std::array::from_fn(|i| b0[i].clone() * cos_a.clone() - t0[i].clone() * sin_a.clone());
    let local = |d: &[Tensor<4>; 3]| [dot3(d, &t), dot3(d, &b), dot3(d, &n)];
    let [lt, lb, ln] = local(&r.l);
    let [vt, vb, vn] = local(&r.v);
    let front = ln.clone().greater_elem(0.0).float() * vn.clone().greater_elem(0.0).float();
    let ln = ln.clamp_min(1e-4);
    let vn = vn.clamp_min(1e-4);
    let hx = lt + vt.clone();
    let hy = lb + vb.clone();
    let hz = ln.clone() + vn.clone();
    let hh = hx.clone().square() + hy.clone().square() + hz.clone().square();
    let hz2 = hz.clone().square();
    let sigma = p.log_sigma.clone().exp();
    let (sx, sy) = (ch(&sigma, 0, 1), ch(&sigma, 1, 1));
    let d = ((hx.clone().square() / sx.clone().square()
        + hy.clone().square() / sy.clone().square())
        / hz2.clone())
    .neg()
    .clamp_min(-60.0);
    let v_dot_h = ((vt * hx + vb * hy + vn * hz) / hh.clone().sqrt()).clamp(0.0, 1.0);
    let f0 = p.f0.clone();
    let fresnel = f0.clone() + (f0.clone().neg() + 1.0) * (v_dot_h.neg() + 1.0).powi_scalar(5);
    let lobe = fresnel * hh / (hz2.clone() * hz2 * sx * sy * PI) * d.exp();
    let scale = ln * front
        / r.l[2]
            .clone()
            .clamp_min(crate::model::measurement::MIN_Z_DOT_L);
    std::array::from_fn(|c| {
        let a_d = ch(&p.diffuse, c, 1);
        let a_s = ch(&p.spec_f0, c, 1) / f0.clone();
        (a_d + a_s * lobe.clone() * PI) * scale.clone()
    })
}

/// The rendering loss: confidence-weighted L1 between `ln(0.02 + m)` of the
/// prediction and of the measurement, per channel for colour tokens and on the
/// grey value for pan tokens.
#[must_use]
pub fn rendering_loss(p: &Heads, r: &RenderInputs) -> Tensor<1> {
    const EPS: f32 = 0.02;
    let m = reflectance_factor(p, r);
    let lg = |x: Tensor<4>| (x.clamp_min(0.0) + EPS).log();
    let grey = m[0].clone() * r.weights[0].clone()
        + m[1].clone() * r.weights[1].clone()
        + m[2].clone() * r.weights[2].clone();
    let grey_err = (lg(grey) - lg(r.target[0].clone())).abs();
    let colour_err = ((lg(m[0].clone()) - lg(r.target[0].clone())).abs()
        + (lg(m[1].clone()) - lg(r.target[1].clone())).abs()
        + (lg(m[2].clone()) - lg(r.target[2].clone())).abs())
        / 3.0;
    let err = colour_err * r.colour.clone() + grey_err * (r.colour.clone().neg() + 1.0);
    let w = r.confidence.clone();
    (err * w.clone()).sum() / (w.sum() + 1e-6)
}
