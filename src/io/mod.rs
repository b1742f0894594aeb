//! File formats (docs/formats.md). Every EXR goes through [`exr_io`]; every output
//! follows the rules of [`output`] (docs/outputs.md) and is written atomically. Knows the model's types, nothing of egui or wgpu.

pub mod atomic;
pub mod axf;
pub mod bounded;
pub mod calibration;
pub mod clipped;
pub mod directional;
pub mod error;
pub mod exr_io;
pub mod fits;
pub mod image_name;
pub mod images;
pub mod maps_folder;
pub mod markers;
pub mod material_info;
pub mod matv5;
pub mod normal_map;
pub mod observations;
pub mod output;
pub mod physical;
pub mod shard;
pub mod stamp;
pub mod ubofab;
pub mod ui_thread;

pub use error::FormatError;
