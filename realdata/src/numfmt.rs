//! Number formatting as C++'s default `std::ostream << double` (printf `%g`, 6 significant
//! digits), which is how the Biwi text files were written.

/// `%g` with `precision` significant digits: fixed notation unless the exponent is below -4 or at
/// least `precision`, trailing zeros (and a trailing point) removed.
pub fn fmt_g(v: f64, precision: usize) -> String {
    let p = precision.max(1);
    if v == 0.0 {
        return if v.is_sign_negative() { "-0" } else { "0" }.to_string();
    }
    if !v.is_finite() {
        return if v.is_nan() {
            "nan".to_string()
        } else if v > 0.0 {
            "inf".to_string()
        } else {
            "-inf".to_string()
        };
    }
    // The exponent after rounding to p significant digits decides the notation.
    let sci = format!("{:.*e}", p - 1, v);
    let (mantissa, exp) = sci.split_once('e').unwrap_or((&sci, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if exp < -4 || exp >= p as i32 {
        let m = strip_zeros(mantissa);
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{m}e{sign}{:02}", exp.unsigned_abs())
    } else {
        let decimals = (p as i32 - 1 - exp).max(0) as usize;
        strip_zeros(&format!("{v:.decimals$}")).to_string()
    }
}

fn strip_zeros(s: &str) -> &str {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::fmt_g;

    #[test]
    fn matches_printf_g() {
        let cases = [
            (575.816, "575.816"),
            (320.0, "320"),
            (0.0, "0"),
            (1.0, "1"),
            (-0.00697376, "-0.00697376"),
            (906.864, "906.864"),
            (0.980639, "0.980639"),
            (-0.11023, "-0.11023"),
            (1234567.0, "1.23457e+06"),
            (0.0000123456, "1.23456e-05"),
            (999999.5, "1e+06"),
            (0.0001, "0.0001"),
            (43.40191, "43.4019"),
            (-24.0198, "-24.0198"),
        ];
        for (v, want) in cases {
            assert_eq!(fmt_g(v, 6), want, "{v}");
        }
    }
}
