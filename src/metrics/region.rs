//! Regions of a material: a rectangle of pixels (a thread crossing, a
//! highlight, a stain) and the statistics of any image over it
//! (docs/metrics.md#regions): per channel mean, standard deviation, extremes
//! and percentiles, the counts of valid, masked and clipped pixels, and a
//! histogram.

use serde::{Deserialize, Serialize};

/// A rectangle of pixels: columns `x..x + w`, rows `y..y + h`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rect {
    /// First column.
    pub x: usize,
    /// First row.
    pub y: usize,
    /// Width in pixels.
    pub w: usize,
    /// Height in pixels.
    pub h: usize,
}

/// Why a rectangle cannot be used on a material.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum RegionError {
    /// Not `X,Y,W,H`.
    #[error(
        "{text:?}: a region is X,Y,W,H in pixels (four whole numbers), or the name of a saved region"
    )]
    Syntax {
        /// What was given.
        text: String,
    },
    /// No pixel in it.
    #[error("region {rect} is empty: it needs a width and a height of at least 1 pixel")]
    Empty {
        /// The rectangle.
        rect: Rect,
    },
    /// Wholly outside the image.
    #[error("region {rect} lies outside the {width} x {height} px material")]
    Outside {
        /// The rectangle.
        rect: Rect,
        /// The material's width.
        width: usize,
        /// The material's height.
        height: usize,
    },
}

impl std::fmt::Display for Rect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{},{},{},{}", self.x, self.y, self.w, self.h)
    }
}

impl Rect {
    /// Parses `X,Y,W,H`.
    ///
    /// # Errors
    /// Anything else.
    pub fn parse(text: &str) -> Result<Self, RegionError> {
        let v: Vec<usize> = text
            .split(',')
            .map(|p| p.trim().parse::<usize>())
            .collect::<Result<_, _>>()
            .map_err(|_| RegionError::Syntax { text: text.into() })?;
        match v[..] {
            [x, y, w, h] => Ok(Self { x, y, w, h }),
            _ => Err(RegionError::Syntax { text: text.into() }),
        }
    }

    /// The rectangle between two pixel corners (either order), both included.
    #[must_use]
    pub fn spanning(a: (usize, usize), b: (usize, usize)) -> Self {
        let (x0, x1) = (a.0.min(b.0), a.0.max(b.0));
        let (y0, y1) = (a.1.min(b.1), a.1.max(b.1));
        Self {
            x: x0,
            y: y0,
            w: x1 - x0 + 1,
            h: y1 - y0 + 1,
        }
    }

    /// Pixels in it.
    #[must_use]
    pub fn area(&self) -> usize {
        self.w * self.h
    }

    /// The part of it on a `width` x `height` image, and whether it was cut.
    ///
    /// # Errors
    /// An empty rectangle, or one with no pixel on the image.
    pub fn clamped(self, width: usize, height: usize) -> Result<(Self, bool), RegionError> {
        if self.w == 0 || self.h == 0 {
            return Err(RegionError::Empty { rect: self });
        }
        if self.x >= width || self.y >= height {
            return Err(RegionError::Outside {
                rect: self,
                width,
                height,
            });
        }
        let cut = Self {
            x: self.x,
            y: self.y,
            w: self.w.min(width - self.x),
            h: self.h.min(height - self.y),
        };
        Ok((cut, cut != self))
    }

    /// Whether pixel (`col`, `row`) is in it.
    #[must_use]
    pub fn contains(&self, col: usize, row: usize) -> bool {
        (self.x..self.x + self.w).contains(&col) && (self.y..self.y + self.h).contains(&row)
    }

    /// Row-major pixel indices of it on an image `width` wide.
    pub fn pixels(self, width: usize) -> impl Iterator<Item = usize> {
        (self.y..self.y + self.h)
            .flat_map(move |r| (self.x..self.x + self.w).map(move |c| r * width + c))
    }

    /// A `width` x `height` mask, true inside.
    #[must_use]
    pub fn mask(&self, width: usize, height: usize) -> Vec<bool> {
        (0..width * height)
            .map(|i| self.contains(i % width, i / width))
            .collect()
    }
}

/// One channel's statistics over a region's valid pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelStats {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub sd: f64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// 5th, 50th and 95th percentiles (nearest rank).
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
}

/// An image's statistics over a region.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RegionStats {
    /// Pixels with a value (every channel finite and not below 0).
    pub valid: usize,
    /// Pixels without one (masked, unmeasured, outside a fit) that did not clip.
    pub masked: usize,
    /// Pixels without a value because the measurement clipped (a lower
    /// bound: the truth is at least the clip level).
    pub clipped: usize,
    /// Per channel (one for grey, three for colour); `None` where no pixel is valid.
    pub channels: Vec<Option<ChannelStats>>,
}

/// The nearest-rank `q`-quantile of sorted values.
fn quantile(sorted: &[f32], q: f64) -> f64 {
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    f64::from(sorted[k])
}

fn channel_stats(mut v: Vec<f32>) -> Option<ChannelStats> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    let n = v.len() as f64;
    let mean = v.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = v
        .iter()
        .map(|&x| (f64::from(x) - mean).powi(2))
        .sum::<f64>()
        / n;
    Some(ChannelStats {
        mean,
        sd: var.sqrt(),
        min: f64::from(v[0]),
        max: f64::from(v[v.len() - 1]),
        p5: quantile(&v, 0.05),
        p50: quantile(&v, 0.5),
        p95: quantile(&v, 0.95),
    })
}

/// Whether a pixel's channels all hold a value.
#[must_use]
pub fn has_value(p: &[f32]) -> bool {
    p.iter().all(|v| v.is_finite() && *v >= 0.0)
}

/// The statistics of `planes` (one grey or three colour planes, row-major,
/// `width` wide; a value below 0 or not finite is no value) over `rect`;
/// `clipped`, where given, marks pixels whose measurement clipped (counted
/// apart from the masked ones).
#[must_use]
pub fn region_stats(
    planes: &[&[f32]],
    width: usize,
    rect: Rect,
    clipped: Option<&[bool]>,
) -> RegionStats {
    let mut out = RegionStats::default();
    let mut values: Vec<Vec<f32>> = vec![Vec::with_capacity(rect.area()); planes.len()];
    let mut px = [0.0f32; 3];
    for i in rect.pixels(width) {
        for (c, p) in planes.iter().enumerate() {
            px[c] = p.get(i).copied().unwrap_or(f32::NAN);
        }
        if has_value(&px[..planes.len()]) {
            out.valid += 1;
            for (c, v) in values.iter_mut().enumerate() {
                v.push(px[c]);
            }
        } else if clipped.is_some_and(|m| m.get(i) == Some(&true)) {
            out.clipped += 1;
        } else {
            out.masked += 1;
        }
    }
    out.channels = values.into_iter().map(channel_stats).collect();
    out
}

/// A histogram: `counts[k]` values in `[lo + k * step, lo + (k + 1) * step)`,
/// the last bin closed (`hi` included).
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    /// Lower edge of the first bin.
    pub lo: f64,
    /// Upper edge of the last bin.
    pub hi: f64,
    /// Counts per bin.
    pub counts: Vec<u64>,
}

impl Histogram {
    /// The counts of finite `values` in `bins` bins over `[lo, hi]` (values
    /// outside left out).
    #[must_use]
    pub fn of(values: impl Iterator<Item = f32>, lo: f64, hi: f64, bins: usize) -> Self {
        let bins = bins.max(1);
        let mut counts = vec![0u64; bins];
        let span = (hi - lo).max(f64::MIN_POSITIVE);
        for v in values {
            let v = f64::from(v);
            if !v.is_finite() || v < lo || v > hi {
                continue;
            }
            let k = (((v - lo) / span) * bins as f64) as usize;
            counts[k.min(bins - 1)] += 1;
        }
        Self { lo, hi, counts }
    }

    /// The centre of bin `k`.
    #[must_use]
    pub fn centre(&self, k: usize) -> f64 {
        self.lo + (k as f64 + 0.5) * (self.hi - self.lo) / self.counts.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rectangles_parse_clamp_and_refuse() {
        let r = Rect::parse("2, 3,4,5").unwrap();
        assert_eq!(
            r,
            Rect {
                x: 2,
                y: 3,
                w: 4,
                h: 5
            }
        );
        assert_eq!(r.to_string(), "2,3,4,5");
        for bad in ["1,2,3", "a,b,c,d", "1,2,3,-4", ""] {
            assert!(
                matches!(Rect::parse(bad), Err(RegionError::Syntax { .. })),
                "{bad}"
            );
        }
        assert_eq!(r.clamped(10, 10).unwrap(), (r, false));
        assert_eq!(
            r.clamped(4, 6).unwrap(),
            (
                Rect {
                    x: 2,
                    y: 3,
                    w: 2,
                    h: 3
                },
                true
            )
        );
        let e = r.clamped(2, 10).unwrap_err();
        assert!(e.to_string().contains("outside the 2 x 10 px"), "{e}");
        assert!(matches!(
            Rect { w: 0, ..r }.clamped(10, 10),
            Err(RegionError::Empty { .. })
        ));
        assert_eq!(
            Rect::spanning((5, 1), (2, 4)),
            Rect {
                x: 2,
                y: 1,
                w: 4,
                h: 4
            }
        );
        let m = Rect {
            x: 1,
            y: 1,
            w: 2,
            h: 1,
        }
        .mask(4, 3);
        assert_eq!(m.iter().filter(|&&b| b).count(), 2);
        assert!(m[5] && m[6] && !m[4]);
    }

    #[test]
    fn statistics_of_known_values() {
        // A 4 x 3 grey image; the region is its right 3 x 3: five values, one
        // pixel masked, three clipped (no value, marked).
        let img = [
            9.0, 1.0, 2.0, 3.0, 9.0, 4.0, -1.0, 6.0, 9.0, -1.0, -1.0, -1.0,
        ];
        let mut clipped = [false; 12];
        for k in [9, 10, 11] {
            clipped[k] = true;
        }
        let s = region_stats(
            &[&img],
            4,
            Rect {
                x: 1,
                y: 0,
                w: 3,
                h: 3,
            },
            Some(&clipped),
        );
        assert_eq!((s.valid, s.masked, s.clipped), (5, 1, 3));
        let c = s.channels[0].unwrap();
        // 1, 2, 3, 4, 6: mean 3.2, population sd sqrt(2.96).
        assert!((c.mean - 3.2).abs() < 1e-12);
        assert!((c.sd - 2.96f64.sqrt()).abs() < 1e-12);
        assert_eq!((c.min, c.max), (1.0, 6.0));
        assert_eq!((c.p5, c.p50, c.p95), (1.0, 3.0, 6.0));
        // Colour: a pixel is valid only with all three channels.
        let r = [0.5f32, 0.5];
        let g = [0.5f32, -1.0];
        let b = [0.5f32, 0.5];
        let s = region_stats(
            &[&r, &g, &b],
            2,
            Rect {
                x: 0,
                y: 0,
                w: 2,
                h: 1,
            },
            None,
        );
        assert_eq!((s.valid, s.masked), (1, 1));
        assert_eq!(s.channels.len(), 3);
        // Nothing valid: no statistics, no panic.
        let s = region_stats(
            &[&[-1.0f32][..]],
            1,
            Rect {
                x: 0,
                y: 0,
                w: 1,
                h: 1,
            },
            None,
        );
        assert_eq!(s.channels, vec![None]);
    }

    #[test]
    fn histogram_bins_and_edges() {
        let h = Histogram::of(
            [0.0, 0.1, 0.5, 0.99, 1.0, 1.5, f32::NAN].into_iter(),
            0.0,
            1.0,
            4,
        );
        assert_eq!(h.counts, vec![2, 0, 1, 2]);
        assert!((h.centre(0) - 0.125).abs() < 1e-12);
    }
}
