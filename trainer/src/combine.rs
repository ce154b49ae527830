//! How the answers of several crops and networks become one prediction (`eval` and `predict`
//! `--combine`).
//!
//! Test-time augmentation reads a frame through crops moved on a grid (`--center-average`),
//! turned about the head centre's ray (`--roll-average`) and through several networks
//! (`--ensemble`), every answer already turned into the camera's axes. The mean of them all is
//! the default. The median is the robust alternative, as measured: the answers of
//! the turned crops of a profile view scatter widely (roll spread over the six network-and-turn
//! means 1.8-2.3 degrees at |yaw| > 60 against 0.8 below 30), and one far answer moves a mean
//! but not a median (docs/experiments.md, "The mirror side, ensembles and the median").

use serde::{Deserialize, Serialize};

/// The combination of the terms of a prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Combine {
    /// The mean of every crop's and network's answer.
    #[default]
    Mean,
    /// Each network's answers at one turn of the crop averaged over the moved centres, then
    /// the per-angle median of those (networks x turns) means.
    Median,
}

/// One network's answers on every frame through crops turned `roll_deg` (one centre of the
/// grid), in the camera's axes: (pitch, yaw, roll) per frame, degrees.
#[derive(Debug, Clone, Copy)]
pub struct Term<'a> {
    pub member: usize,
    pub roll_deg: f64,
    pub answers: &'a [[f64; 3]],
}

/// The prediction per frame from `terms` (all of one length). No terms: no frames.
pub fn combine(how: Combine, terms: &[Term]) -> Vec<[f64; 3]> {
    let Some(first) = terms.first() else {
        return Vec::new();
    };
    let n = first.answers.len();
    debug_assert!(terms.iter().all(|t| t.answers.len() == n));
    let groups: Vec<Vec<&Term>> = match how {
        Combine::Mean => vec![terms.iter().collect()],
        Combine::Median => {
            let mut keys: Vec<(usize, f64)> = Vec::new();
            for t in terms {
                if !keys.contains(&(t.member, t.roll_deg)) {
                    keys.push((t.member, t.roll_deg));
                }
            }
            keys.iter()
                .map(|&k| {
                    terms
                        .iter()
                        .filter(|t| (t.member, t.roll_deg) == k)
                        .collect()
                })
                .collect()
        }
    };
    let mut means = vec![0.0f64; groups.len()];
    (0..n)
        .map(|i| {
            std::array::from_fn(|k| {
                for (m, g) in means.iter_mut().zip(&groups) {
                    *m = g.iter().map(|t| t.answers[i][k]).sum::<f64>() / g.len() as f64;
                }
                median(&mut means)
            })
        })
        .collect()
}

/// The median of `v` (the mean of the two middle values for an even count); reorders `v`.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let h = v.len() / 2;
    if v.len() % 2 == 1 {
        v[h]
    } else {
        0.5 * (v[h - 1] + v[h])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn term(member: usize, roll_deg: f64, answers: &[[f64; 3]]) -> Term<'_> {
        Term {
            member,
            roll_deg,
            answers,
        }
    }

    #[test]
    fn the_median_groups_by_network_and_turn_and_resists_one_far_answer() {
        // Two networks, three turns, two centres each: the centres are averaged first.
        let a = [[[1.0, 2.0, 3.0]], [[3.0, 2.0, 5.0]]];
        let far = [[[40.0, 2.0, 4.0]], [[40.0, 2.0, 4.0]]];
        let mut terms = Vec::new();
        for m in 0..2 {
            for (r, centres) in [(0.0, &a), (-5.0, &a), (5.0, &far)] {
                for c in centres.iter() {
                    terms.push(term(m, r, c));
                }
            }
        }
        // Means per (network, turn): [2, 2, 4] x4 and [40, 2, 4] x2.
        assert_eq!(combine(Combine::Median, &terms), vec![[2.0, 2.0, 4.0]]);
        let mean = combine(Combine::Mean, &terms)[0];
        assert!(
            (mean[0] - (4.0 * 2.0 + 2.0 * 40.0) / 6.0).abs() < 1e-12,
            "{mean:?}"
        );
        assert!(combine(Combine::Mean, &[]).is_empty());
    }

    #[test]
    fn an_even_count_takes_the_middle_pair() {
        let (x, y) = ([[0.0, 1.0, 2.0]], [[2.0, 3.0, 6.0]]);
        let terms = [term(0, 0.0, &x), term(1, 0.0, &y)];
        assert_eq!(combine(Combine::Median, &terms), vec![[1.0, 2.0, 4.0]]);
    }

    proptest! {
        /// One turn, one network: nothing to take a median of, so both are the mean; and the
        /// median of several groups lies within their range.
        #[test]
        fn median_and_mean_agree_on_one_group(
            v in proptest::collection::vec(-90.0f64..90.0, 1..9),
            w in proptest::collection::vec(-90.0f64..90.0, 3..9),
        ) {
            let rows: Vec<[[f64; 3]; 1]> = v.iter().map(|&x| [[x, -x, 2.0 * x]]).collect();
            let terms: Vec<Term> = rows.iter().map(|r| term(0, 0.0, r)).collect();
            let (a, b) = (combine(Combine::Mean, &terms), combine(Combine::Median, &terms));
            for k in 0..3 {
                prop_assert!((a[0][k] - b[0][k]).abs() < 1e-9);
            }
            let rows: Vec<[[f64; 3]; 1]> = w.iter().map(|&x| [[x, x, x]]).collect();
            let terms: Vec<Term> = rows.iter().enumerate().map(|(i, r)| term(i, 0.0, r)).collect();
            let m = combine(Combine::Median, &terms)[0][0];
            let lo = w.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = w.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(lo <= m && m <= hi);
        }
    }
}
