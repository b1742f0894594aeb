//! Fitting SVBRDF parameters to measurements: the per-pixel observation gatherer,
//! a small Levenberg-Marquardt solver, and the reference (classical) fit. Builds on
//! [`crate::model`] and [`crate::io`]; knows nothing of egui or wgpu.

pub mod accuracy;
pub mod holdout;
pub mod lm;
pub mod lobe;
pub mod observations;
pub mod reference;
pub mod run;
