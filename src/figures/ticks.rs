//! Figure 2's log axis: ticks labelled as the numbers they stand for.

/// The label of a tick on Figure 2's log10 axis, as the number it stands for:
/// `0.01` at a whole exponent, `0.02` and `0.05` at the 2 and 5 of a decade
/// (so a range under one decade still gets labelled ticks), nothing between
/// them; `1e-6` where a decimal would be long. Plain ASCII (every font has
/// it, and SVG text stays searchable), no carets.
#[must_use]
pub fn log_tick_label(exponent: f64) -> String {
    if !exponent.is_finite() {
        return String::new();
    }
    let k = exponent.floor();
    let frac = exponent - k;
    let Some(mantissa) = [
        (0.0, 1.0),
        (2f64.log10(), 2.0),
        (5f64.log10(), 5.0),
        (1.0, 10.0),
    ]
    .iter()
    .find(|(l, _)| (frac - l).abs() < 0.012)
    .map(|&(_, m)| m) else {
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
