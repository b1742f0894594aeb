//! Inference: a whole material, any size.
//!
//! The set encoder runs fused on the CPU ([`EncoderWeights::pool`]: one pass over
//! each pixel's observations, no token tensor), because as tensor operations it
//! would write 32 floats per observation (4 GB for a 512^2 material with 488
//! observations) before pooling them away. Its result, 65 values per pixel, is
//! kept in f16. The CNN then runs on tiles with a halo wider than its receptive
//! field, and only each tile's core is kept, so tiles join without seams: the
//! result equals one pass over the whole material.

use super::file::{ModelHeader, load_model, load_model_bytes};
use super::net::prior_raw;
use super::net::{ENCODER_WIDTH, EXTRA_INPUTS, Net, NetConfig, RAW_OUTPUTS, Variant, heads};
use super::tokens::{PixelScratch, PixelToken, TOKEN_FEATURES, TokenSource, pixel_inputs};
use crate::io::error::{FormatError, Result};
use crate::model::SvbrdfMaps;
use burn::tensor::{Device, Tensor, TensorData};
use half::f16;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

mod cnn;
mod encoder;
pub mod gpu;
mod refine;

pub use cnn::CpuCnn;
pub use encoder::EncoderWeights;
pub use gpu::{GpuNetwork, NetworkDevice};
pub use refine::{Refinement, refine};

/// A loaded network ready for inference.
pub struct LearnedModel {
    /// The network (plain flex device).
    pub net: Net,
    /// Its header.
    pub header: ModelHeader,
    /// Where it came from (a file, or the name of the built-in model).
    pub source: PathBuf,
    /// Refine the network's maps against the measurements ([`refine`], the
    /// default) instead of keeping the network's own maps.
    pub solve_albedos: bool,
    /// With `solve_albedos`: how ([`Refinement::default`]: lobe search, then
    /// LM polish on a subset, then the albedos).
    pub refinement: Refinement,
    /// The model file as loaded (size and time; the built-in models by name and
    /// size), recorded among a fit's inputs.
    pub stamp: crate::io::stamp::FileStamp,
    /// Where the encoder and the CNN run ([`NetworkDevice`]); `None` reads
    /// [`NetworkDevice::ENV`] at each fit (auto where unset).
    pub network_device: Option<NetworkDevice>,
    encoder: EncoderWeights,
    cnn: Option<CpuCnn>,
    device: Device,
}

/// The shipped patch model.
pub const SHIPPED_PATCH: &[u8] = include_bytes!("../../../assets/models/patch.svbrdfnet");

/// The shipped pixel-wise ablation.
pub const SHIPPED_PIXEL: &[u8] = include_bytes!("../../../assets/models/pixel.svbrdfnet");

impl LearnedModel {
    fn wrap(
        net: Net,
        header: ModelHeader,
        source: PathBuf,
        stamp: crate::io::stamp::FileStamp,
        device: Device,
    ) -> Self {
        let encoder = EncoderWeights::of(&net);
        let cnn = CpuCnn::new(&net);
        Self {
            net,
            header,
            source,
            stamp,
            solve_albedos: true,
            refinement: Refinement::default(),
            network_device: None,
            encoder,
            cnn,
            device,
        }
    }

    /// Loads a model file.
    pub fn load(path: &Path) -> Result<Self> {
        let device = Device::flex();
        let stamp = crate::io::stamp::FileStamp::of(path, path.display().to_string())?;
        let (net, header) = load_model(path, None, &device)?;
        Ok(Self::wrap(net, header, path.to_path_buf(), stamp, device))
    }

    /// The model shipped inside the program.
    pub fn shipped(variant: Variant) -> Result<Self> {
        let device = Device::flex();
        let (bytes, name) = match variant {
            Variant::Patch => (SHIPPED_PATCH, "assets/models/patch.svbrdfnet"),
            Variant::Pixel => (SHIPPED_PIXEL, "assets/models/pixel.svbrdfnet"),
        };
        let (net, header) = load_model_bytes(Path::new(name), bytes, Some(variant), &device)?;
        let stamp = crate::io::stamp::FileStamp {
            file: format!(
                "built-in {name} of svbrdf-inspector {}",
                env!("CARGO_PKG_VERSION")
            ),
            bytes: bytes.len() as u64,
            modified_ns: 0,
        };
        Ok(Self::wrap(net, header, PathBuf::from(name), stamp, device))
    }

    /// Wraps a network being trained (for validation during training).
    #[must_use]
    pub fn from_net(net: Net, config: NetConfig, training_tokens: (usize, usize)) -> Self {
        let device = Device::flex();
        let header = ModelHeader {
            format_version: super::file::MODEL_FORMAT_VERSION,
            config,
            training_tokens,
            training: serde_json::Value::Null,
        };
        let stamp = crate::io::stamp::FileStamp {
            file: "(a network in training)".into(),
            bytes: 0,
            modified_ns: 0,
        };
        Self::wrap(net, header, PathBuf::from("(training)"), stamp, device)
    }

    /// The variant.
    #[must_use]
    pub fn variant(&self) -> Variant {
        self.header.config.variant
    }
}

/// What a learned fit reports besides the maps.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LearnedStats {
    /// Seconds for the set encoder (all pixels).
    pub encode_seconds: f64,
    /// Seconds for the CNN and heads.
    pub network_seconds: f64,
    /// Seconds for the refinement: lobe search, LM polish and albedo solve (0
    /// where the network's maps are kept).
    pub albedo_seconds: f64,
    /// Mean LM iterations per pixel of the polish.
    pub polish_iterations: f64,
    /// The refinement's record: CPU seconds (all threads) per step
    /// (`gather_seconds`, `init_seconds` for the Lambertian restart check,
    /// `search_seconds`, `lm_seconds`, `colour_seconds`) and iterations.
    pub refinement: crate::fit::reference::FitStats,
    /// Mean valid observations per pixel.
    pub mean_tokens: f64,
    /// Pixels without any valid observation (marked invalid).
    pub empty_pixels: usize,
    /// A warning when the observations per pixel are far outside training.
    pub warning: Option<String>,
    /// Where the encoder and the CNN ran: `cpu`, or `gpu: ` and the adapter.
    pub network_device: String,
}

/// Progress units of one encoder row ([`fit_learned`]): the phases' units are
/// in proportion to their time, measured on a 256^2 scanner material (688
/// images; encoder 2.1 s, CNN 0.5 s, refinement 7.9 s on 2 cores), so that
/// progress, and the ETA the window derives from it, hold across the phases.
pub const ENCODER_ROW: usize = 2;
/// The CNN's share of the encoder's time, in percent (see [`ENCODER_ROW`]).
pub const CNN_SHARE_PERCENT: usize = 25;
/// Progress units of one refinement row (see [`ENCODER_ROW`]).
pub const REFINE_ROW: usize = 8;

/// Core tile edge of the CNN pass (pixels).
pub const TILE: usize = 192;

/// Halo around each tile: at least the receptive field radius (15 px).
pub const HALO: usize = 16;

/// Runs the learned fit on a material. `progress(done, total)` counts pixel rows
/// of the encoder, tiles of the CNN, then (with [`LearnedModel::solve_albedos`])
/// pixel rows of the refinement, each phase in units in proportion to its time
/// ([`ENCODER_ROW`]), and returns false to cancel.
pub fn fit_learned(
    source: &TokenSource<'_>,
    model: &LearnedModel,
    progress: &mut (dyn FnMut(usize, usize) -> bool + Send),
) -> Result<(SvbrdfMaps, LearnedStats)> {
    fit_learned_tiled(source, model, TILE, progress)
}

/// The network on one tile of `tile` pixels at (`cx0`, `cy0`) with a halo of
/// [`HALO`] pixels (the pooled features and per-pixel inputs of the whole
/// material in, the tile's core written to `maps`; pixels without
/// observations become invalid).
fn network_tile(
    (model, gpu): (&LearnedModel, Option<&GpuNetwork>),
    (pooled, extra, counts): (&[f16], &[[f32; EXTRA_INPUTS]], &[u32]),
    (w, h, c): (usize, usize, usize),
    core: (usize, usize, usize),
    maps: &mut SvbrdfMaps,
    validity: &mut [f32],
) -> std::result::Result<(), String> {
    let (cx0, cy0, tile) = core;
    let (cx1, cy1) = ((cx0 + tile).min(w), (cy0 + tile).min(h));
    let (x0, y0) = (cx0.saturating_sub(HALO), cy0.saturating_sub(HALO));
    let (x1, y1) = ((cx1 + HALO).min(w), (cy1 + HALO).min(h));
    let (tw, th) = (x1 - x0, y1 - y0);
    let mut input = vec![0.0f32; (c + EXTRA_INPUTS) * tw * th];
    for y in 0..th {
        for x in 0..tw {
            let i = (y0 + y) * w + (x0 + x);
            for k in 0..c {
                input[(k * th + y) * tw + x] = pooled[i * c + k].to_f32();
            }
            for k in 0..EXTRA_INPUTS {
                input[((c + k) * th + y) * tw + x] = extra[i][k];
            }
        }
    }
    let head = match gpu {
        Some(g) => Some(g.cnn(&input, tw, th)?),
        None => model.cnn.as_ref().map(|c| c.forward(&input, tw, th)),
    };
    let input = Tensor::<4>::from_data(
        TensorData::new(input, [1, c + EXTRA_INPUTS, th, tw]),
        &model.device,
    );
    let pooled_t = input.clone().narrow(1, 0, c);
    let extra_t = input.narrow(1, c, EXTRA_INPUTS);
    let raw = match head {
        None => model.net.forward_pooled(pooled_t, extra_t),
        Some(head) => {
            Tensor::<4>::from_data(
                TensorData::new(head, [1, RAW_OUTPUTS, th, tw]),
                &model.device,
            ) + prior_raw(&extra_t)
        }
    };
    debug_assert_eq!(raw.dims()[1], RAW_OUTPUTS);
    let p = heads(&raw);
    let get = |t: Tensor<4>| t.into_data().try_to_vec::<f32>().unwrap_or_default();
    let (diffuse, spec, f0, ls, normal, rot) = (
        get(p.diffuse),
        get(p.spec_f0),
        get(p.f0),
        get(p.log_sigma),
        get(p.normal),
        get(p.rot),
    );
    let plane = tw * th;
    for y in cy0..cy1 {
        for x in cx0..cx1 {
            let i = y * w + x;
            let j = (y - y0) * tw + (x - x0);
            if counts[i] == 0 {
                validity[i] = 0.0;
                continue;
            }
            let f0v = f0[j];
            maps.diffuse[i] = [diffuse[j], diffuse[plane + j], diffuse[2 * plane + j]];
            maps.specular[i] = [
                spec[j] / f0v,
                spec[plane + j] / f0v,
                spec[2 * plane + j] / f0v,
            ];
            maps.f0[i] = f0v;
            maps.sigma[i] = [ls[j].exp(), ls[plane + j].exp()];
            maps.normal[i] = [normal[j], normal[plane + j], normal[2 * plane + j]];
            maps.alpha[i] = crate::model::frame::wrap_alpha(0.5 * rot[plane + j].atan2(rot[j]));
        }
    }
    Ok(())
}

/// [`fit_learned`] with a chosen core tile edge (tests check that the result
/// does not depend on it).
pub fn fit_learned_tiled(
    source: &TokenSource<'_>,
    model: &LearnedModel,
    tile: usize,
    progress: &mut (dyn FnMut(usize, usize) -> bool + Send),
) -> Result<(SvbrdfMaps, LearnedStats)> {
    fit_learned_showing(source, model, tile, progress, &|_| {})
}

/// The set encoder over every pixel, rows in parallel: the pooled features
/// (in f16), the valid token counts and the per-pixel inputs. With `gpu` the
/// pooling runs there, band by band, while the CPU computes the same band's
/// per-pixel inputs. `row_done(rows done)` returns false to cancel (then
/// `Ok(None)`).
#[allow(clippy::type_complexity)]
fn encode(
    source: &TokenSource<'_>,
    model: &LearnedModel,
    gpu: Option<&GpuNetwork>,
    row_done: &(dyn Fn(usize) -> bool + Sync),
) -> std::result::Result<Option<(Vec<f16>, Vec<u32>, Vec<[f32; EXTRA_INPUTS]>)>, String> {
    let (w, h) = (source.width(), source.height());
    let c = model.header.config.pooled();
    let mut pooled = vec![f16::ZERO; c * w * h];
    let mut counts = vec![0u32; w * h];
    let mut extra = vec![[0.0f32; EXTRA_INPUTS]; w * h];
    let Some(gpu) = gpu else {
        let done = encode_rows(
            source,
            model,
            0,
            true,
            (&mut pooled, &mut counts, &mut extra),
            row_done,
        );
        return Ok(done.then_some((pooled, counts, extra)));
    };
    let band = gpu.band_rows(source);
    let bands = pooled
        .chunks_mut(c * w * band)
        .zip(counts.chunks_mut(w * band))
        .zip(extra.chunks_mut(w * band));
    for (k, ((p, n), e)) in bands.enumerate() {
        let (row0, rows) = (k * band, n.len() / w);
        let (on_gpu, done) = std::thread::scope(|s| {
            let job = std::thread::Builder::new()
                .name("gpu-encoder".into())
                .spawn_scoped(s, || gpu.encode_band(source, row0, rows));
            let done = encode_rows(source, model, row0, false, (p, n, e), &|d| {
                row_done(row0 + d)
            });
            let on_gpu = match job {
                Ok(j) => j
                    .join()
                    .unwrap_or_else(|_| Err("the GPU encoder's thread panicked".into())),
                Err(e) => Err(e.to_string()),
            };
            (on_gpu, done)
        });
        let (values, _) = on_gpu?;
        if !done {
            return Ok(None);
        }
        for (o, v) in p.iter_mut().zip(values) {
            *o = f16::from_f32(v);
        }
    }
    Ok(Some((pooled, counts, extra)))
}

/// [`encode`] on the CPU for the rows from `row0` that the slices hold: with
/// `pool` the tokens are pooled into `pooled` too (else it is left alone).
/// Returns false where `row_done(rows done)` cancelled.
fn encode_rows(
    source: &TokenSource<'_>,
    model: &LearnedModel,
    row0: usize,
    pool: bool,
    (pooled, counts, extra): (&mut [f16], &mut [u32], &mut [[f32; EXTRA_INPUTS]]),
    row_done: &(dyn Fn(usize) -> bool + Sync),
) -> bool {
    let w = source.width();
    let c = model.header.config.pooled();
    let total_obs = source.images.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    pooled
        .par_chunks_mut(c * w)
        .zip(counts.par_chunks_mut(w))
        .zip(extra.par_chunks_mut(w))
        .enumerate()
        .for_each_init(
            || {
                (
                    PixelScratch::default(),
                    Vec::<PixelToken>::new(),
                    vec![0.0f32; c],
                )
            },
            |(scratch, toks, buf), (k, ((out, cnt), ext))| {
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return;
                }
                let row = row0 + k;
                for col in 0..w {
                    toks.clear();
                    source.for_each_token(col, row, scratch, |t| toks.push(*t));
                    if pool {
                        model
                            .encoder
                            .pool(toks.iter().map(|t| &t.features), total_obs, buf);
                        for (o, &v) in out[col * c..(col + 1) * c].iter_mut().zip(buf.iter()) {
                            *o = f16::from_f32(v);
                        }
                    }
                    cnt[col] = toks.len() as u32;
                    ext[col] =
                        pixel_inputs(source.slopes(col, row), source.tangent(col, row), toks);
                }
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if !row_done(d) {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
            },
        );
    !stop.load(std::sync::atomic::Ordering::Relaxed)
}

/// The GPU for `model`'s network where its [`LearnedModel::network_device`]
/// (or the environment's) asks for one, and where it ran, in words.
fn open_network(model: &LearnedModel) -> std::result::Result<(Option<GpuNetwork>, String), String> {
    let choice = match model.network_device {
        Some(c) => c,
        None => NetworkDevice::from_env()?,
    };
    let gpu = GpuNetwork::open(choice, &model.net, &model.encoder)?;
    let name = gpu
        .as_ref()
        .map_or_else(|| "cpu".to_string(), |g| format!("gpu: {}", g.adapter));
    Ok((gpu, name))
}

/// [`fit_learned_tiled`] that hands the network's own maps to `on_network`
/// before the refinement starts (the window shows them while it runs).
pub fn fit_learned_showing(
    source: &TokenSource<'_>,
    model: &LearnedModel,
    tile: usize,
    progress: &mut (dyn FnMut(usize, usize) -> bool + Send),
    on_network: &dyn Fn(&SvbrdfMaps),
) -> Result<(SvbrdfMaps, LearnedStats)> {
    let tile = tile.max(1);
    let (w, h) = (source.width(), source.height());
    let c = model.header.config.pooled();
    let tiles_x = w.div_ceil(tile);
    let tiles_y = h.div_ceil(tile);
    // Progress in units of about equal time, so that an ETA holds across the
    // phases: an encoder row is ENCODER_ROW units, the CNN CNN_SHARE of the
    // encoder's units spread over its tiles, a refinement row REFINE_ROW.
    let tiles = tiles_x * tiles_y;
    let cnn_units = (h * ENCODER_ROW * CNN_SHARE_PERCENT / 100).max(tiles);
    let tile_units = |k: usize| k * cnn_units / tiles;
    let enc_total = h * ENCODER_ROW;
    let total = enc_total
        + cnn_units
        + if model.solve_albedos {
            h * REFINE_ROW
        } else {
            0
        };
    let cancelled = || FormatError::Cancelled {
        path: source.dir.clone(),
    };
    let gpu_error =
        |e: String| FormatError::invalid(&source.dir, format!("{e}; {}", NetworkDevice::CPU_HINT));
    let t0 = std::time::Instant::now();
    let (gpu, network_device) =
        open_network(model).map_err(|e| FormatError::invalid(&source.dir, e))?;
    // Rows finish in parallel and report in any order: what is reported
    // never goes back.
    let mut last = 0usize;
    let mut monotone = |d: usize, n: usize| {
        last = last.max(d);
        progress(last, n)
    };
    let progress = std::sync::Mutex::new(&mut monotone);
    // 1. Fused encoder, rows in parallel, pooled features in f16.
    let encoded = encode(source, model, gpu.as_ref(), &|d| {
        progress
            .try_lock()
            .map_or(true, |mut p| p(d * ENCODER_ROW, total))
    })
    .map_err(gpu_error)?;
    let Some((pooled, counts, extra)) = encoded else {
        return Err(cancelled());
    };
    let encode_seconds = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();

    // 2. CNN per tile with halo; keep the core.
    let (w_mm, h_mm) = source.size_mm;
    let mut maps = SvbrdfMaps::unfitted(w, h, w_mm, h_mm);
    maps.validity = None;
    maps.height_map_mm.clone_from(&source.relief.height_mm);
    let mut validity = vec![1.0f32; w * h];
    let mut tile_index = 0;
    for ty in 0..tiles_y {
        for tx in 0..tiles_x {
            network_tile(
                (model, gpu.as_ref()),
                (&pooled, &extra, &counts),
                (w, h, c),
                (tx * tile, ty * tile, tile),
                &mut maps,
                &mut validity,
            )
            .map_err(gpu_error)?;
            tile_index += 1;
            let mut p = progress
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if !p(enc_total + tile_units(tile_index), total) {
                return Err(cancelled());
            }
        }
    }
    let empty_pixels = validity.iter().filter(|&&v| v == 0.0).count();
    if empty_pixels > 0 {
        maps.validity = Some(validity);
    }
    let network_seconds = t1.elapsed().as_secs_f64();
    let t2 = std::time::Instant::now();
    let mut polish_iterations = 0.0;
    let mut refinement = crate::fit::reference::FitStats::default();
    if model.solve_albedos {
        on_network(&maps);
        let obs = source.observation_source();
        let progress = progress
            .into_inner()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let base = enc_total + cnn_units;
        let progress = std::sync::Mutex::new(progress);
        let rows = std::sync::atomic::AtomicUsize::new(0);
        let refined = refine(obs.as_ref(), &mut maps, &model.refinement, &|| {
            let d = rows.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress
                .try_lock()
                .map_or(true, |mut p| p(base + d.min(h) * REFINE_ROW, total))
        });
        let Some(polish) = refined else {
            return Err(cancelled());
        };
        // The last row's report may have met a busy lock: done is done.
        let mut p = progress
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        p(total, total);
        polish_iterations = polish.iterations as f64 / polish.pixels.max(1) as f64;
        refinement = polish;
    }
    let albedo_seconds = if model.solve_albedos {
        t2.elapsed().as_secs_f64()
    } else {
        0.0
    };
    // A NaN anywhere (a damaged model, a degenerate solve) is an invalid
    // pixel, never a panic or a map that cannot be written.
    let empty_pixels = empty_pixels + maps.invalidate_non_finite();
    // Over the pixels that have observations: a capture's masked background
    // (none at all) says nothing about what the model sees where it fits.
    let observed = counts.iter().filter(|&&n| n > 0).count();
    let mean_tokens = counts.iter().map(|&n| f64::from(n)).sum::<f64>() / observed.max(1) as f64;
    let (lo, hi) = model.header.training_tokens;
    let warning = (mean_tokens < 0.5 * lo as f64 || mean_tokens > 2.0 * hi as f64).then(|| {
        format!(
            "{mean_tokens:.0} valid observations per observed pixel on average, far outside the {lo}..{hi} this model was trained with; expect lower accuracy"
        )
    });
    Ok((
        maps,
        LearnedStats {
            encode_seconds,
            network_seconds,
            albedo_seconds,
            polish_iterations,
            refinement,
            mean_tokens,
            empty_pixels,
            warning,
            network_device,
        },
    ))
}
