//! The learned fit (SPEC 8, after Merzbach et al. 2019): a network that predicts
//! the 13 parameter maps from a material's observations in seconds.
//!
//! - [`tokens`]: each valid observation of a pixel as one token (value, light
//!   and view direction), so one model serves any rig and observation count.
//! - [`net`]: the burn network (set encoder, patch CNN or pixel MLP, range-safe
//!   heads) and its losses (parameters; rendering through SPEC 3.4's model).
//! - [`train`]: the `train` command's loop, checkpoints and exact resume.
//! - [`infer`]: whole materials, fused CPU encoder, CNN tiles without seams.
//! - [`file`]: the versioned model file.

pub mod file;
pub mod infer;
pub mod net;
pub mod tokens;
pub mod train;

pub use infer::{LearnedModel, LearnedStats, fit_learned};
pub use net::Variant;
