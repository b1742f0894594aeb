//! The linear light source (LLS) of the scanner as the measurement model sees
//! it (docs/model.md#linear-light-source): a bar-shaped quad whose light is the
//! point-light model integrated over the quad. Keep in sync with the `bar_`
//! functions of `shaders/panel.wgsl`.
//!
//! A white-frame calibrated LLS pixel holds the sample's radiance over a white
//! Lambertian frame's, both lit by the whole bar:
//!
//! `m = pi * sum_k f(l_k, v) max(0, n_s . l_k) / d_k^2 / sum_k max(eps, z . l_k) / d_k^2`
//!
//! over points `p_k` spread evenly over the quad (`l_k` towards `p_k`, `d_k`
//! its distance). With one point this is the point-light reflectance factor of
//! [`super::measurement`], so a bar shrunk to a point gives the LED's value.
//! The points sit on the midpoints of a `BAR_ALONG x BAR_ACROSS` grid over
//! the quad's bilinear parametrisation. Against a 400 x 40 brute-force
//! integral, with the highlight under the bar and lobes down to sigma 0.08,
//! 16 x 1 points are within 0.26 % (the test holds 0.5 %); 8 x 1 were 1.9 %
//! off, 24 x 2 are 0.10 %.

use super::measurement::{MIN_Z_DOT_L, Surface};
use super::vec3::Vec3;
use std::f32::consts::PI;

/// Points along the bar's long side.
pub const BAR_ALONG: usize = 16;
/// Points across its short side.
pub const BAR_ACROSS: usize = 1;
/// Points in all.
pub const BAR_POINTS: usize = BAR_ALONG * BAR_ACROSS;

/// The linear light source at one of its angles: the quad's corners in the
/// sample frame (mm), its sample points made on the fly (16 lerps per pixel,
/// little beside 16 BRDF evaluations, and the struct stays small enough to
/// travel in every [`super::Observation`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BarLight {
    /// The quad's corners as the calibration gives them (`llsCorners`), in
    /// order around the quad, turned so that 0-1 and 3-2 are the long sides.
    corners_mm: [Vec3; 4],
}

impl BarLight {
    /// The bar with these corners (in order around the quad; which side is
    /// long does not matter).
    #[must_use]
    pub fn new(c: [Vec3; 4]) -> Self {
        let one_way = (c[1] - c[0]).length() + (c[2] - c[3]).length();
        let other_way = (c[3] - c[0]).length() + (c[2] - c[1]).length();
        let corners_mm = if one_way >= other_way {
            c
        } else {
            [c[0], c[3], c[2], c[1]]
        };
        Self { corners_mm }
    }

    /// The corners, long sides 0-1 and 3-2 (what the shader's uniform holds).
    #[must_use]
    pub fn corners_mm(&self) -> [Vec3; 4] {
        self.corners_mm
    }

    /// The sample points over the quad.
    #[must_use]
    pub fn points(&self) -> [Vec3; BAR_POINTS] {
        let mut out = [Vec3::new(0.0, 0.0, 0.0); BAR_POINTS];
        for (o, p) in out
            .iter_mut()
            .zip(grid(self.corners_mm, BAR_ALONG, BAR_ACROSS))
        {
            *o = p;
        }
        out
    }

    /// The bar's centre.
    #[must_use]
    pub fn centre_mm(&self) -> Vec3 {
        let c = self.corners_mm;
        (c[0] + c[1] + c[2] + c[3]) * 0.25
    }

    /// The RGB reflectance factor of a pixel at `pos_mm` seen from `camera_mm`,
    /// for any BRDF: `radiance(l)` is `f(l, v) max(0, n_s . l)` for the unit
    /// sample-frame direction `l` towards a point of the bar.
    #[inline]
    pub fn reflectance_factor_with(
        &self,
        pos_mm: Vec3,
        mut radiance: impl FnMut(Vec3) -> [f32; 3],
    ) -> [f32; 3] {
        integrate(
            grid(self.corners_mm, BAR_ALONG, BAR_ACROSS),
            pos_mm,
            &mut radiance,
        )
    }

    /// The RGB reflectance factor of surface `s` at `pos_mm` seen from
    /// `camera_mm` under the whole bar.
    #[inline]
    #[must_use]
    pub fn reflectance_factor(&self, s: &Surface, pos_mm: Vec3, camera_mm: Vec3) -> [f32; 3] {
        let v_local = s.frame.to_local((camera_mm - pos_mm).normalize());
        self.reflectance_factor_with(pos_mm, |l| {
            let n_dot_l = s.frame.n.dot(l);
            if n_dot_l <= 0.0 {
                return [0.0; 3];
            }
            let f = s.brdf.eval(s.frame.to_local(l), v_local);
            [f[0] * n_dot_l, f[1] * n_dot_l, f[2] * n_dot_l]
        })
    }
}

/// Midpoints of an `along x across` grid over the bilinear quad whose long
/// sides are 0-1 and 3-2.
fn grid(c: [Vec3; 4], along: usize, across: usize) -> impl Iterator<Item = Vec3> {
    (0..along).flat_map(move |i| {
        let u = (i as f32 + 0.5) / along as f32;
        let (a, b) = (c[0] + (c[1] - c[0]) * u, c[3] + (c[2] - c[3]) * u);
        (0..across).map(move |j| a + (b - a) * ((j as f32 + 0.5) / across as f32))
    })
}

fn integrate(
    points: impl Iterator<Item = Vec3>,
    pos_mm: Vec3,
    radiance: &mut impl FnMut(Vec3) -> [f32; 3],
) -> [f32; 3] {
    let (mut sum, mut white) = ([0.0f32; 3], 0.0f32);
    for pt in points {
        let d = pt - pos_mm;
        let d2 = d.dot(d).max(1e-6);
        let l = d * (1.0 / d2.sqrt());
        white += l.z.max(MIN_Z_DOT_L) / d2;
        let r = radiance(l);
        for c in 0..3 {
            sum[c] += r[c] / d2;
        }
    }
    let k = PI / white.max(1e-30);
    sum.map(|x| x * k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{LocalFrame, WardParams};

    fn bar(angle_deg: f32) -> [Vec3; 4] {
        // The rig's geometry (450 mm away, 300 x 10 mm), tilted about x.
        let a = angle_deg.to_radians();
        let centre = Vec3::new(0.0, 450.0 * a.sin(), 450.0 * a.cos());
        let across = Vec3::new(0.0, a.cos(), -a.sin()) * 5.0;
        let along = Vec3::new(150.0, 0.0, 0.0);
        [
            centre - along - across,
            centre + along - across,
            centre + along + across,
            centre - along + across,
        ]
    }

    fn surface(sigma: f32, tilt: f32) -> Surface {
        Surface {
            brdf: WardParams {
                diffuse: [0.2, 0.3, 0.1],
                specular: [0.6, 0.6, 0.6],
                f0: 0.04,
                sigma_x: sigma,
                sigma_y: sigma * 1.5,
            },
            frame: LocalFrame::new(
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(tilt, 0.0, 1.0).normalize(),
                0.3,
            ),
        }
    }

    #[test]
    fn a_bar_shrunk_to_a_point_is_the_point_light() {
        let s = surface(0.2, 0.1);
        let p = Vec3::new(3.0, -2.0, 0.0);
        let cam = Vec3::new(0.0, -300.0, 560.0);
        let led = Vec3::new(40.0, 200.0, 420.0);
        let b = BarLight::new([led; 4]);
        let m = b.reflectance_factor(&s, p, cam);
        let want = s.reflectance_factor((led - p).normalize(), (cam - p).normalize());
        for c in 0..3 {
            assert!(
                (m[c] - want[c]).abs() <= 1e-5 * want[c].abs().max(1.0),
                "{m:?} {want:?}"
            );
        }
    }

    #[test]
    fn a_lambertian_sample_reads_its_albedo_under_the_bar() {
        let s = Surface {
            brdf: WardParams {
                specular: [0.0; 3],
                ..surface(0.2, 0.0).brdf
            },
            frame: LocalFrame::new(Vec3::new(1.0, 0.0, 0.0), Vec3::Z, 0.0),
        };
        for angle in [-2.0, 22.0, 76.0] {
            let m = BarLight::new(bar(angle)).reflectance_factor(
                &s,
                Vec3::new(10.0, 5.0, 0.0),
                Vec3::new(0.0, 0.0, 600.0),
            );
            for c in 0..3 {
                assert!((m[c] - s.brdf.diffuse[c]).abs() < 1e-5, "{angle}: {m:?}");
            }
        }
    }

    #[test]
    fn the_sum_matches_a_brute_force_integral_over_the_quad() {
        // The camera looks at the bar's mirror direction, so the highlight
        // sits under it: the hardest case for a sum over few points.
        let mut worst = 0.0f32;
        for &sigma in &[0.08f32, 0.15, 0.3] {
            for &angle in &[4.0f32, 22.0, 46.0, 70.0] {
                for &tilt in &[0.0f32, 0.15] {
                    let q = bar(angle);
                    let s = surface(sigma, tilt);
                    let p = Vec3::new(12.0, -7.0, 0.0);
                    let a = angle.to_radians();
                    let cam = Vec3::new(0.0, -600.0 * a.sin(), 600.0 * a.cos());
                    let ours = BarLight::new(q).reflectance_factor(&s, p, cam);
                    let points = grid(BarLight::new(q).corners_mm(), 400, 40);
                    let v_local = s.frame.to_local((cam - p).normalize());
                    let brute = integrate(points, p, &mut |l| {
                        let n_dot_l = s.frame.n.dot(l);
                        if n_dot_l <= 0.0 {
                            return [0.0; 3];
                        }
                        s.brdf
                            .eval(s.frame.to_local(l), v_local)
                            .map(|f| f * n_dot_l)
                    });
                    for c in 0..3 {
                        let rel = (ours[c] - brute[c]).abs() / brute[c].abs().max(1e-3);
                        worst = worst.max(rel);
                    }
                }
            }
        }
        assert!(worst < 0.005, "worst relative error {worst}");
    }

    #[test]
    fn the_long_side_gets_the_points_whatever_the_corner_order() {
        let q = bar(30.0);
        let turned = [q[1], q[2], q[3], q[0]];
        let (a, b) = (BarLight::new(q), BarLight::new(turned));
        let spread = |l: &BarLight| {
            let xs: Vec<f32> = l.points().iter().map(|p| p.x).collect();
            xs.iter().copied().fold(f32::MIN, f32::max)
                - xs.iter().copied().fold(f32::MAX, f32::min)
        };
        assert!(spread(&a) > 280.0 && spread(&b) > 280.0);
        assert!((a.centre_mm() - b.centre_mm()).length() < 1e-4);
    }
}
