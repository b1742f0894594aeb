//! The read-out under each panel: the value a panel side shows at the
//! hovered pixel.

#[allow(clippy::wildcard_imports)]
use super::*;

impl MaterialView {
    /// The value a panel side shows at pixel (c, r), as text.
    pub(in crate::ui::app) fn readout(
        &self,
        cx: &ViewContext,
        side: Source,
        slots: &[(String, Arc<SvbrdfMaps>)],
        xyz_mm: &[crate::model::Vec3],
        (lighting, like_for_like): (Lighting, Option<crate::model::Observation>),
        c: usize,
        r: usize,
    ) -> String {
        let loaded = cx.loaded;
        let w = loaded.material.width;
        let i = r * w + c;
        // A colour image shown as RGB: MEAS's three channels, the fits' RGB.
        let rgb = matches!(lighting, Lighting::Observation(_))
            && self.meas_cache.as_ref().is_some_and(|(k, _)| k.2);
        let meas: Option<[f32; 3]> = self
            .meas_cache
            .as_ref()
            .and_then(|(_, v)| v.get(i).copied())
            .filter(|v| v.iter().all(|x| *x >= 0.0))
            .map(|m| match (lighting, like_for_like) {
                (Lighting::Free(f), Some(o)) => {
                    [crate::model::measurement::measured_radiance(
                        m[0],
                        xyz_mm[i],
                        o.led_mm,
                        f.reference_distance_mm,
                    ); 3]
                }
                _ => m,
            });
        let predict = |k: usize| -> Option<[f32; 3]> {
            let maps = &slots.get(k)?.1;
            if !maps.is_valid(i) {
                return None;
            }
            let s = maps.surface(i);
            let x = xyz_mm[i];
            Some(match lighting {
                Lighting::Observation(o) if rgb => {
                    s.reflectance_factor((o.led_mm - x).normalize(), (o.camera_mm - x).normalize())
                }
                Lighting::Observation(o) => [o.predict(&s, x); 3],
                Lighting::Free(f) => {
                    let rgb = s.point_light_radiance(
                        x,
                        f.light_mm,
                        (f.camera_mm - x).normalize(),
                        f.reference_distance_mm,
                    );
                    like_for_like.map_or(rgb, |o| [o.as_observed(rgb); 3])
                }
            })
        };
        let grey =
            (matches!(lighting, Lighting::Observation(_)) && !rgb) || like_for_like.is_some();
        let value = |v: Option<[f32; 3]>| match v {
            None => "invalid".to_string(),
            Some(v) if grey => format!("{:.4}", v[0]),
            Some(v) => format!("{:.4} {:.4} {:.4}", v[0], v[1], v[2]),
        };
        let error = |p: [f32; 3], q: [f32; 3]| {
            let e = self.error_measure;
            let channels = if grey { 1 } else { 3 };
            (0..channels)
                .map(|c| e.readout(e.of(p[c], q[c])))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let text = match side {
            Source::Measured => meas.map_or("masked".to_string(), |m| value(Some(m))),
            Source::Fit(k) => value(predict(k)),
            Source::ErrorMeasured(k) => match (predict(k), meas) {
                (Some(p), Some(m)) => error(p, m),
                _ => "invalid".into(),
            },
            Source::ErrorFits(a, b) => match (predict(a), predict(b)) {
                (Some(p), Some(q)) => error(p, q),
                _ => "invalid".into(),
            },
        };
        format!("({c}, {r}): {text}")
    }
}
