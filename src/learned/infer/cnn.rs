//! The CNN on the CPU for inference: channels-last, the 32 outputs of a pixel
//! as fused multiply-adds the compiler turns into four 8-wide ones (the AVX2 +
//! FMA twin), rows in parallel. The twin of burn's forward pass as
//! `net::Net::forward_pooled` runs it (a test compares the two); burn's conv
//! spends most of its time outside the multiply-adds (packing, allocation),
//! this one inside them. Training keeps burn (it needs the gradients).

#[allow(clippy::wildcard_imports)]
use super::*;
use crate::learned::net::ConvWeights;

/// The channels this pass is written for (the shipped shapes'
/// `NetConfig::channels`); a network of another width runs on burn.
const WIDTH: usize = 32;

/// One convolution, weights repacked as `[ky][kx][cin][cout]` for
/// channels-last input.
struct Layer {
    cin: usize,
    cout: usize,
    k: usize,
    dilation: usize,
    pad: usize,
    w: Vec<f32>,
    b: Vec<f32>,
}

impl Layer {
    fn of(c: &ConvWeights) -> Self {
        let (cin, cout, k) = (c.cin, c.cout, c.k);
        let mut w = vec![0.0f32; k * k * cin * cout];
        for o in 0..cout {
            for i in 0..cin {
                for ky in 0..k {
                    for kx in 0..k {
                        w[((ky * k + kx) * cin + i) * cout + o] =
                            c.weights[((o * cin + i) * k + ky) * k + kx];
                    }
                }
            }
        }
        Self {
            cin,
            cout,
            k,
            dilation: c.dilation,
            pad: c.pad,
            w,
            b: c.weights[cout * cin * k * k..].to_vec(),
        }
    }
}

/// The CNN's convolutions for the CPU pass.
pub struct CpuCnn {
    layers: Vec<Layer>,
    blocks: usize,
}

impl CpuCnn {
    /// The pass for `net`, or `None` where its width is not [`WIDTH`] (burn
    /// runs it then).
    #[must_use]
    pub fn new(net: &Net) -> Option<Self> {
        let (stem, blocks, head) = net.conv_weights();
        if stem.cout != WIDTH
            || blocks
                .iter()
                .flatten()
                .any(|c| c.cin != WIDTH || c.cout != WIDTH)
        {
            return None;
        }
        let n = blocks.len();
        let layers = std::iter::once(&stem)
            .chain(blocks.iter().flatten())
            .chain(std::iter::once(&head))
            .map(Layer::of)
            .collect();
        Some(Self { layers, blocks: n })
    }

    /// The CNN on one tile: `input` `[channels][h][w]` (the pooled features,
    /// then the per-pixel inputs) -> the head's output `[RAW_OUTPUTS][h][w]`,
    /// without the prior that `Net::forward_pooled` adds (as
    /// `GpuNetwork::cnn`).
    #[must_use]
    pub fn forward(&self, input: &[f32], w: usize, h: usize) -> Vec<f32> {
        let plane = w * h;
        let cin = self.layers[0].cin;
        let mut x = vec![0.0f32; plane * cin];
        for (c, src) in input.chunks_exact(plane).enumerate().take(cin) {
            for (i, &v) in src.iter().enumerate() {
                x[i * cin + c] = v;
            }
        }
        let mut x = conv(&self.layers[0], &x, (w, h), None, true);
        for b in 0..self.blocks {
            let t = conv(&self.layers[1 + 2 * b], &x, (w, h), None, true);
            x = conv(&self.layers[2 + 2 * b], &t, (w, h), Some(&x), true);
        }
        let head = &self.layers[1 + 2 * self.blocks];
        let y = conv(head, &x, (w, h), None, false);
        let mut out = vec![0.0f32; plane * head.cout];
        for (i, px) in y.chunks_exact(head.cout).enumerate() {
            for (o, &v) in px.iter().enumerate() {
                out[o * plane + i] = v;
            }
        }
        out
    }
}

/// One convolution of a channels-last `[h][w][cin]` tile, zero-padded (same
/// size out), plus `residual` (same shape as the output), then ReLU.
fn conv(
    layer: &Layer,
    input: &[f32],
    (w, h): (usize, usize),
    residual: Option<&[f32]>,
    relu: bool,
) -> Vec<f32> {
    let cout = layer.cout;
    let mut out = vec![0.0f32; w * h * cout];
    out.par_chunks_mut(w * cout)
        .enumerate()
        .for_each(|(y, row)| {
            let res = residual.map(|r| &r[y * w * cout..(y + 1) * w * cout]);
            if cout == WIDTH {
                crate::simd_dispatch!(
                    conv_row_avx2(layer, input, (w, h), y, res, row),
                    conv_row::<false>(layer, input, (w, h), y, res, row)
                );
            } else {
                conv_row::<false>(layer, input, (w, h), y, res, row);
            }
            if relu {
                for v in row.iter_mut() {
                    *v = v.max(0.0);
                }
            }
        });
    out
}

/// [`conv_row`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn conv_row_avx2(
    layer: &Layer,
    input: &[f32],
    size: (usize, usize),
    y: usize,
    residual: Option<&[f32]>,
    row: &mut [f32],
) {
    conv_row::<true>(layer, input, size, y, residual, row);
}

/// Output row `y` of a convolution (before ReLU): with `FUSED` each product
/// and sum is one fused multiply-add (only where the CPU has them).
#[allow(clippy::inline_always)]
#[inline(always)]
fn conv_row<const FUSED: bool>(
    layer: &Layer,
    input: &[f32],
    (w, h): (usize, usize),
    y: usize,
    residual: Option<&[f32]>,
    row: &mut [f32],
) {
    let (cin, cout, k, d, pad) = (layer.cin, layer.cout, layer.k, layer.dilation, layer.pad);
    let at = |p: usize, step: usize, n: usize| (p + step * d).checked_sub(pad).filter(|&q| q < n);
    for x in 0..w {
        let acc = &mut row[x * cout..(x + 1) * cout];
        acc.copy_from_slice(&layer.b);
        if let Some(r) = residual {
            for (a, &v) in acc.iter_mut().zip(&r[x * cout..(x + 1) * cout]) {
                *a += v;
            }
        }
        for ky in 0..k {
            let Some(yy) = at(y, ky, h) else { continue };
            for kx in 0..k {
                let Some(xx) = at(x, kx, w) else { continue };
                let px = &input[(yy * w + xx) * cin..(yy * w + xx + 1) * cin];
                let taps = &layer.w[(ky * k + kx) * cin * cout..(ky * k + kx + 1) * cin * cout];
                if cout == WIDTH {
                    // In registers for the tap's channels.
                    let mut a = [0.0f32; WIDTH];
                    a.copy_from_slice(acc);
                    for (&v, wr) in px.iter().zip(taps.chunks_exact(WIDTH)) {
                        for (ao, &wo) in a.iter_mut().zip(wr) {
                            *ao = madd::<FUSED>(wo, v, *ao);
                        }
                    }
                    acc.copy_from_slice(&a);
                } else {
                    for (&v, wr) in px.iter().zip(taps.chunks_exact(cout)) {
                        for (a, &wv) in acc.iter_mut().zip(wr) {
                            *a = madd::<FUSED>(wv, v, *a);
                        }
                    }
                }
            }
        }
    }
}

#[allow(clippy::inline_always)]
#[inline(always)]
fn madd<const FUSED: bool>(w: f32, x: f32, a: f32) -> f32 {
    if FUSED { w.mul_add(x, a) } else { a + w * x }
}
