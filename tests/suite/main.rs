//! The integration tests, in one test binary: each linked test binary carries the
//! whole of egui, wgpu and burn, so one binary instead of ten keeps CI's build
//! small and fast. `tests/openexr_images.rs` stays apart because it installs a
//! counting global allocator to measure peak memory, which other tests running
//! in the same process would disturb.
//!
//! Run one group with a filter, e.g. `cargo test --test suite learned::`.

mod common;

mod architecture;
mod axf;
mod bad_input;
mod batch;
mod calibration_scipy;
mod cli_messages;
mod clipped;
mod data_safety;
mod export;
mod gpu_render;
mod hold_out;
mod learned;
mod learned_gpu;
mod lls;
mod perceptual;
mod ranking;
mod real_materials;
mod reference_fit;
mod regions;
mod rim;
mod scanner_layout;
mod shaders;
mod ui_app;
mod uncertainty;
