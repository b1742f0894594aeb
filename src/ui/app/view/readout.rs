//! The read-out under each panel: the value a panel side shows at the
//! hovered pixel.

#[allow(clippy::wildcard_imports)]
use super::*;

impl InspectorApp {
    /// The value a panel side shows at pixel (c, r), as text.
    pub(in crate::ui::app) fn readout(
        &self,
        side: Source,
        slots: &[(String, Arc<SvbrdfMaps>)],
        xyz_mm: &[crate::model::Vec3],
        (lighting, like_for_like): (Lighting, Option<crate::model::Observation>),
        c: usize,
        r: usize,
    ) -> String {
        let Some(loaded) = &self.loaded else {
            return String::new();
        };
        let w = loaded.material.width;
        let i = r * w + c;
        let meas = self
            .meas_cache
            .as_ref()
            .and_then(|(_, v)| v.get(i).copied())
            .filter(|v| *v >= 0.0)
            .map(|m| match (lighting, like_for_like) {
                (Lighting::Free(f), Some(o)) => crate::model::measurement::measured_radiance(
                    m,
                    xyz_mm[i],
                    o.led_mm,
                    f.reference_distance_mm,
                ),
                _ => m,
            });
        let predict = |k: usize| -> Option<[f32; 3]> {
            let maps = &slots.get(k)?.1;
            if !maps.is_valid(i) {
                return None;
            }
            let s = maps.surface(i);
            Some(match lighting {
                Lighting::Observation(o) => [o.predict(&s, xyz_mm[i]); 3],
                Lighting::Free(f) => {
                    let rgb = s.point_light_radiance(
                        xyz_mm[i],
                        f.light_mm,
                        (f.camera_mm - xyz_mm[i]).normalize(),
                        f.reference_distance_mm,
                    );
                    like_for_like.map_or(rgb, |o| [o.as_observed(rgb); 3])
                }
            })
        };
        let value = |v: Option<[f32; 3]>, grey: bool| match v {
            None => "invalid".to_string(),
            Some(v) if grey => format!("{:.4}", v[0]),
            Some(v) => format!("{:.4} {:.4} {:.4}", v[0], v[1], v[2]),
        };
        let grey = matches!(lighting, Lighting::Observation(_)) || like_for_like.is_some();
        let text = match side {
            Source::Measured => meas.map_or("masked".to_string(), |m| format!("{m:.4}")),
            Source::Fit(k) => value(predict(k), grey),
            Source::ErrorMeasured(k) => match (predict(k), meas) {
                (Some(p), Some(m)) => {
                    let e = self.view.error_measure;
                    e.readout(e.of(p[0], m))
                }
                _ => "invalid".into(),
            },
            Source::ErrorFits(a, b) => match (predict(a), predict(b)) {
                (Some(p), Some(q)) => {
                    let e = self.view.error_measure;
                    e.readout(e.of(p[0], q[0]))
                }
                _ => "invalid".into(),
            },
        };
        format!("({c}, {r}): {text}")
    }
}
