//! Cast shadows and masking from the heightmap: is the direction towards a light
//! (or camera) blocked by the surface itself? The simulator uses this to make
//! shadows and `-1` observations, and the fitters use the same test to weight
//! observations (docs/model.md#measurement-model's visibility), so both agree by construction.

use super::vec3::Vec3;

/// The largest value of a heightmap (what [`HeightField::with_max`] takes).
#[must_use]
pub fn max_height(height_mm: &[f32]) -> f32 {
    height_mm.iter().copied().fold(f32::NEG_INFINITY, f32::max)
}

/// A heightmap with its pixel pitch, ready for ray marching.
#[derive(Clone, Debug)]
pub struct HeightField<'a> {
    height_mm: &'a [f32],
    width: usize,
    rows: usize,
    pitch_x_mm: f32,
    pitch_y_mm: f32,
    max_height_mm: f32,
}

/// Heights below this many mm above the ray are not counted as blocking, so a
/// smooth surface does not shadow itself through discretisation.
const SELF_SHADOW_BIAS_MM: f32 = 1e-3;

impl<'a> HeightField<'a> {
    /// Wraps a row-major heightmap (`width` columns) with its pitch in mm.
    #[must_use]
    pub fn new(height_mm: &'a [f32], width: usize, pitch_x_mm: f32, pitch_y_mm: f32) -> Self {
        Self::with_max(
            height_mm,
            width,
            pitch_x_mm,
            pitch_y_mm,
            max_height(height_mm),
        )
    }

    /// As [`HeightField::new`] with the maximum height already known (from
    /// [`max_height`]), for callers that build one per pixel.
    #[must_use]
    pub fn with_max(
        height_mm: &'a [f32],
        width: usize,
        pitch_x_mm: f32,
        pitch_y_mm: f32,
        max_height_mm: f32,
    ) -> Self {
        Self {
            height_mm,
            width,
            rows: height_mm.len() / width.max(1),
            pitch_x_mm,
            pitch_y_mm,
            max_height_mm,
        }
    }

    /// The largest height of the field.
    #[must_use]
    pub fn max_height_mm(&self) -> f32 {
        self.max_height_mm
    }

    /// Bilinear height at fractional pixel coordinates (column, row), clamped.
    fn height_at(&self, col: f32, row: f32) -> f32 {
        let c = col.clamp(0.0, (self.width - 1) as f32);
        let r = row.clamp(0.0, (self.rows - 1) as f32);
        let (c0, r0) = (c.floor() as usize, r.floor() as usize);
        let (c1, r1) = ((c0 + 1).min(self.width - 1), (r0 + 1).min(self.rows - 1));
        let (fc, fr) = (c - c0 as f32, r - r0 as f32);
        let h = |cc: usize, rr: usize| self.height_mm[rr * self.width + cc];
        let top = h(c0, r0) * (1.0 - fc) + h(c1, r0) * fc;
        let bottom = h(c0, r1) * (1.0 - fc) + h(c1, r1) * fc;
        top * (1.0 - fr) + bottom * fr
    }

    /// True if the ray from pixel (`col`, `row`) along unit sample-frame direction
    /// `dir` leaves the height field without passing below the surface. Directions
    /// at or below the sample plane are not visible.
    #[must_use]
    pub fn visible(&self, col: usize, row: usize, dir: Vec3) -> bool {
        if dir.z <= 0.0 {
            return false;
        }
        let horizontal = (dir.x * dir.x + dir.y * dir.y).sqrt();
        if horizontal < 1e-6 {
            return true;
        }
        let z0 = self.height_mm[row * self.width + col] + SELF_SHADOW_BIAS_MM;
        let rise_per_mm = dir.z / horizontal;
        let room = self.max_height_mm - z0;
        if room <= 0.0 {
            return true;
        }
        // March in steps of half the smaller pitch along the horizontal direction.
        let step_mm = 0.5 * self.pitch_x_mm.min(self.pitch_y_mm);
        let (dc, dr) = (
            dir.x / horizontal * step_mm / self.pitch_x_mm,
            -dir.y / horizontal * step_mm / self.pitch_y_mm,
        );
        let max_steps = ((room / rise_per_mm) / step_mm).ceil() as usize + 1;
        let (mut c, mut r) = (col as f32, row as f32);
        for k in 1..=max_steps {
            c += dc;
            r += dr;
            if c < 0.0 || r < 0.0 || c > (self.width - 1) as f32 || r > (self.rows - 1) as f32 {
                return true;
            }
            let z_ray = z0 + rise_per_mm * step_mm * k as f32;
            if self.height_at(c, r) > z_ray {
                return false;
            }
        }
        true
    }
}

/// A sample's relief as both fits see it: heights in mm (row-major, the z of
/// the position map), the pixel pitch and the highest point; the geometric
/// normal and tangent, the slopes and the shadow field come from here, so the
/// reference fit's observations and the network's tokens share them.
#[derive(Clone, Debug, PartialEq)]
pub struct Relief {
    /// Heights in mm, row-major.
    pub height_mm: Vec<f32>,
    /// Pixels per row.
    pub width: usize,
    /// Pixel pitch in mm (x, y).
    pub pitch_mm: (f32, f32),
    /// The highest point (where a shadow ray can stop marching).
    pub max_height_mm: f32,
}

impl Relief {
    /// The relief of `height_mm` (`width` pixels per row) at `pitch_mm`.
    #[must_use]
    pub fn new(height_mm: Vec<f32>, width: usize, pitch_mm: (f32, f32)) -> Self {
        let max_height_mm = max_height(&height_mm);
        Self {
            height_mm,
            width,
            pitch_mm,
            max_height_mm,
        }
    }

    /// A flat relief of `width` x `rows` pixels, one mm apart.
    #[must_use]
    pub fn flat(width: usize, rows: usize) -> Self {
        Self::new(vec![0.0; width * rows], width, (1.0, 1.0))
    }

    /// The shadow field.
    #[must_use]
    pub fn field(&self) -> HeightField<'_> {
        HeightField::with_max(
            &self.height_mm,
            self.width,
            self.pitch_mm.0,
            self.pitch_mm.1,
            self.max_height_mm,
        )
    }

    /// The geometric normal of pixel (`col`, `row`).
    #[must_use]
    pub fn normal(&self, col: usize, row: usize) -> Vec3 {
        super::frame::geometric_normal(
            &self.height_mm,
            self.width,
            col,
            row,
            self.pitch_mm.0,
            self.pitch_mm.1,
        )
    }

    /// The geometric tangent of pixel (`col`, `row`).
    #[must_use]
    pub fn tangent(&self, col: usize, row: usize) -> Vec3 {
        super::frame::geometric_tangent(&self.height_mm, self.width, col, row, self.pitch_mm.0)
    }

    /// The height slopes (dH/dx, dH/dy) of pixel (`col`, `row`), unitless.
    #[must_use]
    pub fn slopes(&self, col: usize, row: usize) -> [f32; 2] {
        let (hx, hy) = super::frame::height_gradient(
            &self.height_mm,
            self.width,
            col,
            row,
            self.pitch_mm.0,
            self.pitch_mm.1,
        );
        [hx, hy]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_surface_sees_everything_above_the_horizon() {
        let h = vec![0.0; 16 * 16];
        let f = HeightField::new(&h, 16, 0.1, 0.1);
        assert!(f.visible(3, 3, Vec3::new(0.9, 0.1, 0.05).normalize()));
        assert!(!f.visible(3, 3, Vec3::new(0.9, 0.1, -0.05).normalize()));
    }

    #[test]
    fn a_wall_casts_a_shadow_on_its_low_side_only() {
        // A 1 mm wall at column 10 of a 0.1 mm grid; pixel 5 is 0.5 mm to its left.
        let w = 20;
        let mut h = vec![0.0; w * 5];
        for r in 0..5 {
            h[r * w + 10] = 1.0;
        }
        let f = HeightField::new(&h, w, 0.1, 0.1);
        // Light towards +x at 45 degrees: the ray reaches 0.5 mm height at the wall.
        assert!(!f.visible(5, 2, Vec3::new(1.0, 0.0, 1.0).normalize()));
        // Steep light (80 degrees elevation) passes over it.
        let e = 80f32.to_radians();
        assert!(f.visible(5, 2, Vec3::new(e.cos(), 0.0, e.sin())));
        // Light from the other side is unobstructed.
        assert!(f.visible(5, 2, Vec3::new(-1.0, 0.0, 1.0).normalize()));
        // y points up, i.e. to lower rows: a wall along a row blocks +y light.
        let mut h2 = vec![0.0; w * w];
        for c in 0..w {
            h2[3 * w + c] = 1.0;
        }
        let f2 = HeightField::new(&h2, w, 0.1, 0.1);
        assert!(!f2.visible(5, 8, Vec3::new(0.0, 1.0, 1.0).normalize()));
        assert!(f2.visible(5, 8, Vec3::new(0.0, -1.0, 1.0).normalize()));
    }
}
