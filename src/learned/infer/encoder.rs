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
            self.pool_body(tokens, total, out)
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
        self.pool_body(tokens, total, out)
    }

    // Inlined into the AVX2 twin so that it is compiled with those features.
    #[allow(clippy::inline_always)]
    #[inline(always)]
    pub(super) fn pool_body<'t>(
        &self,
        tokens: impl IntoIterator<Item = &'t [f32; TOKEN_FEATURES]>,
        total: usize,
        out: &mut [f32],
    ) -> usize {
        let mut sum = [0.0f32; ENCODER_WIDTH];
        let mut max = [0.0f32; ENCODER_WIDTH];
        let mut n = 0usize;
        for t in tokens {
            n += 1;
            let mut a = self.b;
            for (wf, &tf) in self.w.iter().zip(t.iter()) {
                for (ae, &we) in a.iter_mut().zip(wf.iter()) {
                    *ae += we * tf;
                }
            }
            for e in 0..ENCODER_WIDTH {
                let x = a[e].max(0.0);
                sum[e] += x;
                max[e] = max[e].max(x);
            }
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
