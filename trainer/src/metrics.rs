//! The paper's metrics (MAE +- std per angle, geodesic error, shares under 5/10/15 degrees) and
//! the splits that say where an error comes from: each person's constant offset
//! ([`per_person`]), the bands of |yaw| where the Euler angles couple ([`yaw_bands`]), and the
//! error about the head's own axes ([`HeadAxes`]). Every angle is as reported
//! ([`Convention::REPORTED`]).

use headpose_core::pose::{geodesic_deg, rotation_vector_deg};
use headpose_core::{Convention, EulerDeg};
use serde::{Deserialize, Serialize};

use crate::data::FrameMeta;

/// A mean and a standard deviation (over the frames: population, not sample).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: f64,
    pub std: f64,
}

pub(crate) fn mean_std(v: &[f64]) -> MeanStd {
    let n = v.len().max(1) as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    MeanStd {
        mean,
        std: var.sqrt(),
    }
}

/// The paper's metrics over a set of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub frames: usize,
    /// Absolute error per angle, degrees, mean +- std.
    pub pitch: MeanStd,
    pub roll: MeanStd,
    pub yaw: MeanStd,
    /// Geodesic angle between predicted and true rotation, degrees.
    pub geodesic: MeanStd,
    pub geodesic_median: f64,
    /// Share of frames whose geodesic error is under 5, 10, 15 degrees.
    pub share_under_5: f64,
    pub share_under_10: f64,
    pub share_under_15: f64,
    /// Share of frames whose largest per-angle error is under 5, 10, 15 degrees.
    pub share_all_angles_under_5: f64,
    pub share_all_angles_under_10: f64,
    pub share_all_angles_under_15: f64,
}

/// Per-frame absolute errors (pitch, yaw, roll) and geodesic errors; angles as reported
/// ([`Convention::REPORTED`]).
pub fn frame_errors(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let c = Convention::REPORTED;
    pred.iter()
        .zip(truth)
        .map(|(p, t)| {
            let abs = [
                (p[0] - t[0]).abs(),
                (p[1] - t[1]).abs(),
                (p[2] - t[2]).abs(),
            ];
            let g = geodesic_deg(
                &c.to_matrix(EulerDeg::new(p[0], p[1], p[2])),
                &c.to_matrix(EulerDeg::new(t[0], t[1], t[2])),
            );
            (abs, g)
        })
        .unzip()
}

/// Each frame's rotation error about the head's own axes: `R_true^T R_pred` as a rotation
/// vector in the head frame, absolute, degrees (x nod, y turn, z tilt; [`HeadAxes`]).
pub fn head_axis_errors(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let c = Convention::REPORTED;
    pred.iter()
        .zip(truth)
        .map(|(p, t)| {
            let rp = c.to_matrix(EulerDeg::new(p[0], p[1], p[2]));
            let rt = c.to_matrix(EulerDeg::new(t[0], t[1], t[2]));
            rotation_vector_deg(&(rt.transpose() * rp)).abs().to_array()
        })
        .collect()
}

/// Mean absolute rotation error about the head's own axes (head frame: x towards the subject's
/// left, y towards the chin, z from the face to the back of the head), degrees. Unlike the
/// Euler angles these need no convention and do not couple as |yaw| nears 90 degrees; near the
/// frontal pose they are the pitch, yaw and roll errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HeadAxes {
    /// About x: nodding.
    pub nod: f64,
    /// About y: turning.
    pub turn: f64,
    /// About z, the face's forward axis: tilting.
    pub tilt: f64,
}

impl HeadAxes {
    /// The mean of `errors` ([`head_axis_errors`]) over the frames `idx`.
    fn mean(errors: &[[f64; 3]], idx: impl Iterator<Item = usize>) -> HeadAxes {
        let (mut s, mut n) = ([0.0; 3], 0usize);
        for i in idx {
            (0..3).for_each(|k| s[k] += errors[i][k]);
            n += 1;
        }
        let n = n.max(1) as f64;
        HeadAxes {
            nod: s[0] / n,
            turn: s[1] / n,
            tilt: s[2] / n,
        }
    }

    /// Over every frame of `pred` against `truth`.
    pub fn of(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> HeadAxes {
        HeadAxes::mean(&head_axis_errors(pred, truth), 0..truth.len())
    }
}

/// The paper's metrics ([`Metrics`]) of predictions `pred` against `truth` (pitch, yaw, roll
/// per frame, degrees, as reported).
pub fn metrics(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Metrics {
    let (abs, geo) = frame_errors(pred, truth);
    let col = |k: usize| abs.iter().map(|a| a[k]).collect::<Vec<_>>();
    let n = geo.len().max(1) as f64;
    let share = |v: &[f64], lim: f64| v.iter().filter(|&&g| g < lim).count() as f64 / n;
    let max_abs: Vec<f64> = abs.iter().map(|a| a[0].max(a[1]).max(a[2])).collect();
    let mut sorted = geo.clone();
    sorted.sort_by(f64::total_cmp);
    Metrics {
        frames: geo.len(),
        pitch: mean_std(&col(0)),
        yaw: mean_std(&col(1)),
        roll: mean_std(&col(2)),
        geodesic: mean_std(&geo),
        geodesic_median: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
        share_under_5: share(&geo, 5.0),
        share_under_10: share(&geo, 10.0),
        share_under_15: share(&geo, 15.0),
        share_all_angles_under_5: share(&max_abs, 5.0),
        share_all_angles_under_10: share(&max_abs, 10.0),
        share_all_angles_under_15: share(&max_abs, 15.0),
    }
}

/// One value per angle, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PerAngle {
    pub pitch: f64,
    pub roll: f64,
    pub yaw: f64,
}

/// How much of the error is each person's own constant offset. A network that reads a new
/// face's "pose 0" wrongly errs by the same amount on every frame of that person; this is what
/// showed that the head frame fitted on the whole skin could not be read from a frame
/// (docs/experiments.md, "The head frame fit").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerPerson {
    /// Persons (dataset folder and identity) among the frames.
    pub persons: usize,
    /// Mean signed error over all frames.
    pub mean_signed_error: PerAngle,
    /// Mean over persons of |that person's mean signed error|.
    pub mean_abs_bias: PerAngle,
    /// MAE after taking each person's mean signed error away from its frames.
    pub mae_without_bias: PerAngle,
}

/// [`PerPerson`] of predictions `pred` against `truth` (pitch, yaw, roll per frame); `None`
/// with fewer than two persons.
pub fn per_person(meta: &[FrameMeta], pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Option<PerPerson> {
    use std::collections::BTreeMap;
    let mut by: BTreeMap<(u16, u32), ([f64; 3], usize)> = BTreeMap::new();
    for ((m, p), t) in meta.iter().zip(pred).zip(truth) {
        let e = by.entry((m.dataset, m.identity)).or_insert(([0.0; 3], 0));
        for k in 0..3 {
            e.0[k] += p[k] - t[k];
        }
        e.1 += 1;
    }
    if by.len() < 2 {
        return None;
    }
    let bias: BTreeMap<(u16, u32), [f64; 3]> = by
        .iter()
        .map(|(key, (sum, n))| (*key, sum.map(|v| v / *n as f64)))
        .collect();
    let mut without = [0.0; 3];
    for ((m, p), t) in meta.iter().zip(pred).zip(truth) {
        let b = bias[&(m.dataset, m.identity)];
        for k in 0..3 {
            without[k] += (p[k] - t[k] - b[k]).abs();
        }
    }
    let frames = by.values().map(|(_, n)| n).sum::<usize>() as f64;
    let signed: [f64; 3] = std::array::from_fn(|k| by.values().map(|(sum, _)| sum[k]).sum());
    let mut abs_bias = [0.0; 3];
    for b in bias.values() {
        for k in 0..3 {
            abs_bias[k] += b[k].abs() / bias.len() as f64;
        }
    }
    let angles = |v: [f64; 3]| PerAngle {
        pitch: v[0],
        yaw: v[1],
        roll: v[2],
    };
    Some(PerPerson {
        persons: bias.len(),
        mean_signed_error: angles(signed.map(|v| v / frames)),
        mean_abs_bias: angles(abs_bias),
        mae_without_bias: angles(without.map(|v| v / frames)),
    })
}

/// The errors of the frames whose |true yaw| lies in one band. With the project's Euler
/// convention (`Rx(pitch) Ry(yaw) Rz(roll)`) the pitch and roll axes line up as |yaw| nears 90,
/// so the same rotation error reads as ever larger pitch and roll errors, in opposite
/// directions: a set with many profile views scores worse per angle while its geodesic error
/// stays flat (docs/experiments.md). The bands show which of the two a set has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct YawBand {
    /// |yaw| from `lo_deg` (inclusive) to `hi_deg` (exclusive), degrees.
    pub lo_deg: f64,
    pub hi_deg: f64,
    pub frames: usize,
    /// MAE per angle, degrees.
    pub mae: PerAngle,
    /// Mean geodesic error, degrees.
    pub geodesic: f64,
    /// Mean error about the head's own axes, degrees.
    #[serde(default)]
    pub head_axes: Option<HeadAxes>,
}

/// Band edges of [`yaw_bands`], degrees of |yaw|.
pub const YAW_BAND_EDGES: [f64; 4] = [0.0, 30.0, 60.0, 180.0];

/// [`YawBand`]s of predictions `pred` against `truth` (pitch, yaw, roll per frame), empty bands
/// left out. The per-frame errors are computed once, then averaged per band.
pub fn yaw_bands(pred: &[[f64; 3]], truth: &[[f64; 3]]) -> Vec<YawBand> {
    let (abs, geo) = frame_errors(pred, truth);
    let axes = head_axis_errors(pred, truth);
    YAW_BAND_EDGES
        .windows(2)
        .filter_map(|e| {
            let idx: Vec<usize> = (0..truth.len())
                .filter(|&i| (e[0]..e[1]).contains(&truth[i][1].abs()))
                .collect();
            let n = idx.len() as f64;
            let mean = |v: &dyn Fn(usize) -> f64| idx.iter().map(|&i| v(i)).sum::<f64>() / n;
            (!idx.is_empty()).then(|| YawBand {
                lo_deg: e[0],
                hi_deg: e[1],
                frames: idx.len(),
                mae: PerAngle {
                    pitch: mean(&|i| abs[i][0]),
                    yaw: mean(&|i| abs[i][1]),
                    roll: mean(&|i| abs[i][2]),
                },
                geodesic: mean(&|i| geo[i]),
                head_axes: Some(HeadAxes::mean(&axes, idx.iter().copied())),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_person_bias_separates_constant_offsets_from_frame_noise() {
        let meta = |dataset: u16, identity: u32| FrameMeta {
            dataset,
            id: 0,
            identity,
            angles: [0.0; 3],
            center_offset_mm: 0.0,
            ray: [0.0; 2],
        };
        // Person 1 errs +1 in pitch, person 2 -1, each +-0.5 from frame to frame; yaw has no
        // bias; the same identity number in another folder is another person.
        let m = vec![
            meta(0, 1),
            meta(0, 1),
            meta(0, 2),
            meta(0, 2),
            meta(1, 1),
            meta(1, 1),
        ];
        let truth = vec![[10.0, 20.0, 0.0]; 6];
        let pred: Vec<[f64; 3]> = [1.5, 0.5, -0.5, -1.5, 3.5, 2.5]
            .iter()
            .zip([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
            .map(|(dp, dy)| [10.0 + dp, 20.0 + dy, 0.0])
            .collect();
        let p = per_person(&m, &pred, &truth).unwrap();
        assert_eq!(p.persons, 3);
        assert!(
            (p.mean_abs_bias.pitch - (1.0 + 1.0 + 3.0) / 3.0).abs() < 1e-12,
            "{p:?}"
        );
        assert!((p.mae_without_bias.pitch - 0.5).abs() < 1e-12, "{p:?}");
        assert!((p.mean_signed_error.pitch - 1.0).abs() < 1e-12, "{p:?}");
        assert!(p.mean_abs_bias.yaw.abs() < 1e-12 && (p.mae_without_bias.yaw - 1.0).abs() < 1e-12);
        assert!(per_person(&m[..2], &pred[..2], &truth[..2]).is_none());
    }

    #[test]
    fn head_axes_are_the_error_about_the_heads_own_axes() {
        // Frontal: an error of 2 degrees of pitch is 2 degrees of nod.
        let h = HeadAxes::of(&[[2.0, 0.0, 0.0]], &[[0.0, 0.0, 0.0]]);
        assert!(
            (h.nod - 2.0).abs() < 1e-9 && h.turn < 1e-9 && h.tilt < 1e-9,
            "{h:?}"
        );
        // At 80 degrees of yaw a 1 degree tilt of the head (about its own z) reads, in the
        // reported convention R = Rz Ry Rx, as pitch and roll errors of over 5 degrees each;
        // about the head's axes it is still 1 degree of tilt.
        let c = Convention::REPORTED;
        let truth = EulerDeg::new(10.0, 80.0, 5.0);
        let tilted = c.to_matrix(truth) * glam::DMat3::from_rotation_z(1f64.to_radians());
        let p = c.from_matrix(&tilted);
        let (abs, _) = frame_errors(&[p.as_array()], &[truth.as_array()]);
        assert!(
            abs[0][0] > 5.0 && abs[0][2] > 5.0,
            "Euler errors {:?}",
            abs[0]
        );
        let h = HeadAxes::of(&[p.as_array()], &[truth.as_array()]);
        assert!(
            (h.tilt - 1.0).abs() < 1e-6 && h.turn < 1e-6 && h.nod < 1e-6,
            "{h:?}"
        );
    }

    #[test]
    fn yaw_bands_split_by_absolute_yaw() {
        // One frame per band edge case: |yaw| 10 and -20 in the first band, -30 in the second,
        // 75 in the third; the last two err by 2 degrees of pitch, the first two by nothing.
        let truth = vec![
            [0.0, 10.0, 0.0],
            [5.0, -20.0, 0.0],
            [0.0, -30.0, 0.0],
            [0.0, 75.0, 0.0],
        ];
        let mut pred = truth.clone();
        pred[2][0] += 2.0;
        pred[3][0] += 2.0;
        let b = yaw_bands(&pred, &truth);
        assert_eq!(b.len(), 3, "{b:?}");
        assert_eq!(
            b.iter().map(|b| b.frames).collect::<Vec<_>>(),
            vec![2, 1, 1]
        );
        assert_eq!(b[0].mae.pitch, 0.0);
        assert!((b[1].mae.pitch - 2.0).abs() < 1e-12 && (b[2].mae.pitch - 2.0).abs() < 1e-12);
        assert!((b[2].geodesic - 2.0).abs() < 1e-9, "{b:?}");
        assert_eq!((b[2].lo_deg, b[2].hi_deg), (60.0, 180.0));
        // Empty bands are left out.
        assert_eq!(yaw_bands(&pred[..2], &truth[..2]).len(), 1);
    }
}
