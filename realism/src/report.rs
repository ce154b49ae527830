//! Real-versus-synthetic comparison of the realism statistics: per statistic the real mean and
//! range, the synthetic mean, their ratio and a verdict, as a printable table or JSON.

use headpose_core::HeadPose;
use headpose_core::pose::geodesic_deg;
use serde::{Deserialize, Serialize};

use crate::stats::{FrameStats, StatSummary, Summary, summarise};

/// Relative tolerance of the verdict: within 25 % of the real mean is "ok".
pub const TOLERANCE: f64 = 0.25;

/// Statistics that must be exactly 1 on every synthetic frame (hard checks, kinect.md Part 3).
pub const MUST_BE_ONE: [&str; 2] = ["on_table_share", "on_table_share_above_600"];

/// Rows that describe where the head was placed rather than how the sensor behaves: shown and
/// judged (they tell whether the frames were matched in distance), but not counted in
/// [`Report::ok`] / [`Report::off`].
pub const CONTEXT: [&str; 5] = [
    "head_center_z_mm",
    "head_center_u_px",
    "head_center_v_px",
    "head_disk_radius_px",
    "head_disk_pixels",
];

/// Whether a synthetic statistic looks like the real one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Within [`TOLERANCE`] of the real mean, or inside the real range.
    Ok,
    Off,
    /// Undefined on all real or all synthetic frames.
    NoData,
}

impl Verdict {
    pub fn as_str(&self) -> &'static str {
        match self {
            Verdict::Ok => "ok",
            Verdict::Off => "off",
            Verdict::NoData => "no data",
        }
    }
}

/// One statistic of the comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReportRow {
    pub name: String,
    pub real: StatSummary,
    pub synthetic: StatSummary,
    /// synthetic mean / real mean (`None` when the real mean is 0 or a mean is undefined).
    pub ratio: Option<f64>,
    pub verdict: Verdict,
    /// A [`CONTEXT`] row (not counted in the totals).
    pub context: bool,
}

/// The comparison of every statistic, in [`FrameStats::named_values`] order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub real_frames: usize,
    pub synthetic_frames: usize,
    pub tolerance: f64,
    pub rows: Vec<ReportRow>,
    /// Number of statistics (context rows excluded) judged ok / off / without data.
    pub ok: usize,
    pub off: usize,
    pub no_data: usize,
}

/// The verdict of one statistic: "ok" if the synthetic mean is within 25 % of the real mean or
/// inside the real `[min, max]`, else "off". For [`MUST_BE_ONE`] statistics every synthetic frame
/// must be exactly 1 (the synthetic minimum is checked).
pub fn verdict(name: &str, real: &StatSummary, synthetic: &StatSummary) -> Verdict {
    let (Some(rm), Some(sm)) = (real.mean, synthetic.mean) else {
        return Verdict::NoData;
    };
    if MUST_BE_ONE.contains(&name) {
        return if synthetic.min == Some(1.0) {
            Verdict::Ok
        } else {
            Verdict::Off
        };
    }
    let within = (sm - rm).abs() <= TOLERANCE * rm.abs();
    let inside = matches!((real.min, real.max), (Some(lo), Some(hi)) if lo <= sm && sm <= hi);
    if within || inside {
        Verdict::Ok
    } else {
        Verdict::Off
    }
}

/// Summarise both sets of frames and compare them statistic by statistic.
pub fn compare(real: &[FrameStats], synthetic: &[FrameStats]) -> Report {
    Report::from_summaries(&summarise(real), &summarise(synthetic))
}

impl Report {
    /// Compare two summaries (as from [`summarise`]); statistics are matched by name.
    pub fn from_summaries(real: &Summary, synthetic: &Summary) -> Report {
        let rows: Vec<ReportRow> = real
            .stats
            .iter()
            .map(|r| {
                let s = synthetic.get(&r.name).cloned().unwrap_or(StatSummary {
                    name: r.name.clone(),
                    n: 0,
                    mean: None,
                    min: None,
                    max: None,
                });
                let ratio = match (r.mean, s.mean) {
                    (Some(rm), Some(sm)) if rm != 0.0 => Some(sm / rm),
                    _ => None,
                };
                ReportRow {
                    name: r.name.clone(),
                    verdict: verdict(&r.name, r, &s),
                    context: CONTEXT.contains(&r.name.as_str()),
                    real: r.clone(),
                    synthetic: s,
                    ratio,
                }
            })
            .collect();
        let count = |v: Verdict| rows.iter().filter(|r| !r.context && r.verdict == v).count();
        Report {
            real_frames: real.frames,
            synthetic_frames: synthetic.frames,
            tolerance: TOLERANCE,
            ok: count(Verdict::Ok),
            off: count(Verdict::Off),
            no_data: count(Verdict::NoData),
            rows,
        }
    }

    /// Whether no statistic (context rows aside) is off.
    pub fn all_ok(&self) -> bool {
        self.off == 0
    }

    pub fn row(&self, name: &str) -> Option<&ReportRow> {
        self.rows.iter().find(|r| r.name == name)
    }

    /// The statistics judged "off" (context rows aside).
    pub fn off_rows(&self) -> impl Iterator<Item = &ReportRow> {
        self.rows
            .iter()
            .filter(|r| !r.context && r.verdict == Verdict::Off)
    }

    /// A fixed-width text table: statistic, real mean, real range, synthetic mean, ratio, verdict.
    pub fn to_table(&self) -> String {
        let name_w = self
            .rows
            .iter()
            .map(|r| r.name.len())
            .max()
            .unwrap_or(9)
            .max(9);
        let mut out = format!(
            "real: {} frames, synthetic: {} frames; verdict ok = synthetic mean within {:.0} % of \
             the real mean or inside the real range{}\n",
            self.real_frames,
            self.synthetic_frames,
            self.tolerance * 100.0,
            format_args!(
                " ({} must be exactly 1 on every synthetic frame)",
                MUST_BE_ONE.join(", ")
            ),
        );
        out += &format!(
            "{:<name_w$}  {:>10}  {:>23}  {:>10}  {:>7}  {}\n",
            "statistic", "real mean", "real range", "synthetic", "ratio", "verdict"
        );
        out += &format!(
            "{}\n",
            "-".repeat(name_w + 2 + 10 + 2 + 23 + 2 + 10 + 2 + 7 + 2 + 7)
        );
        for r in &self.rows {
            let [mean, range, synth, ratio, verdict] = r.cells(num, "-", 3);
            out += &format!(
                "{:<name_w$}  {mean:>10}  {range:>23}  {synth:>10}  {ratio:>7}  {verdict}\n",
                r.name
            );
        }
        out += &format!(
            "{} ok, {} off, {} without data (context rows not counted)\n",
            self.ok, self.off, self.no_data
        );
        out
    }
}

impl ReportRow {
    /// The row's real mean, real range, synthetic mean, ratio and verdict as printed: numbers by
    /// `num`, `missing` where undefined, the ratio with `ratio_digits` decimals.
    fn cells(&self, num: fn(f64) -> String, missing: &str, ratio_digits: usize) -> [String; 5] {
        let opt = |v: Option<f64>| v.map_or(missing.to_string(), num);
        let range = match (self.real.min, self.real.max) {
            (Some(lo), Some(hi)) => format!("[{}, {}]", num(lo), num(hi)),
            _ => missing.to_string(),
        };
        let verdict = if self.context {
            format!("{} (context)", self.verdict.as_str())
        } else {
            self.verdict.as_str().to_string()
        };
        [
            opt(self.real.mean),
            range,
            opt(self.synthetic.mean),
            self.ratio
                .map_or(missing.to_string(), |x| format!("{x:.ratio_digits$}")),
            verdict,
        ]
    }
}

impl Report {
    /// The same comparison as a Markdown table (as in docs/experiments.md), numbers with
    /// thousands separators: written as `realism.md` beside `realism.json`.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from(
            "| statistic | real mean | real range | synthetic | ratio | verdict |\n\
             |---|---:|---:|---:|---:|---|\n",
        );
        for r in &self.rows {
            let [mean, range, synth, ratio, verdict] = r.cells(md_num, "–", 2);
            out += &format!(
                "| {} | {mean} | {range} | {synth} | {ratio} | {verdict} |\n",
                r.name
            );
        }
        out += &format!(
            "\n{} ok, {} off, {} without data ({} real, {} synthetic frames; context rows not \
             counted)\n",
            self.ok, self.off, self.no_data, self.real_frames, self.synthetic_frames
        );
        out
    }
}

/// A number for the Markdown table: about four significant digits, thousands separated.
fn md_num(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if a >= 1000.0 {
        let digits = format!("{:.0}", a);
        let mut grouped = String::new();
        for (i, c) in digits.chars().enumerate() {
            if i > 0 && (digits.len() - i) % 3 == 0 {
                grouped.push(',');
            }
            grouped.push(c);
        }
        if v < 0.0 {
            format!("-{grouped}")
        } else {
            grouped
        }
    } else if a >= 10.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

/// For each real pose, the index of the synthetic pose closest to it (for montages and for
/// comparing at matched pose and distance), `None` if `synthetic` is empty. The cost is the
/// rotation angle between them (degrees) plus the distance between the head centres in cm
/// (`mm_per_degree = 10`: 1 cm counts like 1 degree).
pub fn match_poses(real: &[HeadPose], synthetic: &[HeadPose]) -> Vec<Option<usize>> {
    const MM_PER_DEGREE: f64 = 10.0;
    real.iter()
        .map(|r| {
            synthetic
                .iter()
                .map(|s| {
                    geodesic_deg(&r.rotation, &s.rotation)
                        + (r.center - s.center).length() / MM_PER_DEGREE
                })
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        })
        .collect()
}

/// A number in about four significant digits, integers without decimals.
fn num(v: f64) -> String {
    let a = v.abs();
    if v == v.trunc() && a < 1e9 {
        format!("{v:.0}")
    } else if a < 0.01 {
        format!("{v:.3e}")
    } else if a < 1.0 {
        format!("{v:.4}")
    } else if a < 100.0 {
        format!("{v:.3}")
    } else if a < 10_000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(mean: f64, min: f64, max: f64) -> StatSummary {
        StatSummary {
            name: "x".into(),
            n: 3,
            mean: Some(mean),
            min: Some(min),
            max: Some(max),
        }
    }

    #[test]
    fn verdict_rules() {
        let real = s(1.0, 0.5, 1.1);
        assert_eq!(
            verdict("x", &real, &s(1.2, 0.0, 0.0)),
            Verdict::Ok,
            "within 25 %"
        );
        assert_eq!(
            verdict("x", &real, &s(0.6, 0.0, 0.0)),
            Verdict::Ok,
            "inside range"
        );
        assert_eq!(verdict("x", &real, &s(1.3, 0.0, 0.0)), Verdict::Off);
        assert_eq!(verdict("x", &real, &s(0.4, 0.0, 0.0)), Verdict::Off);
        let zero = s(0.0, 0.0, 0.0);
        assert_eq!(verdict("x", &zero, &s(0.0, 0.0, 0.0)), Verdict::Ok);
        assert_eq!(verdict("x", &zero, &s(0.1, 0.0, 0.2)), Verdict::Off);
        let one = s(1.0, 1.0, 1.0);
        assert_eq!(
            verdict("on_table_share", &one, &s(1.0, 1.0, 1.0)),
            Verdict::Ok
        );
        assert_eq!(
            verdict("on_table_share", &one, &s(0.9999, 0.9998, 1.0)),
            Verdict::Off,
            "the table check is exact"
        );
        let none = StatSummary {
            mean: None,
            min: None,
            max: None,
            n: 0,
            ..real.clone()
        };
        assert_eq!(verdict("x", &real, &none), Verdict::NoData);
    }

    #[test]
    fn poses_match_the_nearest() {
        use glam::DVec3;
        use headpose_core::EulerDeg;
        let at = |yaw: f64, z: f64| {
            HeadPose::from_euler(EulerDeg::new(0.0, yaw, 0.0), DVec3::new(0.0, 0.0, z))
        };
        let real = [at(10.0, 900.0), at(-30.0, 1200.0)];
        let synth = [
            at(-28.0, 1190.0),
            at(0.0, 900.0),
            at(12.0, 950.0),
            at(11.0, 905.0),
        ];
        assert_eq!(match_poses(&real, &synth), vec![Some(3), Some(0)]);
        assert_eq!(match_poses(&real, &[]), vec![None, None]);
    }

    #[test]
    fn markdown_numbers_group_thousands() {
        assert_eq!(md_num(72467.0), "72,467");
        assert_eq!(md_num(-1234567.4), "-1,234,567");
        assert_eq!(md_num(999.94), "999.9");
        assert_eq!(md_num(65.333), "65.3");
        assert_eq!(md_num(2.6667), "2.667");
        assert_eq!(md_num(0.0235), "0.024");
        assert_eq!(md_num(0.00349), "3.49e-3");
        assert_eq!(md_num(0.0), "0");
    }

    #[test]
    fn markdown_table_has_a_row_per_statistic() {
        let named = |name: &str, mut st: StatSummary| {
            st.name = name.into();
            st
        };
        let real = Summary {
            frames: 3,
            stats: vec![
                named("valid_pixels", s(72467.0, 72129.0, 72690.0)),
                named("hole_pixels", s(510.0, 383.0, 577.0)),
            ],
        };
        let synth = Summary {
            frames: 30,
            stats: vec![
                named("valid_pixels", s(63172.0, 54765.0, 70532.0)),
                named("hole_pixels", s(1360.8, 900.0, 2000.0)),
            ],
        };
        let md = Report::from_summaries(&real, &synth).to_markdown();
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(
            lines[0],
            "| statistic | real mean | real range | synthetic | ratio | verdict |"
        );
        assert_eq!(
            lines[2],
            "| valid_pixels | 72,467 | [72,129, 72,690] | 63,172 | 0.87 | ok |"
        );
        assert_eq!(
            lines[3],
            "| hole_pixels | 510.0 | [383.0, 577.0] | 1,361 | 2.67 | off |"
        );
        assert!(lines[5].starts_with("1 ok, 1 off, 0 without data (3 real, 30 synthetic"));
    }

    #[test]
    fn numbers_print_compactly() {
        assert_eq!(num(72690.0), "72690");
        assert_eq!(num(0.23662109375), "0.2366");
        assert_eq!(num(0.00024), "2.400e-4");
        assert_eq!(num(50.47299), "50.473");
        assert_eq!(num(913.94), "913.9");
    }
}
