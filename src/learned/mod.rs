//! The learned fit (docs/fitting.md#learned-fit, after Merzbach et al. 2019): a network that predicts
//! the 13 parameter maps from a material's observations in seconds.
//!
//! - [`tokens`]: each valid observation of a pixel as one token (value, light
//!   and view direction), so one model serves any rig and observation count.
//! - [`net`]: the burn network (set encoder, patch CNN or pixel MLP, range-safe
//!   heads) and its losses (parameters; rendering through docs/model.md#measurement-model's model).
//! - [`train`]: the `train` command's loop, checkpoints and exact resume.
//! - [`infer`]: whole materials, fused CPU encoder, CNN tiles without seams;
//!   [`infer::gpu`] the encoder and the CNN as WGSL compute shaders, where
//!   the adapter is a real GPU (or when asked for).
//! - [`file`]: the versioned model file.
//! - [`run`]: load, fit and write a material (the CLI and `batch fit`).

pub mod file;
pub mod infer;
pub mod net;
pub mod run;
pub mod tokens;
pub mod train;

pub use infer::{LearnedModel, LearnedStats, fit_learned};
pub use net::Variant;

/// The fit folder of the network's own maps (no refinement), which the
/// inspector's "Fit network only" writes beside `fits/learned`.
pub const NETWORK_FIT: &str = crate::model::FitRole::LearnedNetwork.name();

/// The `producer` record of a learned fit's `fit.json`: the model, its training
/// record, the coverage (and its warning) and the time split.
#[must_use]
pub fn producer(
    model: &LearnedModel,
    stats: &LearnedStats,
    seconds: f64,
) -> crate::io::maps_folder::Producer {
    crate::io::maps_folder::Producer {
        method: crate::model::FitRole::Learned.name().into(),
        settings: serde_json::json!({
            "fitter": "svbrdf-inspector learned (set encoder + CNN, burn flex)",
            "model": model.source.display().to_string(),
            "variant": model.variant().name(),
            "model_training": model.header.training,
            "mean_observations_per_pixel": stats.mean_tokens,
            "empty_pixels": stats.empty_pixels,
            "warning": stats.warning,
            "encode_seconds": stats.encode_seconds,
            "network_seconds": stats.network_seconds,
            "network_device": stats.network_device,
            "refinement": if model.solve_albedos {
                let r = &model.refinement;
                serde_json::json!({
                    "lobe_search": r.search_lobe,
                    "polish_lm_iterations": r.polish_iterations,
                    "polish_mean_iterations": stats.polish_iterations,
                    "subset": format!("the {} brightest grey observations and one in {} of the rest", r.keep_brightest, r.stride),
                    "pixels": stats.refinement.pixels,
                    "lambertian_restart_checked": stats.refinement.restart_checks,
                    "lambertian_restarts": stats.refinement.lambertian_start,
                    "cpu_seconds": {
                        "gather": stats.refinement.gather_seconds,
                        "lambertian_restart_check": stats.refinement.init_seconds,
                        "lobe_search": stats.refinement.search_seconds,
                        "polish": stats.refinement.lm_seconds,
                        "albedo_solve": stats.refinement.colour_seconds,
                    },
                })
            } else {
                serde_json::Value::Null
            },
            "lobe_and_normal": if !model.solve_albedos
                || (!model.refinement.search_lobe && model.refinement.polish_iterations == 0)
            {
                "the network's"
            } else if model.refinement.polish_iterations == 0 {
                "the network's normal and F0; the lobe's size, aspect and angle searched for the measurements"
            } else {
                "the network's, refined for the measurements (lobe search, then LM)"
            },
            "albedos": if model.solve_albedos {
                "solved from the measurements given the lobe and normal"
            } else {
                "the network's"
            },
            "albedo_seconds": stats.albedo_seconds,
        }),
        seconds,
    }
}
