//! Command-line values shared by the binaries.

use anyhow::{Result, bail};

/// `N` comma-separated finite numbers, such as `--center X,Y,Z`; the error names the flag
/// (`what`) and the value given.
pub fn numbers<const N: usize>(s: &str, what: &str) -> Result<[f64; N]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{what} `{s}`: expected {N} comma-separated numbers"))?;
    match <[f64; N]>::try_from(v) {
        Ok(a) if a.iter().all(|x| x.is_finite()) => Ok(a),
        _ => bail!("{what} `{s}`: expected {N} comma-separated finite numbers"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_take_exactly_n_finite_values_and_name_the_flag() {
        assert_eq!(
            numbers::<3>(" 1, -2.5,3e1", "--x").unwrap(),
            [1.0, -2.5, 30.0]
        );
        assert_eq!(numbers::<2>("4,5", "--x").unwrap(), [4.0, 5.0]);
        for bad in ["1,2", "1,2,3,4", "1,a,3", "1,inf,3", "", "1,,3"] {
            let e = numbers::<3>(bad, "--center").unwrap_err().to_string();
            assert!(e.contains("--center") && e.contains('3'), "{bad}: {e}");
        }
    }
}
