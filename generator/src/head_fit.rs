//! Where another head frame sits in ours, measured from a mesh given in that frame.
//!
//! A dataset's labels describe the pose of *its* head frame (Biwi: the centre and axes its
//! templates are modelled in). Poses only mean the same thing as ours once the rigid map between
//! the two frames is known, and guessing it from a few real frames mixes it up with the labels'
//! own errors. This module measures it directly: the ICT narrow face (the surface every sampled
//! person is aligned on, [`IctModel::rigid`]) is fitted to the mesh by point-to-plane ICP, either
//! as the neutral face alone or with the identity basis fitted too (so that the face's shape, not
//! its frame, absorbs the differences between the person and the ICT mean), the fitted person
//! being aligned to the neutral on the narrow face exactly as [`IctModel::sample_person`] does.

use glam::{DMat3, DVec3, Vec3};

use crate::ict::IctModel;
use crate::mesh::Mesh;

/// The result of [`fit_frame`]: `p_ours = rotation * p_mesh + offset` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameFit {
    pub rotation: DMat3,
    /// Where the mesh frame's origin lies in our head frame (mm).
    pub offset: DVec3,
    /// Median and 90th percentile of the point-to-plane distances of the matched narrow-face
    /// vertices (mm), and the share of narrow-face vertices matched.
    pub median_mm: f64,
    pub p90_mm: f64,
    pub matched: f64,
    pub iterations: usize,
}

/// Options of [`fit_frame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// First guess of `p_mesh = r0 * p_ours + t0`, as (rotation, translation).
    pub initial: (DMat3, DVec3),
    /// Fit the identity weights too (ridge-regularised), else the neutral face alone.
    pub identity: bool,
    /// Matches farther than this (mm) are left out.
    pub max_distance_mm: f64,
    pub iterations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            initial: (DMat3::IDENTITY, DVec3::ZERO),
            identity: true,
            max_distance_mm: 15.0,
            iterations: 60,
        }
    }
}

/// Fit the ICT narrow face into `mesh` (coordinates in mm in the frame to measure) and return
/// the rigid map from that frame into ours.
pub fn fit_frame(mesh: &Mesh, ict: &IctModel, opts: &FitOptions) -> FrameFit {
    let target = Target::new(mesh);
    let mut weights = vec![0.0f64; ict.identities.len()];
    let mut person = aligned_person(ict, &weights);
    let (mut r, mut t) = opts.initial;
    let mut last = Matches::default();
    for it in 0..opts.iterations {
        // A shrinking gate: far matches first pull the face into place, then only close ones
        // (the rest of the person's face differs from the ICT shape) decide its frame.
        let gate = (opts.max_distance_mm * (1.0 - it as f64 / opts.iterations as f64)).max(4.0);
        let m = target.matches(
            &person,
            &ict.rigid,
            r,
            t,
            gate.max(opts.max_distance_mm * 0.3),
        );
        let (dr, dt) = point_to_plane_step(&m);
        r = dr * r;
        t = dr * t + dt;
        if opts.identity && it >= 5 && it % 5 == 0 {
            let m = target.matches(&person, &ict.rigid, r, t, gate);
            weights = fit_identity(ict, &m, r, &weights);
            person = aligned_person(ict, &weights);
        }
        last = m;
    }
    let final_m = target.matches(
        &person,
        &ict.rigid,
        r,
        t,
        4.0f64.max(opts.max_distance_mm * 0.3),
    );
    if !final_m.pairs.is_empty() {
        last = final_m;
    }
    let mut d: Vec<f64> = last.pairs.iter().map(|p| p.residual().abs()).collect();
    d.sort_by(f64::total_cmp);
    let pct = |q: f64| {
        d.get(((d.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    // p_mesh = r p_ours + t  =>  p_ours = r^T p_mesh - r^T t.
    FrameFit {
        rotation: r.transpose(),
        offset: -(r.transpose() * t),
        median_mm: pct(0.5),
        p90_mm: pct(0.9),
        matched: last.pairs.len() as f64 / ict.rigid.len().max(1) as f64,
        iterations: opts.iterations,
    }
}

/// A first guess of [`FitOptions::initial`] for a mesh whose axes are roughly ours: no
/// rotation, and the mesh's most forward vertex (its nose tip) on the neutral's.
pub fn initial_guess(mesh: &Mesh, ict: &IctModel) -> (DMat3, DVec3) {
    let front = |pts: &mut dyn Iterator<Item = Vec3>| {
        pts.min_by(|a, b| a.z.total_cmp(&b.z))
            .map(|p| p.as_dvec3())
            .unwrap_or_default()
    };
    let nose_mesh = front(&mut mesh.positions.iter().copied());
    let nose_ours = front(&mut ict.rigid.iter().map(|&i| ict.neutral.positions[i as usize]));
    (DMat3::IDENTITY, nose_mesh - nose_ours)
}

impl FrameFit {
    /// The fit in words: rotation (axis-angle and its angles), offset, residuals.
    pub fn describe(&self) -> String {
        let v = headpose_core::pose::rotation_vector_deg(&self.rotation);
        let e = headpose_core::Convention::Biwi.from_matrix(&self.rotation);
        format!(
            "p_head = R p_mesh + t\n\
             rotation: {:.2} deg about ({:.3}, {:.3}, {:.3}); rotation vector ({:.2}, {:.2}, \
             {:.2}) deg; pitch {:.2}, yaw {:.2}, roll {:.2} deg (R = Rz Ry Rx)\n\
             offset t (the mesh origin in the head frame): ({:.1}, {:.1}, {:.1}) mm\n\
             fit: {:.0} % of the narrow face matched, point-to-plane distance median {:.2} mm, \
             90th percentile {:.2} mm",
            v.length(),
            v.normalize_or_zero().x,
            v.normalize_or_zero().y,
            v.normalize_or_zero().z,
            v.x,
            v.y,
            v.z,
            e.pitch,
            e.yaw,
            e.roll,
            self.offset.x,
            self.offset.y,
            self.offset.z,
            100.0 * self.matched,
            self.median_mm,
            self.p90_mm,
        )
    }

    /// The fit as a `head_frame.json` (the format of `meshes/foreign/*/head_frame.json`:
    /// `mesh_to_head` a row-major 4x4 in mm).
    pub fn head_frame_json(&self, mesh: &std::path::Path) -> serde_json::Value {
        let r = headpose_core::pose::rows(&self.rotation);
        let t = self.offset.to_array();
        let m: Vec<[f64; 4]> = (0..3)
            .map(|i| [r[i][0], r[i][1], r[i][2], t[i]])
            .chain(std::iter::once([0.0, 0.0, 0.0, 1.0]))
            .collect();
        serde_json::json!({
            "mesh_files": [mesh.file_name().map(|n| n.to_string_lossy().to_string())],
            "mesh_to_head": m,
            "head_frame": "origin = eyeball-centre midpoint, mm, +x subject's left, +y chin, \
                           +z back of head; frontal face looks along -z",
            "method": "gen head-frame: point-to-plane ICP of the ICT FaceKit narrow face \
                       (identity shape fitted too unless --rigid-only) into the mesh; rigid",
            "fit_median_mm": self.median_mm,
            "fit_p90_mm": self.p90_mm,
            "fit_matched": self.matched,
        })
    }
}

/// The person of identity `weights`, placed in the head frame as a drawn person is.
fn aligned_person(ict: &IctModel, weights: &[f64]) -> Vec<Vec3> {
    let mut out = ict.neutral.positions.clone();
    for (w, id) in weights.iter().zip(&ict.identities) {
        if *w != 0.0 {
            for (o, d) in out.iter_mut().zip(id) {
                *o += *d * *w as f32;
            }
        }
    }
    ict.align_to_head_frame(&mut out);
    out
}

/// Ridge fit of the identity weights to the current matches (rotation `r` fixed): each match
/// wants `(r (q + sum_k w_k d_k) + t - p) . n = 0`; the prior keeps weights near N(0, 1).
fn fit_identity(ict: &IctModel, m: &Matches, r: DMat3, w0: &[f64]) -> Vec<f64> {
    let k = ict.identities.len();
    if k == 0 || m.pairs.len() < 10 * k {
        return w0.to_vec();
    }
    let mut a = vec![0.0f64; k * k];
    let mut b = vec![0.0f64; k];
    let mut jac = vec![0.0f64; k];
    for p in &m.pairs {
        // The residual at the current weights, linear in their change.
        let res = p.residual();
        for (j, id) in ict.identities.iter().enumerate() {
            jac[j] = (r * id[p.source as usize].as_dvec3()).dot(p.normal);
        }
        for i in 0..k {
            b[i] -= jac[i] * res;
            for j in 0..k {
                a[i * k + j] += jac[i] * jac[j];
            }
        }
    }
    // Ridge towards zero weights in units of the matches' count (one mm^2 per unit weight^2
    // per match would over-smooth; a hundredth lets the shape follow the mesh).
    let lambda = 0.05 * m.pairs.len() as f64;
    for i in 0..k {
        a[i * k + i] += lambda;
        b[i] -= lambda * w0[i];
    }
    match solve(a, b, k) {
        Some(dw) => w0
            .iter()
            .zip(dw)
            .map(|(w, d)| (w + d).clamp(-3.0, 3.0))
            .collect(),
        None => w0.to_vec(),
    }
}

/// One match: a narrow-face vertex (placed in the mesh frame) and the plane of its nearest
/// mesh vertex.
#[derive(Debug, Clone, Copy)]
struct Pair {
    source: u32,
    placed: DVec3,
    point: DVec3,
    normal: DVec3,
}

impl Pair {
    fn residual(&self) -> f64 {
        (self.placed - self.point).dot(self.normal)
    }
}

#[derive(Debug, Clone, Default)]
struct Matches {
    pairs: Vec<Pair>,
}

/// The Gauss-Newton step of the point-to-plane distance, as a rotation and translation applied
/// after the current placement.
fn point_to_plane_step(m: &Matches) -> (DMat3, DVec3) {
    let mut a = vec![0.0f64; 36];
    let mut b = vec![0.0f64; 6];
    for p in &m.pairs {
        let c = p.placed.cross(p.normal);
        let j = [c.x, c.y, c.z, p.normal.x, p.normal.y, p.normal.z];
        let r = p.residual();
        for i in 0..6 {
            b[i] -= j[i] * r;
            for k in 0..6 {
                a[i * 6 + k] += j[i] * j[k];
            }
        }
    }
    match solve(a, b, 6) {
        Some(x) => {
            let w = DVec3::new(x[0], x[1], x[2]);
            let rot = if w.length() > 0.0 {
                DMat3::from_axis_angle(w.normalize(), w.length())
            } else {
                DMat3::IDENTITY
            };
            (rot, DVec3::new(x[3], x[4], x[5]))
        }
        None => (DMat3::IDENTITY, DVec3::ZERO),
    }
}

/// Solve the symmetric positive system `a x = b` (`n x n`, row-major) by Cholesky; `None` if it
/// is not positive definite.
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if d <= 1e-12 {
            return None;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    Some(b)
}

/// The mesh's vertices with area-weighted normals, in a uniform grid for nearest-vertex look-ups.
struct Target {
    points: Vec<DVec3>,
    normals: Vec<DVec3>,
    cell: f64,
    lo: DVec3,
    dims: [usize; 3],
    /// Start of each cell's run in `order` (prefix sums), and the vertex indices by cell.
    start: Vec<u32>,
    order: Vec<u32>,
}

impl Target {
    fn new(mesh: &Mesh) -> Target {
        let points: Vec<DVec3> = mesh.positions.iter().map(|p| p.as_dvec3()).collect();
        let mut normals = vec![DVec3::ZERO; points.len()];
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| points[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                normals[i as usize] += n;
            }
        }
        normals.iter_mut().for_each(|n| *n = n.normalize_or_zero());
        let cell = 8.0;
        let (lo, hi) = points.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let dims = ((hi - lo) / cell)
            .floor()
            .as_uvec3()
            .to_array()
            .map(|d| d as usize + 1);
        let ncell = dims[0] * dims[1] * dims[2];
        let key = |p: DVec3| {
            let g = ((p - lo) / cell).floor().as_uvec3();
            (g.z as usize * dims[1] + g.y as usize) * dims[0] + g.x as usize
        };
        let mut count = vec![0u32; ncell + 1];
        for p in &points {
            count[key(*p) + 1] += 1;
        }
        for i in 0..ncell {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; points.len()];
        for (i, p) in points.iter().enumerate() {
            let k = key(*p);
            order[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        Target {
            points,
            normals,
            cell,
            lo,
            dims,
            start: count,
            order,
        }
    }

    /// The nearest mesh vertex within `max` mm of `p`.
    fn nearest(&self, p: DVec3, max: f64) -> Option<usize> {
        let g = (p - self.lo) / self.cell;
        let reach = (max / self.cell).ceil() as i64;
        let (gx, gy, gz) = (g.x.floor() as i64, g.y.floor() as i64, g.z.floor() as i64);
        let mut best = (max * max, None);
        for z in gz - reach..=gz + reach {
            for y in gy - reach..=gy + reach {
                for x in gx - reach..=gx + reach {
                    let [dx, dy, dz] = self.dims.map(|d| d as i64);
                    if x < 0 || y < 0 || z < 0 || x >= dx || y >= dy || z >= dz {
                        continue;
                    }
                    let k = ((z * dy + y) * dx + x) as usize;
                    for &i in &self.order[self.start[k] as usize..self.start[k + 1] as usize] {
                        let d = self.points[i as usize].distance_squared(p);
                        if d < best.0 {
                            best = (d, Some(i as usize));
                        }
                    }
                }
            }
        }
        best.1
    }

    /// Matches of the narrow-face vertices of `person` placed by `p_mesh = r q + t`: the nearest
    /// mesh vertex within `max` mm whose normal faces the same way.
    fn matches(&self, person: &[Vec3], rigid: &[u32], r: DMat3, t: DVec3, max: f64) -> Matches {
        let pairs = rigid
            .iter()
            .filter_map(|&i| {
                let placed = r * person[i as usize].as_dvec3() + t;
                let j = self.nearest(placed, max)?;
                let normal = self.normals[j];
                (normal != DVec3::ZERO).then_some(Pair {
                    source: i,
                    placed,
                    point: self.points[j],
                    normal,
                })
            })
            .collect();
        Matches { pairs }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        let a = vec![4.0, 1.0, 0.0, 1.0, 3.0, 1.0, 0.0, 1.0, 2.0];
        let x = [1.0, -2.0, 0.5];
        let b: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[i * 3 + j] * x[j]).sum())
            .collect();
        let got = solve(a, b, 3).unwrap();
        for (g, w) in got.iter().zip(x) {
            assert!((g - w).abs() < 1e-12, "{got:?}");
        }
        assert!(solve(vec![1.0, 2.0, 2.0, 1.0], vec![0.0, 0.0], 2).is_none());
    }
}
