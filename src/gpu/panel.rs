//! What one panel shows and its uniform block (`struct Panel` of
//! `shaders/panel.wgsl`): the sides, tone mapping, error measure, lighting and
//! view, laid out byte for byte as the shader reads them.

#[allow(clippy::wildcard_imports)]
use super::*;

/// What one side of a panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Show {
    /// The measured image of the observation.
    Measured,
    /// Fit A re-rendered.
    FitA,
    /// Fit B re-rendered.
    FitB,
    /// Heat map of fit A against the measurement.
    ErrorAMeasured,
    /// Heat map of fit B against the measurement.
    ErrorBMeasured,
    /// Heat map of fit A against fit B.
    ErrorAB,
}

impl Show {
    fn code(self) -> u32 {
        match self {
            Self::Measured => 0,
            Self::FitA => 1,
            Self::FitB => 2,
            Self::ErrorAMeasured => 3,
            Self::ErrorBMeasured => 4,
            Self::ErrorAB => 5,
        }
    }
}

/// How values become colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Tone {
    /// Exposure, then the sRGB curve.
    #[default]
    Srgb,
    /// Exposure, then the displayed brightness through a colour map.
    FalseColour,
    /// Linear values out (for a float target).
    Raw,
}

/// The error measure of heat maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ErrorMeasure {
    /// |a - b|
    #[default]
    Absolute,
    /// (a - b)^2
    Squared,
    /// |a - b| / max(|b|, 1e-3)
    Relative,
}

impl ErrorMeasure {
    /// The measure on the CPU (the shader's twin), for colour bars and probes.
    #[must_use]
    pub fn of(self, a: f32, b: f32) -> f32 {
        let d = (a - b).abs();
        match self {
            Self::Absolute => d,
            Self::Squared => d * d,
            Self::Relative => d / b.abs().max(1e-3),
        }
    }

    /// The heat map's title for sources `a` and `b`.
    #[must_use]
    pub fn title(self, a: &str, b: &str) -> String {
        match self {
            Self::Absolute => format!("|{a} − {b}|"),
            Self::Squared => format!("({a} − {b})²"),
            Self::Relative => format!("|{a} − {b}| / {b}"),
        }
    }

    /// The colour bar's top when this measure is chosen: the absolute
    /// default's 0.05 as the other measures read it (squared 0.0025, relative
    /// 20 %).
    #[must_use]
    pub fn default_scale(self) -> f32 {
        match self {
            Self::Absolute => 0.05,
            Self::Squared => 0.0025,
            Self::Relative => 0.2,
        }
    }

    /// A value of this measure as read out (squared errors are small: in
    /// scientific notation).
    #[must_use]
    pub fn readout(self, v: f32) -> String {
        match self {
            Self::Squared => format!("{v:.2e}"),
            _ => format!("{v:.4}"),
        }
    }
}

/// Everything that decides one panel's pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PanelSpec {
    /// Left of the wipe (or everywhere).
    pub left: Show,
    /// Right of the wipe.
    pub right: Show,
    /// Wipe position across the panel in [0, 1], or `None`.
    pub wipe: Option<f32>,
    /// The light.
    pub lighting: Lighting,
    /// Under a free light: the measured observation MEAS shows, to compare
    /// like for like (docs/model.md#measurement-model): MEAS becomes the radiance its value stands
    /// for under its own LED ([`measured_radiance`]) and the fits' radiance
    /// is reduced to that observation's grey weights or colour channel.
    /// `None`: MEAS as its reflectance factor, the fits in RGB. Ignored under
    /// a measured observation.
    ///
    /// [`measured_radiance`]: crate::model::measurement::measured_radiance
    pub like_for_like: Option<Observation>,
    /// Under a measured observation of a colour image: show its three
    /// channels as colour (MEAS uploaded with
    /// [`super::Renderer::set_measured_rgb`], the fits in RGB) instead of the
    /// one channel the observation names.
    pub rgb: bool,
    /// Exposure in stops.
    pub exposure_stops: f32,
    /// Tone mapping.
    pub tone: Tone,
    /// Error measure of heat maps.
    pub error: ErrorMeasure,
    /// The error at the top of the colour bar.
    pub error_scale: f32,
    /// The image region shown: uv of the panel's top-left corner and the uv
    /// extent across the panel.
    pub view: [f32; 4],
}

/// `Panel.weights.w` for RGB values (a colour image's three channels, or a
/// free light without a like-for-like observation).
const RGB_CHANNELS: f32 = -2.0;

/// `Panel.weights` of an observation: its grey weights, and its colour channel
/// (or -1 for grey).
fn observation_weights(o: &Observation) -> [f32; 4] {
    [
        o.weights[0],
        o.weights[1],
        o.weights[2],
        o.colour.map_or(-1.0, |c| c as f32),
    ]
}

/// The uniform block of `shaders/panel.wgsl` (`struct Panel`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PanelUniform {
    view: [f32; 4],
    light: [f32; 4],
    camera: [f32; 4],
    weights: [f32; 4],
    tone: [f32; 4],
    meas: [f32; 4],
    pub(super) modes: [u32; 4],
    size: [u32; 4],
    bar: [[f32; 4]; 4],
}

impl PanelSpec {
    /// The uniform block for an image of `width` x `height` drawn into a target
    /// that does (`srgb_target`) or does not encode sRGB itself.
    #[must_use]
    pub fn uniform(&self, width: usize, height: usize, srgb_target: bool) -> PanelUniform {
        let (light, camera, weights) = match self.lighting {
            Lighting::Observation(o) => (
                [
                    o.led_mm.x,
                    o.led_mm.y,
                    o.led_mm.z,
                    if o.is_bar() { 2.0 } else { 0.0 },
                ],
                [o.camera_mm.x, o.camera_mm.y, o.camera_mm.z, 0.0],
                if self.rgb {
                    [0.0, 0.0, 0.0, RGB_CHANNELS]
                } else {
                    observation_weights(&o)
                },
            ),
            Lighting::Free(f) => (
                [f.light_mm.x, f.light_mm.y, f.light_mm.z, 1.0],
                [
                    f.camera_mm.x,
                    f.camera_mm.y,
                    f.camera_mm.z,
                    f.reference_distance_mm,
                ],
                self.like_for_like
                    .map_or([0.0, 0.0, 0.0, RGB_CHANNELS], |o| observation_weights(&o)),
            ),
        };
        let meas = match (self.lighting, self.like_for_like) {
            (Lighting::Free(f), Some(o)) => {
                [o.led_mm.x, o.led_mm.y, o.led_mm.z, f.reference_distance_mm]
            }
            _ => [0.0; 4],
        };
        PanelUniform {
            view: self.view,
            light,
            camera,
            weights,
            tone: [
                self.exposure_stops.exp2(),
                self.error_scale,
                self.wipe.map_or(2.0, |w| w.clamp(0.0, 1.0)),
                if srgb_target { 1.0 } else { 0.0 },
            ],
            meas,
            modes: [
                self.left.code(),
                self.right.code(),
                match self.tone {
                    Tone::Srgb => 0,
                    Tone::FalseColour => 1,
                    Tone::Raw => 2,
                },
                match self.error {
                    ErrorMeasure::Absolute => 0,
                    ErrorMeasure::Squared => 1,
                    ErrorMeasure::Relative => 2,
                },
            ],
            size: [width as u32, height as u32, 0, 0],
            bar: match self.lighting {
                Lighting::Observation(Observation { bar: Some(b), .. }) => {
                    b.corners_mm().map(|c| [c.x, c.y, c.z, 0.0])
                }
                _ => [[0.0; 4]; 4],
            },
        }
    }
}

impl PanelUniform {
    pub(super) fn zeroed_default() -> Self {
        bytemuck::Zeroable::zeroed()
    }
}
