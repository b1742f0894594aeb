//! A fit packed for the GPU: the texel layout of `shaders/panel.wgsl`'s fit
//! groups, with each pixel's local frame from the Rust model.

#[allow(clippy::wildcard_imports)]
use super::*;

/// A fit packed for the GPU (the layout of `shaders/panel.wgsl`'s fit groups).
pub struct FitPack {
    /// Width and height.
    pub size: (usize, usize),
    /// diffuse RGB + validity, 4 halves per pixel.
    pub diffuse: Vec<f16>,
    /// specular RGB + F0, 4 halves per pixel.
    pub specular: Vec<f16>,
    /// The local frame's tangent t + sigma_x.
    pub lobe: Vec<f32>,
    /// The local frame's normal n + sigma_y.
    pub normal: Vec<f32>,
}

impl FitPack {
    /// Packs `maps`, with each pixel's local frame from [`SvbrdfMaps::frame`]
    /// (the one implementation of docs/model.md#frames).
    #[must_use]
    pub fn new(maps: &SvbrdfMaps) -> Self {
        use rayon::prelude::*;
        let n = maps.len();
        let mut diffuse = vec![f16::ZERO; 4 * n];
        let mut specular = vec![f16::ZERO; 4 * n];
        let mut lobe = vec![0.0f32; 4 * n];
        let mut normal = vec![0.0f32; 4 * n];
        // In parallel bands of rows: a 1024^2 fit is a million frames.
        let band = 4 * maps.width.max(1) * 16;
        diffuse
            .par_chunks_mut(band)
            .zip(specular.par_chunks_mut(band))
            .zip(lobe.par_chunks_mut(band))
            .zip(normal.par_chunks_mut(band))
            .enumerate()
            .for_each(|(b, (((d_out, s_out), l_out), n_out))| {
                let i0 = b * band / 4;
                for k in 0..d_out.len() / 4 {
                    let i = i0 + k;
                    let d = maps.diffuse[i];
                    let valid = if maps.is_valid(i) { 1.0 } else { 0.0 };
                    d_out[4 * k..4 * k + 4]
                        .copy_from_slice(&[d[0], d[1], d[2], valid].map(f16::from_f32));
                    let s = maps.specular[i];
                    s_out[4 * k..4 * k + 4]
                        .copy_from_slice(&[s[0], s[1], s[2], maps.f0[i]].map(f16::from_f32));
                    let f = maps.frame(i);
                    l_out[4 * k..4 * k + 4].copy_from_slice(&[
                        f.t.x,
                        f.t.y,
                        f.t.z,
                        maps.sigma[i][0],
                    ]);
                    n_out[4 * k..4 * k + 4].copy_from_slice(&[
                        f.n.x,
                        f.n.y,
                        f.n.z,
                        maps.sigma[i][1],
                    ]);
                }
            });
        Self {
            size: (maps.width, maps.height),
            diffuse,
            specular,
            lobe,
            normal,
        }
    }

    /// One invalid pixel: what a panel binds when it shows no fit.
    #[must_use]
    pub fn empty() -> Self {
        Self {
            size: (1, 1),
            diffuse: vec![f16::ZERO; 4],
            specular: vec![f16::ZERO; 4],
            lobe: vec![1.0, 0.0, 0.0, 0.1],
            normal: vec![0.0, 0.0, 1.0, 0.1],
        }
    }
}
