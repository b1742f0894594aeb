//! svbrdf-inspector: load material scans and SVBRDF fits, re-render them under
//! every measured light and view, and compare.
//!
//! A tour of the modules, in dependency order (each may import only those above it):
//!
//! - [`model`]: the physics. The Ward BRDF of docs/model.md#ward-with-fresnel, local frames from the
//!   heightmap, the measurement model of docs/model.md#measurement-model, parameter maps and heightmap
//!   visibility. Pure f32 maths, no allocation per evaluation, no I/O.
//! - [`io`]: file formats. The one OpenEXR loader every EXR read goes through, the
//!   UBOFAB19 scanner layout (channel names, calibration `.mat`, `matXXXX.txt`),
//!   the f16 observation store, directional-light captures, the maps folder,
//!   ground-truth normal maps, and the output rules of docs/outputs.md (`io::output`:
//!   what may be written where, locks, atomic replacement and recovery; the
//!   identifiers outputs are recognised by in `io::markers`). Typed errors that
//!   name the file; every read bounded by the file's size.
//! - [`sim`]: the virtual scanner (docs/fitting.md#simulator): a TAC7-like rig, procedural and
//!   texture-derived material families, shadows, masking, noise, f16 output;
//!   truths that are not the fitted model (GGX, Beckmann, sheen), capture
//!   effects (clipping, LED position error, drift), steep geometry (ridges with
//!   80 degree flanks, a dome) in the scanner layout and directional-light
//!   captures of it (a sphere, shadowing threads, one bounce between them).
//! - [`rerender`]: re-renders a fit under measured geometries (the measurement
//!   model) or a free light on the CPU; the reference the GPU renderer and the
//!   metrics follow.
//! - [`gpu`]: the GPU twin of [`rerender`] for the compare view (WGSL in
//!   `shaders/`, drawn through egui-wgpu paint callbacks or off screen), and
//!   the one home of GPU plumbing (`gpu::device`: adapter choice, device,
//!   read-back) that the learned network uses too.
//! - [`fit`]: the reference fit (docs/fitting.md#reference-fit: Lambertian start, lobe search, robust
//!   Levenberg-Marquardt, colour stage) and the observation sources it and the
//!   learned fit read (scanner layout, directional captures).
//! - [`learned`]: the learned fit (docs/fitting.md#learned-fit): tokens, the set encoder and CNN,
//!   inference with refinement, training, the model file.
//! - [`metrics`]: docs/metrics.md#mad-and-rmse's MAD, RMSE, parameter and normal errors,
//!   perceptual errors (FLIP, Delta E 2000) and regions with their statistics;
//!   [`ranking`]: where a material fails (heat map, worst regions).
//! - [`eval`]: the report over a test set; [`eval_cache`]: its per-material
//!   cache keyed by the inputs; [`triage`]: flags and notes, their CSV.
//! - [`batch`]: a set's fits in shards (`batch fit --shard K/N`), skipping
//!   fits whose recorded inputs are unchanged, and the Slurm job array that
//!   runs them and merges their evaluation.
//! - [`figures`]: the seed's Figures 2 and 3 as on screen, rasterised on the CPU
//!   for `eval --out`, and the Figure 3 crops the window shows.
//! - [`export`]: a fit for renderers: Ward converted to glTF's microfacet
//!   material, its error under the measured geometries, glTF 2.0, MaterialX
//!   and USD writers with 16-bit textures and provenance.
//! - [`demo`]: the built-in demo set in the user's data directory.
//! - [`bench`]: the `bench` command's measurements.
//! - [`ui`]: the eframe application; reads the store, sends commands to workers.
//!
//! `tests/suite/architecture.rs` checks the order and that no modules import
//! each other round a circle.

pub mod batch;
pub mod bench;
pub mod demo;
pub mod eval;
pub mod eval_cache;
pub mod export;
pub mod figures;
pub mod fit;
pub mod gpu;
pub mod io;
pub mod learned;
pub mod metrics;
pub mod model;
pub mod ranking;
pub mod rerender;
pub mod sim;
pub mod triage;
pub mod ui;
