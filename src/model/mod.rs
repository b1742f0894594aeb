//! The reflectance model (docs/model.md): vectors, frames, the Ward BRDF, the
//! measurement model, how a pixel is lit (a measured observation or a free
//! light), parameter maps and heightmap visibility. Knows nothing of
//! files, egui or wgpu.

pub mod bar;
pub mod fit_role;
pub mod frame;
pub mod lighting;
pub mod maps;
pub mod measurement;
pub mod microfacet;
pub mod pbr;
pub mod simd;
pub mod vec3;
pub mod visibility;
pub mod ward;

pub use bar::BarLight;
pub use fit_role::{FitRole, fit_label};
pub use frame::LocalFrame;
pub use lighting::{FreeLight, Lighting, Observation};
pub use maps::SvbrdfMaps;
pub use measurement::Surface;
pub use vec3::Vec3;
pub use ward::WardParams;
