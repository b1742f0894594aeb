//! The set encoder on the CPU: its first layer's weights as plain arrays and
//! the fused pooling of a pixel's tokens (with its AVX2 twin).

#[allow(clippy::wildcard_imports)]
use super::*;

/// The set encoder's weights, copied out of the network for the fused pass
/// (width fixed at [`ENCODER_WIDTH`] so the inner loop is a fixed-size vector
/// operation the compiler unrolls and vectorises).
#[derive(Clone, Debug, PartialEq)]
pub struct EncoderWeights {
    /// `w[f][e]`: weight of feature `f` for output `e`.
    pub w: [[f32; ENCODER_WIDTH]; TOKEN_FEATURES],
    /// Bias per output.
    pub b: [f32; ENCODER_WIDTH],
}

impl EncoderWeights {
    /// Copies the encoder of `net` (whose width must be [`ENCODER_WIDTH`]).
    #[must_use]
    pub fn of(net: &Net) -> Self {
        // burn's Linear stores [d_input, d_output], the layout used here.
        let w = net
            .encoder
            .weight
            .val()
            .into_data()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        let b = net.encoder.bias.as_ref().map_or_else(
            || vec![0.0; ENCODER_WIDTH],
            |b| b.val().into_data().try_to_vec::<f32>().unwrap_or_default(),
        );
        let at = |v: &[f32], i: usize| v.get(i).copied().unwrap_or(0.0);
        Self {
            w: std::array::from_fn(|f| std::array::from_fn(|e| at(&w, f * ENCODER_WIDTH + e))),
            b: std::array::from_fn(|e| at(&b, e)),
        }
    }

    /// Pools the tokens of one pixel into `out` (`2 E + 1` values: mean and max
    /// of the ReLU outputs over the valid tokens, then the valid fraction of
    /// `total` observations). Returns the number of valid tokens.
    pub fn pool<'t>(
        &self,
        tokens: impl IntoIterator<Item = &'t [f32; TOKEN_FEATURES]>,
        total: usize,
        out: &mut [f32],
    ) -> usize {
        crate::simd_dispatch!(
            self.pool_avx2(tokens, total, out),
            self.pool_body::<false>(tokens, total, out)
        )
    }

    /// [`EncoderWeights::pool`] compiled with AVX2 and FMA (8-wide fused
    /// multiply-adds over the 32 outputs).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    pub(super) fn pool_avx2<'t>(
        &self,
        tokens: impl IntoIterator<Item = &'t [f32; TOKEN_FEATURES]>,
        total: usize,
        out: &mut [f32],
    ) -> usize {
        self.pool_body::<true>(tokens, total, out)
    }

    // Inlined into the AVX2 twin so that it is compiled with those features.
    // Two tokens at a time share each weight's load; with `FUSED` (the AVX2 +
    // FMA twin) each product and sum is one fused multiply-add (the GPU's
    // `fma` too), without it a multiply and an add (no FMA unit to call).
    #[allow(clippy::inline_always)]
    #[inline(always)]
    pub(super) fn pool_body<'t, const FUSED: bool>(
        &self,
        tokens: impl IntoIterator<Item = &'t [f32; TOKEN_FEATURES]>,
        total: usize,
        out: &mut [f32],
    ) -> usize {
        #[inline(always)]
        fn madd<const FUSED: bool>(w: f32, x: f32, a: f32) -> f32 {
            if FUSED { w.mul_add(x, a) } else { a + w * x }
        }
        let mut sum = [0.0f32; ENCODER_WIDTH];
        let mut max = [0.0f32; ENCODER_WIDTH];
        let mut n = 0usize;
        let mut tokens = tokens.into_iter();
        let mut add = |a: &[f32; ENCODER_WIDTH]| {
            for e in 0..ENCODER_WIDTH {
                let x = a[e].max(0.0);
                sum[e] += x;
                max[e] = max[e].max(x);
            }
        };
        while let Some(t1) = tokens.next() {
            let Some(t2) = tokens.next() else {
                n += 1;
                let mut a = self.b;
                for (wf, &x) in self.w.iter().zip(t1.iter()) {
                    for (ae, &we) in a.iter_mut().zip(wf.iter()) {
                        *ae = madd::<FUSED>(we, x, *ae);
                    }
                }
                add(&a);
                break;
            };
            n += 2;
            let (mut a1, mut a2) = (self.b, self.b);
            for (f, wf) in self.w.iter().enumerate() {
                let (x1, x2) = (t1[f], t2[f]);
                for e in 0..ENCODER_WIDTH {
                    a1[e] = madd::<FUSED>(wf[e], x1, a1[e]);
                    a2[e] = madd::<FUSED>(wf[e], x2, a2[e]);
                }
            }
            add(&a1);
            add(&a2);
        }
        let inv = 1.0 / (n.max(1) as f32);
        for e in 0..ENCODER_WIDTH {
            out[e] = sum[e] * inv;
            out[ENCODER_WIDTH + e] = max[e];
        }
        out[2 * ENCODER_WIDTH] = n as f32 / total.max(1) as f32;
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 + FMA twin (fused multiply-adds, two tokens at a time) and the
    /// portable body pool the same values within float rounding, for even and
    /// odd token counts (the lone last token) and none.
    #[test]
    fn the_fused_twin_pools_what_the_portable_body_pools() {
        let mut w = EncoderWeights {
            w: [[0.0; ENCODER_WIDTH]; TOKEN_FEATURES],
            b: [0.0; ENCODER_WIDTH],
        };
        let r = |i: usize| {
            ((i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f32 / (1u64 << 23) as f32
                - 1.0
        };
        for f in 0..TOKEN_FEATURES {
            for e in 0..ENCODER_WIDTH {
                w.w[f][e] = r(f * ENCODER_WIDTH + e);
            }
        }
        for e in 0..ENCODER_WIDTH {
            w.b[e] = 0.1 * r(1000 + e);
        }
        let tokens: Vec<[f32; TOKEN_FEATURES]> = (0..7)
            .map(|k| std::array::from_fn(|f| r(5000 + k * TOKEN_FEATURES + f)))
            .collect();
        for n in [0, 1, 6, 7] {
            let c = 2 * ENCODER_WIDTH + 1;
            let (mut fused, mut plain) = (vec![0.0; c], vec![0.0; c]);
            let a = w.pool(tokens[..n].iter(), 10, &mut fused);
            let b = w.pool_body::<false>(tokens[..n].iter(), 10, &mut plain);
            assert_eq!((a, b), (n, n));
            for (k, (x, y)) in fused.iter().zip(&plain).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-5 * (1.0 + y.abs()),
                    "{n} tokens, value {k}: {x} vs {y}"
                );
            }
            assert_eq!(plain[c - 1], n as f32 / 10.0);
        }
        // Some outputs are positive (the ReLU passes them), so the test sees
        // the sums, not only zeros.
        let mut out = vec![0.0; 2 * ENCODER_WIDTH + 1];
        w.pool(tokens.iter(), 7, &mut out);
        assert!(out[..ENCODER_WIDTH].iter().filter(|&&x| x > 0.0).count() > 4);
    }
}
