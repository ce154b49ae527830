//! Command-line values shared by the binaries.

use anyhow::{Result, bail};

use crate::preprocess;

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

/// The crop-centre offsets (mm, camera axes) to predict at: `base` alone, or with
/// `--center-average STEP` the [`preprocess::center_grid`] of that step around it.
pub fn center_offsets(step_mm: Option<f64>, base: [f64; 3]) -> Result<Vec<[f64; 3]>> {
    match step_mm {
        None => Ok(vec![base]),
        Some(step) if step.is_finite() && step > 0.0 => Ok(preprocess::center_grid(step)
            .into_iter()
            .map(|o| std::array::from_fn(|k| o[k] + base[k]))
            .collect()),
        Some(step) => bail!("--center-average must be a positive number of mm (got {step})"),
    }
}

/// The view rolls (degrees) to predict at: `base` alone, or with `--roll-average STEP`
/// [`preprocess::roll_grid`] of that step around it.
pub fn rolls(step_deg: Option<f64>, base: f64) -> Result<Vec<f64>> {
    if !base.is_finite() {
        bail!("--roll must be a finite number of degrees (got {base})");
    }
    match step_deg {
        None => Ok(vec![base]),
        Some(step) if step.is_finite() && step > 0.0 && step <= 45.0 => {
            Ok(preprocess::roll_grid(step)
                .into_iter()
                .map(|r| r + base)
                .collect())
        }
        Some(step) => bail!("--roll-average must be a number of degrees in (0, 45] (got {step})"),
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

    #[test]
    fn rolls_are_the_base_or_both_ways_around_it() {
        assert_eq!(rolls(None, 2.0).unwrap(), vec![2.0]);
        assert_eq!(rolls(Some(4.0), 1.0).unwrap(), vec![1.0, -3.0, 5.0]);
        for bad in [0.0, -1.0, 46.0, f64::NAN, f64::INFINITY] {
            let e = rolls(Some(bad), 0.0).unwrap_err().to_string();
            assert!(e.contains("--roll-average"), "{e}");
        }
        assert!(
            rolls(None, f64::NAN)
                .unwrap_err()
                .to_string()
                .contains("--roll")
        );
    }

    #[test]
    fn center_offsets_are_the_base_or_the_grid_around_it() {
        let base = [1.0, -2.0, 3.0];
        assert_eq!(center_offsets(None, base).unwrap(), vec![base]);
        let g = center_offsets(Some(2.5), base).unwrap();
        assert_eq!(g.len(), 9);
        assert_eq!(g[0], base);
        assert!(g.contains(&[3.5, 0.5, 3.0]) && g.contains(&[-1.5, -4.5, 3.0]));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = center_offsets(Some(bad), base).unwrap_err().to_string();
            assert!(e.contains("--center-average"), "{e}");
        }
    }
}
