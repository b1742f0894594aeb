//! Deterministic random numbers for the simulator. Counter-based (a hash of the
//! seed and a key), so a value does not depend on thread scheduling: the same seed
//! gives the same bytes with any number of threads.

/// SplitMix64's finaliser: a good 64-bit mixing function.
#[inline]
#[must_use]
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform value in [0, 1) for a key.
#[inline]
#[must_use]
pub fn uniform(seed: u64, key: u64) -> f32 {
    ((mix(seed ^ mix(key)) >> 40) as f32) * (1.0 / (1u64 << 24) as f32)
}

/// A standard normal value for a key (Box-Muller on two hashed uniforms).
#[inline]
#[must_use]
pub fn normal(seed: u64, key: u64) -> f32 {
    let u1 = uniform(seed, key.wrapping_mul(2)).max(1e-7);
    let u2 = uniform(seed, key.wrapping_mul(2).wrapping_add(1));
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// A small sequential generator for building maps.
#[derive(Clone, Debug)]
pub struct Rng {
    seed: u64,
    counter: u64,
}

impl Rng {
    /// A generator for a seed.
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self {
            seed: mix(seed),
            counter: 0,
        }
    }

    /// Next uniform in [0, 1).
    pub fn next_f32(&mut self) -> f32 {
        self.counter += 1;
        uniform(self.seed, self.counter)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }

    /// The seed, for counter-based draws of per-pixel noise.
    #[must_use]
    pub fn seed(&self) -> u64 {
        self.seed
    }
}

/// Smooth value noise in [0, 1] at (x, y) with lattice spacing 1, seeded.
#[must_use]
pub fn value_noise(seed: u64, x: f32, y: f32) -> f32 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let at = |i: f32, j: f32| {
        uniform(
            seed,
            ((i as i64 as u64) << 32) ^ (j as i64 as u64 & 0xffff_ffff),
        )
    };
    let top = at(xi, yi) * (1.0 - sx) + at(xi + 1.0, yi) * sx;
    let bottom = at(xi, yi + 1.0) * (1.0 - sx) + at(xi + 1.0, yi + 1.0) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// Fractal noise: `octaves` of value noise, halving amplitude, doubling frequency.
#[must_use]
pub fn fbm(seed: u64, x: f32, y: f32, octaves: u32) -> f32 {
    let (mut sum, mut amp, mut freq, mut norm) = (0.0, 1.0, 1.0, 0.0);
    for o in 0..octaves {
        sum += amp * value_noise(seed.wrapping_add(u64::from(o) * 7919), x * freq, y * freq);
        norm += amp;
        amp *= 0.5;
        freq *= 2.0;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_and_normal_are_reasonable() {
        let n = 20000;
        let (mut mean, mut var) = (0.0f64, 0.0f64);
        for k in 0..n {
            let u = uniform(7, k);
            assert!((0.0..1.0).contains(&u));
            let g = f64::from(normal(7, k));
            mean += g;
            var += g * g;
        }
        mean /= n as f64;
        var = var / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        assert_eq!(uniform(1, 2), uniform(1, 2));
        assert_ne!(uniform(1, 2), uniform(2, 2));
    }
}
