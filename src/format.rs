//! Numbers as people read them, shared by the modules that show them: in messages
//! ([`number`]), on figure axes and in labels of figures and recordings ([`tick`],
//! [`diag`]). Its own module, so that results, recordings and reports all use it without
//! depending on one another.

/// A number in a message: as Rust writes it (shortest form that reads back exactly)
/// between 1e-4 and 1e15, in exponent notation outside, so that 1e308 is not 309 digits.
pub fn number(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

/// A tick label: at most 3 significant digits, plain from 1e-3 to 1e4, else as 1.5e-6;
/// below 1e-13 in magnitude, 0 (the rounding residue of a linear axis's grid).
pub fn tick(v: f64) -> String {
    if v.abs() < 1e-13 || !v.is_finite() {
        return if v.is_finite() {
            "0".into()
        } else {
            v.to_string()
        };
    }
    let rounded: f64 = format!("{v:.2e}").parse().unwrap_or(v);
    let trim = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (1e-3..1e4).contains(&rounded.abs()) {
        let decimals = (2 - rounded.abs().log10().floor() as i32).max(0) as usize;
        trim(format!("{rounded:.decimals$}"))
    } else {
        let text = format!("{rounded:.2e}");
        let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
        format!("{}e{exponent}", trim(mantissa.to_string()))
    }
}

/// A diagonal matrix as people write it: diag(400, 450).
pub fn diag(values: &[f64]) -> String {
    format!(
        "diag({})",
        values
            .iter()
            .map(|v| tick(*v))
            .collect::<Vec<_>>()
            .join(", ")
    )
}
