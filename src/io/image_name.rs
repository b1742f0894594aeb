//! Channel names of the scanner layout (docs/formats.md#scanner-layout), parsed into what they mean:
//! `pan_cv01_il009_rot000`, `poly_cv01_il026_rot000_R`,
//! `lls_cv01_lls01_la22.00_rot045`. The dot in `la22.00` is part of the angle, not
//! an OpenEXR layer separator, so whole names are parsed.

use std::fmt;

/// The kind of image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ImageKind {
    /// Grey image under a point LED.
    Pan,
    /// One colour channel of an image under a filtered LED.
    Poly,
    /// Grey image under the linear light source.
    Lls,
}

/// A colour channel of a poly image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Colour {
    /// Red.
    R,
    /// Green.
    G,
    /// Blue.
    B,
}

impl Colour {
    /// 0, 1, 2 for R, G, B.
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Self::R => 0,
            Self::G => 1,
            Self::B => 2,
        }
    }

    /// The letter.
    #[must_use]
    pub fn letter(self) -> &'static str {
        ["R", "G", "B"][self.index()]
    }
}

/// The light of an image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// LED number (1-based, as in the calibration's `ilNN`).
    Led(u16),
    /// Linear light source: position index and angle in degrees.
    Lls {
        /// Index (1-based).
        index: u16,
        /// Angle in degrees.
        angle_deg: f32,
    },
}

/// What one channel of a measurement EXR shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageName {
    /// Pan, poly or LLS.
    pub kind: ImageKind,
    /// Camera number (1-based, `cvNN`).
    pub camera: u16,
    /// The light.
    pub light: Light,
    /// Turntable rotation in degrees.
    pub rotation_deg: u16,
    /// Colour channel, poly images only.
    pub colour: Option<Colour>,
}

/// The expected form, for error messages.
pub const EXPECTED_FORM: &str =
    "pan_cvNN_ilNNN_rotNNN, poly_cvNN_ilNNN_rotNNN_{R,G,B} or lls_cvNN_llsNN_laA.AA_rotNNN";

fn number(s: &str, prefix: &str) -> Option<u16> {
    let digits = s.strip_prefix(prefix)?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

impl ImageName {
    /// Parses a channel name; `None` if it does not follow the layout.
    ///
    /// ```
    /// use svbrdf_inspector::io::image_name::{ImageKind, ImageName, Light};
    /// let n = ImageName::parse("lls_cv01_lls01_la22.00_rot045").unwrap();
    /// assert_eq!((n.kind, n.camera, n.rotation_deg), (ImageKind::Lls, 1, 45));
    /// assert_eq!(n.light, Light::Lls { index: 1, angle_deg: 22.0 });
    /// assert!(ImageName::parse("left.R").is_none());
    /// ```
    #[must_use]
    pub fn parse(name: &str) -> Option<Self> {
        let parts: Vec<&str> = name.split('_').collect();
        match parts.as_slice() {
            ["pan", cv, il, rot] => Some(Self {
                kind: ImageKind::Pan,
                camera: number(cv, "cv")?,
                light: Light::Led(number(il, "il")?),
                rotation_deg: number(rot, "rot")?,
                colour: None,
            }),
            ["poly", cv, il, rot, c] => Some(Self {
                kind: ImageKind::Poly,
                camera: number(cv, "cv")?,
                light: Light::Led(number(il, "il")?),
                rotation_deg: number(rot, "rot")?,
                colour: Some(match *c {
                    "R" => Colour::R,
                    "G" => Colour::G,
                    "B" => Colour::B,
                    _ => return None,
                }),
            }),
            ["lls", cv, lls, la, rot] => {
                let angle: f32 = la.strip_prefix("la")?.parse().ok()?;
                if !angle.is_finite() {
                    return None;
                }
                Some(Self {
                    kind: ImageKind::Lls,
                    camera: number(cv, "cv")?,
                    light: Light::Lls {
                        index: number(lls, "lls")?,
                        angle_deg: angle,
                    },
                    rotation_deg: number(rot, "rot")?,
                    colour: None,
                })
            }
            _ => None,
        }
    }

    /// The same image without its colour (the key shared by R, G and B).
    #[must_use]
    pub fn without_colour(self) -> Self {
        Self {
            colour: None,
            ..self
        }
    }

    /// The LED number, for point-lit images.
    #[must_use]
    pub fn led(&self) -> Option<u16> {
        match self.light {
            Light::Led(n) => Some(n),
            Light::Lls { .. } => None,
        }
    }
}

impl fmt::Display for ImageName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.kind, self.light) {
            (ImageKind::Pan, Light::Led(il)) => write!(
                f,
                "pan_cv{:02}_il{il:03}_rot{:03}",
                self.camera, self.rotation_deg
            ),
            (ImageKind::Poly, Light::Led(il)) => {
                write!(
                    f,
                    "poly_cv{:02}_il{il:03}_rot{:03}",
                    self.camera, self.rotation_deg
                )?;
                if let Some(c) = self.colour {
                    write!(f, "_{}", c.letter())?;
                }
                Ok(())
            }
            (_, Light::Lls { index, angle_deg }) => {
                write!(
                    f,
                    "lls_cv{:02}_lls{index:02}_la{angle_deg:.2}_rot{:03}",
                    self.camera, self.rotation_deg
                )
            }
            (_, Light::Led(il)) => write!(
                f,
                "lls_cv{:02}_il{il:03}_rot{:03}",
                self.camera, self.rotation_deg
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_prints_all_three_kinds() {
        for name in [
            "pan_cv01_il009_rot000",
            "poly_cv04_il026_rot135_B",
            "lls_cv02_lls01_la22.00_rot045",
            "lls_cv01_lls01_la-2.00_rot000",
        ] {
            let p = ImageName::parse(name).unwrap_or_else(|| panic!("{name}"));
            assert_eq!(p.to_string(), name);
        }
        let p = ImageName::parse("poly_cv04_il026_rot135_B").unwrap();
        assert_eq!(
            (p.kind, p.camera, p.led(), p.rotation_deg, p.colour),
            (ImageKind::Poly, 4, Some(26), 135, Some(Colour::B))
        );
        let l = ImageName::parse("lls_cv02_lls01_la22.00_rot045").unwrap();
        assert_eq!(
            l.light,
            Light::Lls {
                index: 1,
                angle_deg: 22.0
            }
        );
    }

    #[test]
    fn rejects_malformed_names() {
        for bad in [
            "R",
            "pan_cv01_il009",
            "pan_cv01_ilx09_rot000",
            "poly_cv01_il026_rot000_A",
            "pan_cv01_il009_rot000_R",
            "lls_cv01_lls01_laNaN_rot000",
            "pan_cv_il009_rot000",
        ] {
            assert!(ImageName::parse(bad).is_none(), "{bad}");
        }
    }
}
