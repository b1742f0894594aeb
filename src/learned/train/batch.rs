//! One training batch: patches of the pool's materials with their tokens and
//! labels, as tensors, and the losses of a forward pass.

#[allow(clippy::wildcard_imports)]
use super::*;

/// A batch on the CPU, laid out as the network wants it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Patches.
    pub b: usize,
    /// Tokens per pixel.
    pub k: usize,
    /// Patch edge.
    pub p: usize,
    /// [B, K, P, P, F].
    pub tokens: Vec<f32>,
    /// [B, K, P, P].
    pub mask: Vec<f32>,
    /// l, v, target, weights: 12 planes [12][B, K, P, P].
    pub geometry: Vec<f32>,
    /// [B, K, P, P].
    pub colour: Vec<f32>,
    /// [B, K, P, P].
    pub confidence: Vec<f32>,
    /// [B, 3, P, P].
    pub tangent: Vec<f32>,
    /// Per-pixel inputs [B, EXTRA_INPUTS, P, P].
    pub extra: Vec<f32>,
    /// [B, 13, P, P].
    pub labels: Vec<f32>,
}

/// Draws the batch of `step`.
#[must_use]
pub fn make_batch(
    sources: &[TokenSource<'_>],
    labels: &[&SvbrdfMaps],
    s: &TrainSettings,
    step: usize,
) -> Batch {
    let mut rng = Rng::new(mix(s.seed ^ mix(step as u64 + 1)));
    let n_images = sources[0].images.len();
    let (lo, hi) = (
        s.tokens.0.min(n_images).max(1),
        s.tokens.1.min(n_images).max(1),
    );
    let k = ((lo as f32).ln() + rng.next_f32() * ((hi as f32).ln() - (lo as f32).ln()))
        .exp()
        .round() as usize;
    let k = k.clamp(lo, hi);
    let p = s.patch;
    let b = (s.token_budget / (k * p * p)).clamp(2, 16);
    let picks: Vec<(usize, usize, usize, u64)> = (0..b)
        .map(|_| {
            let m = ((rng.next_f32() * sources.len() as f32) as usize).min(sources.len() - 1);
            let src = &sources[m];
            let x0 = (rng.next_f32() * (src.width().saturating_sub(p) + 1) as f32) as usize;
            let y0 = (rng.next_f32() * (src.height().saturating_sub(p) + 1) as f32) as usize;
            (
                m,
                x0.min(src.width().saturating_sub(p)),
                y0.min(src.height().saturating_sub(p)),
                mix(rng.seed() ^ rng.next_f32().to_bits() as u64),
            )
        })
        .collect();
    let pp = p * p;
    let parts: Vec<Batch> = picks
        .par_iter()
        .map(|&(m, x0, y0, subset_seed)| patch(&sources[m], labels[m], (x0, y0), k, p, subset_seed))
        .collect();
    // Concatenate; geometry planes are [12][B][K][P][P].
    let mut out = Batch {
        b,
        k,
        p,
        ..Batch::default()
    };
    for part in &parts {
        out.tokens.extend_from_slice(&part.tokens);
        out.mask.extend_from_slice(&part.mask);
        out.colour.extend_from_slice(&part.colour);
        out.confidence.extend_from_slice(&part.confidence);
        out.tangent.extend_from_slice(&part.tangent);
        out.extra.extend_from_slice(&part.extra);
        out.labels.extend_from_slice(&part.labels);
    }
    let plane = k * pp;
    for c in 0..12 {
        for part in &parts {
            out.geometry
                .extend_from_slice(&part.geometry[c * plane..(c + 1) * plane]);
        }
    }
    out
}

/// One patch of a batch: `k` images of `src` (a partial Fisher-Yates shuffle
/// seeded by `subset_seed`) at every pixel of the `p` x `p` patch at `(x0, y0)`,
/// with the labels of `lab`.
fn patch(
    src: &TokenSource<'_>,
    lab: &SvbrdfMaps,
    (x0, y0): (usize, usize),
    k: usize,
    p: usize,
    subset_seed: u64,
) -> Batch {
    let pp = p * p;
    // The images of this patch: a partial Fisher-Yates shuffle.
    let mut order: Vec<usize> = (0..src.images.len()).collect();
    let mut r = Rng::new(subset_seed);
    for i in 0..k {
        let j = i + ((r.next_f32() * (order.len() - i) as f32) as usize).min(order.len() - i - 1);
        order.swap(i, j);
    }
    let mut part = Batch {
        tokens: vec![0.0; k * pp * TOKEN_FEATURES],
        mask: vec![0.0; k * pp],
        geometry: vec![0.0; 12 * k * pp],
        colour: vec![0.0; k * pp],
        confidence: vec![0.0; k * pp],
        tangent: vec![0.0; 3 * pp],
        extra: vec![0.0; EXTRA_INPUTS * pp],
        labels: vec![0.0; LABELS * pp],
        ..Batch::default()
    };
    let mut toks: Vec<PixelToken> = Vec::with_capacity(k);
    for y in 0..p {
        for x in 0..p {
            let (col, row) = (x0 + x, y0 + y);
            let q = y * p + x;
            toks.clear();
            for (slot, &image) in order[..k].iter().enumerate() {
                let i = slot * pp + q;
                let plane = k * pp;
                if let Some(t) = src.token(image, col, row) {
                    toks.push(t);
                    part.tokens[i * TOKEN_FEATURES..(i + 1) * TOKEN_FEATURES]
                        .copy_from_slice(&t.features);
                    part.mask[i] = 1.0;
                    let g = [
                        t.l.x,
                        t.l.y,
                        t.l.z,
                        t.v.x,
                        t.v.y,
                        t.v.z,
                        t.target[0],
                        t.target[1],
                        t.target[2],
                        t.weights[0],
                        t.weights[1],
                        t.weights[2],
                    ];
                    for (c, &gv) in g.iter().enumerate() {
                        part.geometry[c * plane + i] = gv;
                    }
                    part.colour[i] = f32::from(u8::from(t.colour));
                    part.confidence[i] = src.confidence(col, row, t.l, t.v);
                } else {
                    // Harmless geometry for masked tokens (weight 0).
                    part.geometry[2 * plane + i] = 1.0;
                    part.geometry[5 * plane + i] = 1.0;
                }
            }
            let tg = src.tangent(col, row);
            part.tangent[q] = tg.x;
            part.tangent[pp + q] = tg.y;
            part.tangent[2 * pp + q] = tg.z;
            let extra = pixel_inputs(src.slopes(col, row), tg, &toks);
            for (c, &e) in extra.iter().enumerate() {
                part.extra[c * pp + q] = e;
            }
            let l = label_values(lab, row * src.width() + col);
            for (c, &lv) in l.iter().enumerate() {
                part.labels[c * pp + q] = lv;
            }
        }
    }
    part
}

/// The labels of pixel `j`: diffuse, specular x F0, F0, ln sigma, normal, alpha.
fn label_values(lab: &SvbrdfMaps, j: usize) -> [f32; LABELS] {
    let f0 = lab.f0[j];
    [
        lab.diffuse[j][0],
        lab.diffuse[j][1],
        lab.diffuse[j][2],
        lab.specular[j][0] * f0,
        lab.specular[j][1] * f0,
        lab.specular[j][2] * f0,
        f0,
        lab.sigma[j][0].ln(),
        lab.sigma[j][1].ln(),
        lab.normal[j][0],
        lab.normal[j][1],
        lab.normal[j][2],
        lab.alpha[j],
    ]
}

/// The tensors of a batch.
pub struct BatchTensors {
    /// [B, K, P, P, F].
    pub tokens: Tensor<5>,
    /// [B, K, P, P].
    pub mask: Tensor<4>,
    /// Per-pixel inputs [B, EXTRA_INPUTS, P, P].
    pub extra: Tensor<4>,
    /// [B, 13, P, P].
    pub labels: Tensor<4>,
    /// For the rendering loss.
    pub render: RenderInputs,
}

impl Batch {
    /// Moves the batch to `device`.
    #[must_use]
    pub fn to_tensors(&self, device: &Device) -> BatchTensors {
        let (b, k, p) = (self.b, self.k, self.p);
        let t4 = |v: &[f32], c: usize| {
            Tensor::<4>::from_data(TensorData::new(v.to_vec(), [b, c, p, p]), device)
        };
        let plane = b * k * p * p;
        let g: Vec<Tensor<4>> = (0..12)
            .map(|c| t4(&self.geometry[c * plane..(c + 1) * plane], k))
            .collect();
        let mask = t4(&self.mask, k);
        BatchTensors {
            tokens: Tensor::<5>::from_data(
                TensorData::new(self.tokens.clone(), [b, k, p, p, TOKEN_FEATURES]),
                device,
            ),
            extra: t4(&self.extra, EXTRA_INPUTS),
            labels: t4(&self.labels, LABELS),
            render: RenderInputs {
                l: [g[0].clone(), g[1].clone(), g[2].clone()],
                v: [g[3].clone(), g[4].clone(), g[5].clone()],
                target: [g[6].clone(), g[7].clone(), g[8].clone()],
                weights: [g[9].clone(), g[10].clone(), g[11].clone()],
                colour: t4(&self.colour, k),
                confidence: t4(&self.confidence, k) * mask.clone(),
                tangent: t4(&self.tangent, 3),
            },
            mask,
        }
    }
}

/// The prediction and losses of one batch.
pub struct StepLosses {
    /// The parameter loss.
    pub parameter: Tensor<1>,
    /// The rendering loss.
    pub render: Tensor<1>,
    /// The prediction.
    pub heads: Heads,
}

/// Forward pass and losses.
#[must_use]
pub fn forward_losses(net: &Net, t: &BatchTensors) -> StepLosses {
    let pooled = net.encode(t.tokens.clone(), t.mask.clone());
    let raw = net.forward_pooled(pooled, t.extra.clone());
    let h = heads(&raw);
    StepLosses {
        parameter: parameter_loss(&h, &t.labels),
        render: rendering_loss(&h, &t.render),
        heads: h,
    }
}
