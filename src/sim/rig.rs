//! The virtual scanner's rig: a plausible TAC7-like geometry. It is written into
//! every simulated material's calibration file, and everything downstream reads it
//! from there, never from these constants.
//!
//! In the sample frame (mm; x right, y up, z towards the top camera; sample centre
//! at the origin), at turntable rotation 0:
//! - 4 cameras on an arc in front of the sample (towards -y) at 640 mm, zenith
//!   angles 0, 22.5, 45 and 67.5 degrees (`cv01` is the top camera);
//! - 24 white LEDs `il01`..`il24` on three rings of 8 at 500 mm (zenith 20, 45 and
//!   70 degrees; the middle ring offset by 22.5 degrees in azimuth);
//! - 5 colour-filtered LEDs `il26`, `il27`, `il28`, `il31`, `il32` at 500 mm;
//! - a linear light source: a 300 x 10 mm bar parallel to x on an arc of 450 mm,
//!   at 14 angles from -2 to 76 degrees (step 6) from the zenith towards +y.
//!
//! Turntable rotation by theta is expressed, as in the scanner's files, by rotating
//! every position by -theta about z. Pan images use the white LEDs at rotations 0,
//! 90 and 180 and the filtered LEDs at all five; poly images the filtered LEDs at
//! all five; LLS images all 14 angles at all five.

use crate::io::calibration::{Calibration, RotationGeometry};
use crate::io::image_name::{Colour, ImageKind, ImageName, Light};
use crate::model::Vec3;
use std::collections::BTreeMap;

/// Physical edge of a simulated sample in mm (the scanner's 3.5 cm field).
pub const SAMPLE_MM: f32 = 35.0;

/// Turntable rotations in degrees.
pub const ROTATIONS: [u16; 5] = [0, 45, 90, 135, 180];
/// Rotations at which white LEDs are recorded.
pub const WHITE_ROTATIONS: [u16; 3] = [0, 90, 180];
/// The colour-filtered LEDs.
pub const FILTERED_LEDS: [u16; 5] = [26, 27, 28, 31, 32];
/// The LLS angles in degrees.
pub const LLS_ANGLES_DEG: [f32; 14] = [
    -2.0, 4.0, 10.0, 16.0, 22.0, 28.0, 34.0, 40.0, 46.0, 52.0, 58.0, 64.0, 70.0, 76.0,
];
/// RGB-to-grey weights of each filtered LED (what the grey camera sees of the
/// colour channels through that filter).
pub const FILTER_WEIGHTS: [[f32; 3]; 5] = [
    [0.70, 0.25, 0.05],
    [0.15, 0.75, 0.10],
    [0.05, 0.25, 0.70],
    [0.45, 0.50, 0.05],
    [0.05, 0.45, 0.50],
];

const CAMERA_DISTANCE_MM: f32 = 640.0;
const LED_DISTANCE_MM: f32 = 500.0;
const LLS_RADIUS_MM: f32 = 450.0;
const LLS_HALF_LENGTH_MM: f32 = 150.0;
const LLS_HALF_WIDTH_MM: f32 = 5.0;

fn spherical(r: f32, zenith_deg: f32, azimuth_deg: f32) -> Vec3 {
    let (t, p) = (zenith_deg.to_radians(), azimuth_deg.to_radians());
    Vec3::new(r * t.sin() * p.cos(), r * t.sin() * p.sin(), r * t.cos())
}

fn rotate_z(p: Vec3, deg: f32) -> Vec3 {
    let (s, c) = deg.to_radians().sin_cos();
    Vec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z)
}

/// Camera positions at rotation 0.
#[must_use]
pub fn cameras() -> Vec<(u16, Vec3)> {
    [0.0, 22.5, 45.0, 67.5]
        .iter()
        .enumerate()
        .map(|(i, &z)| (i as u16 + 1, spherical(CAMERA_DISTANCE_MM, z, -90.0)))
        .collect()
}

/// LED positions at rotation 0.
#[must_use]
pub fn leds() -> Vec<(u16, Vec3)> {
    let mut out = Vec::new();
    for ring in 0..3u16 {
        let zenith = [20.0, 45.0, 70.0][ring as usize];
        let offset = if ring == 1 { 22.5 } else { 0.0 };
        for k in 0..8u16 {
            out.push((
                ring * 8 + k + 1,
                spherical(LED_DISTANCE_MM, zenith, offset + 45.0 * f32::from(k) + 10.0),
            ));
        }
    }
    let filtered = [
        (30.0, 60.0),
        (30.0, 240.0),
        (55.0, 150.0),
        (55.0, 330.0),
        (10.0, 90.0),
    ];
    for (il, (z, a)) in FILTERED_LEDS.iter().zip(filtered) {
        out.push((*il, spherical(LED_DISTANCE_MM, z, a)));
    }
    out
}

/// LLS quad corners at rotation 0 for an angle.
#[must_use]
pub fn lls_quad(angle_deg: f32) -> [Vec3; 4] {
    let a = angle_deg.to_radians();
    let centre = Vec3::new(0.0, LLS_RADIUS_MM * a.sin(), LLS_RADIUS_MM * a.cos());
    let across = Vec3::new(0.0, a.cos(), -a.sin()) * LLS_HALF_WIDTH_MM;
    let along = Vec3::new(LLS_HALF_LENGTH_MM, 0.0, 0.0);
    [
        centre - along - across,
        centre + along - across,
        centre + along + across,
        centre - along + across,
    ]
}

/// The rig as a calibration (positions per rotation, poly-to-pan mapping).
#[must_use]
pub fn calibration() -> Calibration {
    let rotations = ROTATIONS
        .iter()
        .map(|&deg| {
            let r = -f32::from(deg);
            RotationGeometry {
                degrees: deg,
                leds_mm: leds()
                    .into_iter()
                    .map(|(k, p)| (k, rotate_z(p, r)))
                    .collect::<BTreeMap<_, _>>(),
                cameras_mm: cameras()
                    .into_iter()
                    .map(|(k, p)| (k, rotate_z(p, r)))
                    .collect(),
                lls_corners_mm: LLS_ANGLES_DEG
                    .iter()
                    .map(|&a| lls_quad(a).map(|p| rotate_z(p, r)))
                    .collect(),
            }
        })
        .collect();
    let pan = pan_images();
    let pan_sorted: Vec<String> = sorted_names(&pan);
    let poly = poly_images();
    let mut poly2pan_indices = Vec::new();
    let mut poly2pan_weights = Vec::new();
    for p in sorted(&poly) {
        let pan_name = ImageName {
            kind: ImageKind::Pan,
            colour: None,
            ..p
        }
        .to_string();
        let idx = pan_sorted.binary_search(&pan_name).map_or(0, |i| i + 1);
        poly2pan_indices.push(idx);
        let led = p.led().unwrap_or(0);
        let f = FILTERED_LEDS.iter().position(|&l| l == led).unwrap_or(0);
        poly2pan_weights.push(FILTER_WEIGHTS[f]);
    }
    Calibration {
        rotations,
        lls_angles_deg: LLS_ANGLES_DEG.to_vec(),
        poly2pan_indices,
        poly2pan_weights,
    }
}

fn sorted(names: &[ImageName]) -> Vec<ImageName> {
    let mut v = names.to_vec();
    v.sort_by_key(ToString::to_string);
    v
}

fn sorted_names(names: &[ImageName]) -> Vec<String> {
    let mut v: Vec<String> = names.iter().map(ToString::to_string).collect();
    v.sort();
    v
}

/// The 388 pan images.
#[must_use]
pub fn pan_images() -> Vec<ImageName> {
    let mut out = Vec::new();
    for cam in 1..=4 {
        for &rot in &WHITE_ROTATIONS {
            for il in 1..=24 {
                out.push(ImageName {
                    kind: ImageKind::Pan,
                    camera: cam,
                    light: Light::Led(il),
                    rotation_deg: rot,
                    colour: None,
                });
            }
        }
        for &rot in &ROTATIONS {
            for &il in &FILTERED_LEDS {
                out.push(ImageName {
                    kind: ImageKind::Pan,
                    camera: cam,
                    light: Light::Led(il),
                    rotation_deg: rot,
                    colour: None,
                });
            }
        }
    }
    out
}

/// The 100 colour images (without colour).
#[must_use]
pub fn poly_images() -> Vec<ImageName> {
    let mut out = Vec::new();
    for cam in 1..=4 {
        for &rot in &ROTATIONS {
            for &il in &FILTERED_LEDS {
                out.push(ImageName {
                    kind: ImageKind::Poly,
                    camera: cam,
                    light: Light::Led(il),
                    rotation_deg: rot,
                    colour: None,
                });
            }
        }
    }
    out
}

/// The 300 poly channels.
#[must_use]
pub fn poly_channels() -> Vec<ImageName> {
    poly_images()
        .into_iter()
        .flat_map(|p| {
            [Colour::R, Colour::G, Colour::B].map(|c| ImageName {
                colour: Some(c),
                ..p
            })
        })
        .collect()
}

/// The 280 LLS images.
#[must_use]
pub fn lls_images() -> Vec<ImageName> {
    let mut out = Vec::new();
    for cam in 1..=4 {
        for &rot in &ROTATIONS {
            for (k, &a) in LLS_ANGLES_DEG.iter().enumerate() {
                out.push(ImageName {
                    kind: ImageKind::Lls,
                    camera: cam,
                    light: Light::Lls {
                        index: k as u16 + 1,
                        angle_deg: a,
                    },
                    rotation_deg: rot,
                    colour: None,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_match_the_published_layout() {
        assert_eq!(pan_images().len(), 388);
        assert_eq!(poly_images().len(), 100);
        assert_eq!(poly_channels().len(), 300);
        assert_eq!(lls_images().len(), 280);
        let cal = calibration();
        assert_eq!(cal.rotations.len(), 5);
        assert_eq!(cal.rotations[0].leds_mm.len(), 29);
        assert_eq!(cal.rotations[0].cameras_mm.len(), 4);
        assert_eq!(cal.rotations[0].lls_corners_mm.len(), 14);
        assert_eq!(cal.poly2pan_indices.len(), 100);
        assert!(cal.poly2pan_indices.iter().all(|&i| (1..=388).contains(&i)));
        // The top camera looks straight down on the sample.
        let top = cal.rotations[0].cameras_mm[&1];
        assert!(top.x.abs() < 1e-3 && top.y.abs() < 1e-3 && top.z > 600.0);
        // Rotation 90 turns the rig by -90 degrees about z.
        let a = cal.rotations[0].leds_mm[&1];
        let b = cal.rotations[2].leds_mm[&1];
        assert!((b.x - a.y).abs() < 1e-2 && (b.y + a.x).abs() < 1e-2);
    }
}
