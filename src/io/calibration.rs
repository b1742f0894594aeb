//! The scanner calibration `matXXXX_calibration.mat` (docs/formats.md#scanner-layout): LED and camera
//! positions per turntable rotation, the linear light source's corners, and the
//! poly-to-pan mapping. Everything downstream reads geometry from here, never from
//! the simulator's constants.

use super::error::{FormatError, Result};
use super::matv5::{self, MatValue};
use crate::model::Vec3;
use std::collections::BTreeMap;
use std::path::Path;

/// The most a calibration's compressed variables may inflate to.
const CALIBRATION_INFLATE_LIMIT: usize = 16 << 20;

/// The positions of one turntable rotation, in mm in the sample's world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RotationGeometry {
    /// Rotation in degrees (0, 45, 90, 135, 180).
    pub degrees: u16,
    /// LED positions by LED number (`ilNN`).
    pub leds_mm: BTreeMap<u16, Vec3>,
    /// Camera positions by camera number (`cvNN`).
    pub cameras_mm: BTreeMap<u16, Vec3>,
    /// Corners of the linear light source quad, one quad per LLS angle.
    pub lls_corners_mm: Vec<[Vec3; 4]>,
}

/// A whole calibration file.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// One entry per rotation struct, sorted by degrees.
    pub rotations: Vec<RotationGeometry>,
    /// LLS angles in degrees.
    pub lls_angles_deg: Vec<f32>,
    /// For each colour image (in poly channel order), the 1-based index of the pan
    /// channel (in pan channel order) it belongs to.
    pub poly2pan_indices: Vec<usize>,
    /// RGB-to-grey weights of each colour image.
    pub poly2pan_weights: Vec<[f32; 3]>,
}

fn vec3_of(path: &Path, owner: &str, name: &str, v: &MatValue) -> Result<Vec3> {
    match v.numeric() {
        Some((_, d)) if d.len() == 3 => Ok(Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32)),
        _ => Err(FormatError::invalid(
            path,
            format!("{owner}.{name}: expected a 3-vector in mm"),
        )),
    }
}

fn parse_number(s: &str, prefix: &str) -> Option<u16> {
    let d = s.strip_prefix(prefix)?;
    (!d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
        .then(|| d.parse().ok())
        .flatten()
}

impl Calibration {
    /// The geometry of a rotation.
    #[must_use]
    pub fn rotation(&self, degrees: u16) -> Option<&RotationGeometry> {
        self.rotations.iter().find(|r| r.degrees == degrees)
    }

    /// Reads a calibration file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = super::bounded::read_bytes(path, super::bounded::JSON_LIMIT)?;
        // Five rotations of a few dozen 3-vectors and 14 quads: far below 16 MB.
        let vars = matv5::parse_bounded(&bytes, CALIBRATION_INFLATE_LIMIT)
            .map_err(|e| FormatError::invalid(path, e.to_string()))?;
        Self::from_vars(path, &vars)
    }

    fn from_vars(path: &Path, vars: &[(String, MatValue)]) -> Result<Self> {
        let mut rotations = Vec::new();
        for (name, value) in vars {
            let Some(degrees) = parse_number(name, "rot") else {
                continue;
            };
            let MatValue::Struct(fields) = value else {
                return Err(FormatError::invalid(
                    path,
                    format!("{name}: expected a struct of positions"),
                ));
            };
            let mut rot = RotationGeometry {
                degrees,
                leds_mm: BTreeMap::new(),
                cameras_mm: BTreeMap::new(),
                lls_corners_mm: Vec::new(),
            };
            for (field, v) in fields {
                if let Some(il) = parse_number(field, "il") {
                    rot.leds_mm.insert(il, vec3_of(path, name, field, v)?);
                } else if let Some(cv) = parse_number(field, "cv") {
                    rot.cameras_mm.insert(cv, vec3_of(path, name, field, v)?);
                } else if field == "llsCorners" {
                    let Some((dims, d)) = v.numeric() else {
                        return Err(FormatError::invalid(
                            path,
                            format!("{name}.llsCorners: expected a 3 x 4 x N array"),
                        ));
                    };
                    if dims.len() < 2 || dims[0] != 3 || dims[1] != 4 || d.len() % 12 != 0 {
                        return Err(FormatError::invalid(
                            path,
                            format!("{name}.llsCorners: dimensions {dims:?}, expected 3 x 4 x N"),
                        ));
                    }
                    // Column-major: element (i, j, k) at i + 3 (j + 4 k).
                    for k in 0..d.len() / 12 {
                        let corner = |j: usize| {
                            let at = |i: usize| d[i + 3 * (j + 4 * k)] as f32;
                            Vec3::new(at(0), at(1), at(2))
                        };
                        rot.lls_corners_mm
                            .push([corner(0), corner(1), corner(2), corner(3)]);
                    }
                }
            }
            rotations.push(rot);
        }
        if rotations.is_empty() {
            return Err(FormatError::invalid(
                path,
                "no rotation structs (rot000, rot045, ...) found",
            ));
        }
        rotations.sort_by_key(|r| r.degrees);
        let get = |n: &str| vars.iter().find(|(k, _)| k == n).map(|(_, v)| v);
        let lls_angles_deg = match get("llsAnglesDegrees").and_then(MatValue::numeric) {
            Some((_, d)) => d.iter().map(|&x| x as f32).collect(),
            None => Vec::new(),
        };
        let poly2pan_indices: Vec<usize> = match get("poly2panIndices").and_then(MatValue::numeric)
        {
            Some((_, d)) => d
                .iter()
                .map(|&x| {
                    if x >= 1.0 && x.fract() == 0.0 {
                        Ok(x as usize)
                    } else {
                        Err(FormatError::invalid(
                            path,
                            format!("poly2panIndices holds {x}, expected 1-based indices"),
                        ))
                    }
                })
                .collect::<Result<_>>()?,
            None => Vec::new(),
        };
        let poly2pan_weights = match get("poly2panWeights").and_then(MatValue::numeric) {
            Some((dims, d)) => {
                let n = poly2pan_indices.len();
                if dims.len() != 2
                    || d.len() != n * 3
                    || !(dims[0] == n && dims[1] == 3 || dims[0] == 3 && dims[1] == n)
                {
                    return Err(FormatError::invalid(
                        path,
                        format!("poly2panWeights has dimensions {dims:?}, expected {n} x 3"),
                    ));
                }
                (0..n)
                    .map(|k| {
                        let at = |c: usize| if dims[0] == n { d[k + n * c] } else { d[c + 3 * k] } as f32;
                        [at(0), at(1), at(2)]
                    })
                    .collect()
            }
            None if poly2pan_indices.is_empty() => Vec::new(),
            None => {
                return Err(FormatError::invalid(
                    path,
                    "poly2panIndices given without poly2panWeights",
                ));
            }
        };
        Ok(Self {
            rotations,
            lls_angles_deg,
            poly2pan_indices,
            poly2pan_weights,
        })
    }

    /// The variables of the file, as written.
    #[must_use]
    pub fn to_vars(&self) -> Vec<(String, MatValue)> {
        let v3 = |p: Vec3| MatValue::row(vec![f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
        let mut vars = Vec::new();
        for r in &self.rotations {
            let mut fields: Vec<(String, MatValue)> = Vec::new();
            for (il, p) in &r.leds_mm {
                fields.push((format!("il{il:02}"), v3(*p)));
            }
            for (cv, p) in &r.cameras_mm {
                fields.push((format!("cv{cv:02}"), v3(*p)));
            }
            let mut d = Vec::with_capacity(12 * r.lls_corners_mm.len());
            for quad in &r.lls_corners_mm {
                for c in quad {
                    d.extend([f64::from(c.x), f64::from(c.y), f64::from(c.z)]);
                }
            }
            fields.push((
                "llsCorners".into(),
                MatValue::Numeric {
                    dims: vec![3, 4, r.lls_corners_mm.len()],
                    data: d,
                },
            ));
            vars.push((format!("rot{:03}", r.degrees), MatValue::Struct(fields)));
        }
        vars.push((
            "llsAnglesDegrees".into(),
            MatValue::row(self.lls_angles_deg.iter().map(|&a| f64::from(a)).collect()),
        ));
        vars.push((
            "poly2panIndices".into(),
            MatValue::row(self.poly2pan_indices.iter().map(|&i| i as f64).collect()),
        ));
        let n = self.poly2pan_weights.len();
        let mut w = vec![0.0; n * 3];
        for (k, row) in self.poly2pan_weights.iter().enumerate() {
            for c in 0..3 {
                w[k + n * c] = f64::from(row[c]);
            }
        }
        vars.push((
            "poly2panWeights".into(),
            MatValue::Numeric {
                dims: vec![n, 3],
                data: w,
            },
        ));
        vars
    }

    /// Every image of `names` has its rotation, camera and light (LED or LLS
    /// position) in this calibration (read from `cal_path`).
    pub fn check_geometry(
        &self,
        cal_path: &Path,
        names: &[crate::io::image_name::ImageName],
    ) -> Result<()> {
        let cal = self;
        for n in names {
            let missing = |what: String| FormatError::MissingGeometry {
                path: cal_path.into(),
                name: what,
                image: n.to_string(),
            };
            let rot = cal
                .rotation(n.rotation_deg)
                .ok_or_else(|| missing(format!("rotation rot{:03}", n.rotation_deg)))?;
            if !rot.cameras_mm.contains_key(&n.camera) {
                return Err(missing(format!(
                    "camera cv{:02} in rot{:03}",
                    n.camera, n.rotation_deg
                )));
            }
            match n.light {
                crate::io::image_name::Light::Led(il) => {
                    if !rot.leds_mm.contains_key(&il) {
                        return Err(missing(format!(
                            "LED il{il:02} in rot{:03}",
                            n.rotation_deg
                        )));
                    }
                }
                crate::io::image_name::Light::Lls { index, .. } => {
                    if index == 0 || index as usize > rot.lls_corners_mm.len() {
                        return Err(missing(format!(
                            "LLS position {index} in rot{:03}.llsCorners",
                            n.rotation_deg
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// An LLS channel's angle (`la22.00`) must be the calibration's
    /// `llsAnglesDegrees` at its position (`lls01` the first): a file whose names
    /// disagree with its calibration would be rendered under another bar.
    pub fn check_lls_angles(
        &self,
        lls_path: &Path,
        names: &[crate::io::image_name::ImageName],
    ) -> Result<()> {
        if self.lls_angles_deg.is_empty() {
            return Ok(());
        }
        for n in names {
            if let crate::io::image_name::Light::Lls { index, angle_deg } = n.light {
                let want = self.lls_angles_deg.get(index as usize - 1).copied();
                if want.is_none_or(|a| (a - angle_deg).abs() > 0.006) {
                    return Err(FormatError::invalid(
                        lls_path,
                        format!(
                            "channel {n} says angle {angle_deg:.2} deg for LLS position {index}, \
                         the calibration's llsAnglesDegrees {}",
                            want.map_or("has no such position".to_string(), |a| format!(
                                "says {a:.2}"
                            ))
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Writes the calibration atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        super::atomic::write_bytes_atomically(path, &matv5::write(&self.to_vars()))
    }
}
