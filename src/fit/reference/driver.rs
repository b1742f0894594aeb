//! The driver: fits every pixel of a source in tiles on the thread pool, with
//! progress, cancellation and each finished tile handed to the caller (the
//! window shows them as they land).

#[allow(clippy::wildcard_imports)]
use super::*;

/// Progress of a running fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FitProgress {
    /// Pixels done.
    pub done: usize,
    /// Pixels in all.
    pub total: usize,
}

/// A finished tile, for showing a fit while it runs.
#[derive(Clone, Debug, PartialEq)]
pub struct TileResult {
    /// Tile origin (column, row) in pixels.
    pub origin: (usize, usize),
    /// Tile size (width, height).
    pub size: (usize, usize),
    /// The pixel fits, row-major within the tile.
    pub pixels: Vec<PixelFit>,
}

impl TileResult {
    /// Writes this tile's pixels into `maps` (and marks them valid or not).
    pub fn apply_to(&self, maps: &mut SvbrdfMaps) {
        let w = maps.width;
        for (k, p) in self.pixels.iter().enumerate() {
            let i = (self.origin.1 + k / self.size.0) * w + self.origin.0 + k % self.size.0;
            maps.diffuse[i] = p.diffuse;
            maps.specular[i] = p.specular;
            maps.f0[i] = p.lobe.f0;
            maps.sigma[i] = [p.lobe.sigma_x, p.lobe.sigma_y];
            maps.normal[i] = p.lobe.normal.to_array();
            maps.alpha[i] = p.lobe.alpha;
            let n = maps.len();
            maps.uncertainty
                .get_or_insert_with(|| vec![ParamSigma::CAP; n])[i] = p.sigma;
            maps.colour_uncertainty
                .get_or_insert_with(|| vec![[1.0; 6]; n])[i] = p.colour_sigma;
            if let Some(v) = &mut maps.validity {
                v[i] = match (p.valid, p.constrained) {
                    (true, false) => 1.0,
                    (true, true) => CONSTRAINED_VALIDITY,
                    (false, _) => 0.0,
                };
            }
        }
    }
}

/// Tile edge of the fit's work units.
pub const FIT_TILE: usize = 16;

/// Fits a whole material. `init` (same size) warm-starts every pixel;
/// `progress` returns false to cancel (then `None` is returned); `on_tile` sees
/// each finished tile.
pub fn fit_source(
    source: &dyn ObservationSource,
    init: Option<&SvbrdfMaps>,
    settings: &ReferenceSettings,
    progress: &(dyn Fn(FitProgress) -> bool + Sync),
    on_tile: &(dyn Fn(&TileResult) + Sync),
) -> Option<(SvbrdfMaps, FitStats)> {
    let (w, h) = (source.width(), source.height());
    let (tx, ty) = (w.div_ceil(FIT_TILE), h.div_ceil(FIT_TILE));
    let done = AtomicUsize::new(0);
    let cancelled = AtomicBool::new(false);
    let total = w * h;
    let tiles: Vec<(TileResult, FitStats)> = (0..tx * ty)
        .into_par_iter()
        .map_init(
            || (LmWorkspace::default(), PixelObs::default()),
            |(ws, px), t| {
                let (x0, y0) = ((t % tx) * FIT_TILE, (t / tx) * FIT_TILE);
                let (tw, th) = (FIT_TILE.min(w - x0), FIT_TILE.min(h - y0));
                let mut stats = FitStats::default();
                let mut pixels = Vec::with_capacity(tw * th);
                if cancelled.load(Ordering::Relaxed) {
                    return (
                        TileResult {
                            origin: (x0, y0),
                            size: (0, 0),
                            pixels,
                        },
                        stats,
                    );
                }
                for r in 0..th {
                    // Check for cancellation every row, so a cancel takes effect
                    // within a row of pixels rather than a whole tile.
                    if cancelled.load(Ordering::Relaxed)
                        || (r > 0
                            && !progress(FitProgress {
                                done: done.load(Ordering::Relaxed),
                                total,
                            }))
                    {
                        cancelled.store(true, Ordering::Relaxed);
                        break;
                    }
                    for c in 0..tw {
                        let (col, row) = (x0 + c, y0 + r);
                        source.gather(col, row, px);
                        // Zero-confidence observations (shadowed, grazing) carry no
                        // information; dropping them saves their evaluations.
                        px.grey.retain(|o| o.weight > 0.0);
                        let start = init.map(|m| {
                            let i = row * w + col;
                            let lum = |x: [f32; 3]| 0.2126 * x[0] + 0.7152 * x[1] + 0.0722 * x[2];
                            Lobe {
                                a_d: lum(m.diffuse[i]),
                                a_s: lum(m.specular[i]),
                                f0: m.f0[i],
                                sigma_x: m.sigma[i][0],
                                sigma_y: m.sigma[i][1],
                                alpha: m.alpha[i],
                                normal: Vec3::from_array(m.normal[i]).normalize(),
                            }
                        });
                        pixels.push(fit_pixel(px, start.as_ref(), settings, ws, &mut stats));
                    }
                }
                let tile = TileResult {
                    origin: (x0, y0),
                    size: (tw, th),
                    pixels,
                };
                on_tile(&tile);
                let d = done.fetch_add(tw * th, Ordering::Relaxed) + tw * th;
                if !progress(FitProgress { done: d, total }) {
                    cancelled.store(true, Ordering::Relaxed);
                }
                (tile, stats)
            },
        )
        .collect();
    if cancelled.load(Ordering::Relaxed) {
        return None;
    }
    let (width_mm, height_mm) = source.size_mm();
    let mut maps = SvbrdfMaps::unfitted(w, h, width_mm, height_mm);
    maps.height_map_mm = source.height_map_mm();
    let mut stats = FitStats::default();
    for (tile, s) in &tiles {
        stats = stats.merge(s);
        tile.apply_to(&mut maps);
    }
    let validity = maps.validity.take().unwrap_or_default();
    // Kept where any pixel is invalid or constrained.
    maps.validity = validity.iter().any(|&v| v < 1.0).then_some(validity);
    Some((maps, stats))
}

/// Checks that a warm-start fit (read from `path`) matches the source's size.
pub fn check_init(
    path: &std::path::Path,
    init: &SvbrdfMaps,
    source: &dyn ObservationSource,
) -> Result<(), crate::io::FormatError> {
    if (init.width, init.height) == (source.width(), source.height()) {
        Ok(())
    } else {
        Err(crate::io::FormatError::SizeMismatch {
            path: path.into(),
            what: "the --init fit".into(),
            found_width: init.width,
            found_height: init.height,
            expected_width: source.width(),
            expected_height: source.height(),
        })
    }
}
