//! Figure 2's log axis: ticks labelled as the numbers they stand for.

/// The label of a tick on a log10 axis whose marks are egui_plot's own (the
/// probe's), as the number it stands for: `0.01` at a whole exponent, `0.02`
/// and `0.05` at the 2 and 5 of a decade, nothing between them; `1e-6` where
/// a decimal would be long. Plain ASCII (every font has it, and SVG text stays
/// searchable), no carets.
#[must_use]
pub fn log_tick_label(exponent: f64) -> String {
    if !exponent.is_finite() {
        return String::new();
    }
    let k = exponent.floor();
    let frac = exponent - k;
    let Some(mantissa) = [1.0f64, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|m| (frac - m.log10()).abs() < 0.012)
    else {
        return String::new();
    };
    let (mantissa, k) = if mantissa == 10.0 {
        (1.0, k + 1.0)
    } else {
        (mantissa, k)
    };
    let k = k as i64;
    if (-4..=4).contains(&k) {
        if k >= 0 {
            format!("{}", mantissa as i64 * 10i64.pow(k as u32))
        } else {
            format!("{:.*}", (-k) as usize, mantissa * 10f64.powi(k as i32))
        }
    } else {
        format!("{}e{k}", mantissa as i64)
    }
}

/// The label of a mark of [`log_grid_marks`] (a log10 value): the number it
/// stands for to three significant digits, trailing zeros dropped (`0.01`,
/// `0.025`, `0.003`); `2.5e-6` where a decimal would be long.
#[must_use]
pub fn log_value_label(exponent: f64) -> String {
    let v = 10f64.powf(exponent);
    if !v.is_finite() || v <= 0.0 {
        return String::new();
    }
    let k = v.log10().floor() as i64;
    if !(-4..=4).contains(&k) {
        let m = v / 10f64.powi(k as i32);
        let m = format!("{m:.2}");
        let m = m.trim_end_matches('0').trim_end_matches('.');
        return format!("{m}e{k}");
    }
    let decimals = (2 - k).max(0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// Figure 2's log10 grid over `bounds` (log10 values), so that at least 3
/// ticks carry labels whatever the range (issue 28). Over a decade or more:
/// a mark at every decade, at its 2 and 5 and at its 3, 4, 6 .. 9; egui_plot
/// labels a mark where its `step_size` spans room for a label, so the
/// decades always carry theirs, the 2 and 5 where the range spans under 3
/// decades, the others never (grid lines only). Under a decade: marks at the
/// multiples of a round step (1, 2 or 5 times a power of ten) in value, 3 to
/// 9 of them, each labelled.
#[must_use]
pub fn log_grid_marks(bounds: (f64, f64)) -> Vec<egui_plot::GridMark> {
    let (lo, hi) = (bounds.0.min(bounds.1), bounds.0.max(bounds.1));
    if !(lo.is_finite() && hi.is_finite()) || hi - lo > 60.0 || hi <= lo {
        return Vec::new();
    }
    let span = hi - lo;
    let mut marks = Vec::new();
    if span < 1.0 {
        let (vlo, vhi) = (10f64.powf(lo), 10f64.powf(hi));
        let raw = (vhi - vlo) / 8.0;
        let p = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|m| m * p)
            .find(|s| *s >= raw)
            .unwrap_or(10.0 * p);
        let mut k = (vlo / step).ceil();
        while k * step <= vhi * (1.0 + 1e-12) {
            marks.push(egui_plot::GridMark {
                value: (k * step).log10(),
                step_size: 1.0,
            });
            k += 1.0;
        }
        return marks;
    }
    let step_25 = if span < 3.0 { 1.0 } else { 0.3 };
    for k in (lo.floor() as i64)..=(hi.ceil() as i64) {
        for m in 1..=9 {
            let value = k as f64 + f64::from(m).log10();
            if value < lo - 1e-9 || value > hi + 1e-9 {
                continue;
            }
            let step_size = match m {
                1 => 1.0,
                2 | 5 => step_25,
                _ => 0.1,
            };
            marks.push(egui_plot::GridMark { value, step_size });
        }
    }
    marks
}
