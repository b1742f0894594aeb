//! The set view's background work: every material evaluated (cached by its
//! inputs), ranked and cropped on a worker, results shown as they arrive.

#[allow(clippy::wildcard_imports)]
use super::*;

pub(super) fn heat_image(r: &Ranking, scale: f64) -> egui::ColorImage {
    let (w, h) = r.size;
    let mut rgb = Vec::with_capacity(w * h * 3);
    for &v in &r.heat {
        if v < 0.0 {
            rgb.extend(rerender::INVALID_SRGB8);
        } else {
            rgb.extend(crate::gpu::inferno8((f64::from(v) / scale) as f32));
        }
    }
    egui::ColorImage::from_rgb([w, h], &rgb)
}

/// Evaluates one material for the set view.
pub(super) fn evaluate(
    dir: &std::path::Path,
    roles: &FitRoles,
    observation: usize,
    metrics: bool,
    cache: Option<&std::path::Path>,
) -> Result<SetResult, String> {
    let report = if metrics {
        let key = crate::eval_cache::key(dir, roles);
        if let Some(r) = cache.and_then(|c| crate::eval_cache::get(c, &key)) {
            r
        } else {
            let r = evaluate_material(dir, roles, &|_| true).map_err(|e| e.to_string())?;
            if let Some(c) = cache {
                crate::eval_cache::put(c, &key, &r);
            }
            r
        }
    } else {
        MaterialReport::empty(String::new())
    };
    let m =
        Material::load(dir, LoadOptions::default(), &mut |_| true).map_err(|e| e.to_string())?;
    let fit = |name: &str| read_any_fit(&fit_path(dir, name)).ok();
    let (reference, learned) = (fit(&roles.reference), fit(&roles.learned));
    let ranking = match (&reference, &learned) {
        (Some(r), Some(l))
            if (r.width, r.height) == (m.width, m.height)
                && (l.width, l.height) == (m.width, m.height) =>
        {
            // Relative to the noise floor where the set has its truth.
            let truth = fit(crate::io::fits::GROUND_TRUTH)
                .filter(|t| (t.width, t.height) == (m.width, m.height));
            Some(crate::ranking::rank_material_over(
                &m,
                r,
                l,
                truth.as_ref(),
                4,
                8,
            ))
        }
        _ => None,
    };
    let thumbs = crate::figures::crops(
        &m,
        (roles.reference_label(), reference.as_ref()),
        learned.as_ref(),
        observation,
    );
    Ok(SetResult {
        report,
        ranking,
        thumbs,
    })
}

impl SetState {
    pub(in crate::ui::app) fn start_job(&mut self, ctx: &egui::Context, cx: &SetContext) {
        let n = cx.materials.len();
        self.results.resize_with(n, || None);
        self.textures.resize_with(n, || None);
        let observation = self.observation;
        let roles = FitRoles {
            reference: self.reference_role.clone(),
            learned: self.learned_role().to_string(),
        };
        self.roles_for = Some((roles.reference.clone(), roles.learned.clone()));
        let todo: Vec<(usize, PathBuf, bool)> = cx
            .materials
            .iter()
            .enumerate()
            .map(|(k, m)| (k, m.dir.clone(), self.results[k].is_none()))
            .collect();
        let (tx, rx) = std::sync::mpsc::sync_channel(n.max(1));
        self.rx = Some(rx);
        let cache = self.cache_dir.clone();
        self.thumbs_for = observation;
        self.job = Some(Job::spawn(
            ctx,
            "set-metrics",
            format!("Evaluating the test set ({n} materials)"),
            cx.list,
            move |h| {
                let pool = crate::ui::jobs::background_pool("set-metrics")?;
                for (done, (k, dir, metrics)) in todo.into_iter().enumerate() {
                    let name = dir
                        .file_name()
                        .map(|f| f.to_string_lossy().into_owned())
                        .unwrap_or_default();
                    if !h.progress(
                        done as f32 / n as f32,
                        format!("{name} ({} of {n})", done + 1),
                    ) {
                        return Err(crate::ui::jobs::JobError::Cancelled);
                    }
                    let r = pool
                        .install(|| evaluate(&dir, &roles, observation, metrics, cache.as_deref()))
                        .map_err(|e| format!("{name}: {e}"))?;
                    // One slot per material: never blocks.
                    let _ = tx.try_send((k, r));
                    h.progress((done + 1) as f32 / n as f32, format!("{name} done"));
                }
                Ok(())
            },
        ));
    }

    pub(in crate::ui::app) fn poll(&mut self, ctx: &egui::Context) {
        self.poll_export();
        if let Some(rx) = &self.rx {
            while let Ok((k, mut r)) = rx.try_recv() {
                if k >= self.results.len() {
                    continue;
                }
                // Thumbs only: keep the numbers computed before.
                if let Some(old) = self.results[k].take()
                    && r.report.name.is_empty()
                {
                    r.report = old.report;
                    r.ranking = r.ranking.or(old.ranking);
                }
                let thumbs = r
                    .thumbs
                    .iter()
                    .enumerate()
                    .map(|(j, (t, img))| {
                        (
                            t.clone(),
                            ctx.load_texture(
                                format!("set-thumb-{k}-{j}"),
                                img.clone(),
                                egui::TextureOptions::NEAREST,
                            ),
                        )
                    })
                    .collect();
                let heat = r.ranking.as_ref().map(|rk| {
                    ctx.load_texture(
                        format!("set-heat-{k}"),
                        heat_image(rk, 2.0 * self.threshold),
                        egui::TextureOptions::NEAREST,
                    )
                });
                self.textures[k] = Some((thumbs, heat));
                self.results[k] = Some(r);
            }
        }
        if let Some(j) = &mut self.job
            && let Some(r) = j.poll()
        {
            self.job = None;
            if let Err(crate::ui::jobs::JobError::Failed(e)) = r {
                self.message = Some(format!("Evaluation stopped: {e}"));
            }
        }
    }
}
