//! The head frame, head pose and Euler-angle conventions.
//!
//! **Head frame** (defined once, used by every mesh source): origin at the midpoint between the
//! eyeball centres, millimetres, axes chosen so that a head seen frontally by the camera has the
//! identity rotation: +x towards the subject's left (image right), +y towards the chin (image down),
//! +z from the face towards the back of the head. The face therefore looks along -z, and a frontal
//! face looks into the camera.
//!
//! **Pose**: a rotation `R` and centre `c` with `p_cam = R p_head + c`, exactly as Biwi's
//! `pose.txt` (rows of `R`, then `c`), so the face direction in the camera frame is `-R[:, 2]`.
//!
//! **Euler convention of the project** ([`Convention::Fanelli`], Biwi `pose.bin`):
//! `R = Rx(pitch) * Ry(yaw) * Rz(roll)`, degrees, active right-handed rotations about the camera
//! axes. Negative pitch looks up, positive yaw turns the face towards image-left (the subject's
//! right), positive roll tilts the head clockwise in the image. The other conventions found in
//! the literature are available for comparison (datasets.md 1.7).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// Pitch, yaw and roll in degrees, meaningful only together with a [`Convention`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EulerDeg {
    pub pitch: f64,
    pub yaw: f64,
    pub roll: f64,
}

impl EulerDeg {
    pub const fn new(pitch: f64, yaw: f64, roll: f64) -> Self {
        EulerDeg { pitch, yaw, roll }
    }
    pub fn as_array(&self) -> [f64; 3] {
        [self.pitch, self.yaw, self.roll]
    }

    /// The pose of the mirror image (the depth image flipped left-right, and the head with it:
    /// `S R S` with `S = diag(-1, 1, 1)` in both frames), under [`Convention::PROJECT`]:
    /// rotations about x keep their sign, those about y and z change it, whatever their order.
    pub fn mirrored(&self) -> EulerDeg {
        EulerDeg::new(self.pitch, -self.yaw, -self.roll)
    }
}

/// Euler-angle conventions in use for Biwi-style labels (datasets.md 1.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Convention {
    /// The project's convention, Fanelli's `pose.bin`: `M = Rx(pitch) Ry(yaw) Rz(roll)`.
    Fanelli,
    /// deep-head-pose / Hopenet / FSA-Net on `pose.txt` rows: `M = Rx(-pitch) Ry(yaw) Rz(roll)`.
    DeepHeadPose,
    /// The older deep-head-pose revision (no transpose): `M = Rz(roll) Ry(yaw) Rx(-pitch)`.
    DeepHeadPoseOld,
}

impl Convention {
    /// The convention of every label this project writes.
    pub const PROJECT: Convention = Convention::Fanelli;

    pub fn describe(&self) -> &'static str {
        match self {
            Convention::Fanelli => {
                "fanelli: R = Rx(pitch) Ry(yaw) Rz(roll), degrees, p_cam = R p_head + c (Biwi pose.bin)"
            }
            Convention::DeepHeadPose => {
                "deep-head-pose: R = Rx(-pitch) Ry(yaw) Rz(roll), degrees (Hopenet, FSA-Net on pose.txt)"
            }
            Convention::DeepHeadPoseOld => {
                "deep-head-pose-old: R = Rz(roll) Ry(yaw) Rx(-pitch), degrees"
            }
        }
    }

    /// Rotation matrix of the given angles under this convention.
    pub fn to_matrix(&self, e: EulerDeg) -> DMat3 {
        let (p, y, r) = (
            e.pitch.to_radians(),
            e.yaw.to_radians(),
            e.roll.to_radians(),
        );
        match self {
            Convention::Fanelli => rx(p) * ry(y) * rz(r),
            Convention::DeepHeadPose => rx(-p) * ry(y) * rz(r),
            Convention::DeepHeadPoseOld => rz(r) * ry(y) * rx(-p),
        }
    }

    /// Angles of a rotation matrix under this convention (the principal solution, |yaw| <= 90).
    pub fn from_matrix(&self, m: &DMat3) -> EulerDeg {
        // glam is column-major: m.col(j)[i] is M_ij.
        let at = |i: usize, j: usize| m.col(j)[i];
        let (p, y, r) = match self {
            Convention::Fanelli => (
                (-at(1, 2)).atan2(at(2, 2)),
                at(0, 2).clamp(-1.0, 1.0).asin(),
                (-at(0, 1)).atan2(at(0, 0)),
            ),
            Convention::DeepHeadPose => (
                at(1, 2).atan2(at(2, 2)),
                at(0, 2).clamp(-1.0, 1.0).asin(),
                (-at(0, 1)).atan2(at(0, 0)),
            ),
            Convention::DeepHeadPoseOld => (
                -at(2, 1).atan2(at(2, 2)),
                (-at(2, 0)).atan2(at(2, 1).hypot(at(2, 2))),
                at(1, 0).atan2(at(0, 0)),
            ),
        };
        EulerDeg::new(p.to_degrees(), y.to_degrees(), r.to_degrees())
    }

    /// Re-express angles of this convention in another one (through the matrix).
    pub fn convert(&self, e: EulerDeg, to: Convention) -> EulerDeg {
        to.from_matrix(&self.to_matrix(e))
    }
}

fn rx(a: f64) -> DMat3 {
    DMat3::from_rotation_x(a)
}
fn ry(a: f64) -> DMat3 {
    DMat3::from_rotation_y(a)
}
fn rz(a: f64) -> DMat3 {
    DMat3::from_rotation_z(a)
}

/// Biwi's head centre in the project's head frame (mm; origin the midpoint of the eyeball
/// centres, y down, z from the face to the back of the head). Biwi's ground truth puts its centre
/// lower on the face and deeper than our origin: rendered at the three fixture frames' labelled
/// poses, ICT heads match the real depth best with the rotation as labelled and the face 26-27 px
/// (41-43 mm) higher in the image and ~12 mm nearer (`scripts/frame_offset.py`, one subject).
/// Biwi labels are moved to our origin when read and back when written, so crops of real and
/// generated frames centre on the same point of the head.
pub const BIWI_CENTRE_IN_HEAD_FRAME: DVec3 = DVec3::new(0.0, 42.0, 12.0);

/// A rigid head pose: `p_cam = rotation * p_head + center` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadPose {
    pub rotation: DMat3,
    pub center: DVec3,
}

impl HeadPose {
    pub fn from_euler(e: EulerDeg, center: DVec3) -> Self {
        HeadPose {
            rotation: Convention::PROJECT.to_matrix(e),
            center,
        }
    }
    pub fn euler(&self) -> EulerDeg {
        Convention::PROJECT.from_matrix(&self.rotation)
    }
    pub fn head_to_camera(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.center
    }
    /// Unit vector the face looks along, in the camera frame.
    pub fn face_direction(&self) -> DVec3 {
        -self.rotation.col(2)
    }
    /// Rows of the rotation, as in `pose.txt`.
    pub fn rotation_rows(&self) -> [[f64; 3]; 3] {
        rows(&self.rotation)
    }
    /// The same pose with its centre moved to the head-frame point `p` (mm): rotation kept,
    /// centre `R p + c`. `recentred(-p)` undoes `recentred(p)`.
    pub fn recentred(&self, p: DVec3) -> HeadPose {
        HeadPose {
            rotation: self.rotation,
            center: self.head_to_camera(p),
        }
    }
    /// A Biwi ground-truth pose (centre: Biwi's head centre) as a project pose (centre: the
    /// head-frame origin).
    pub fn from_biwi_centre(&self) -> HeadPose {
        self.recentred(-BIWI_CENTRE_IN_HEAD_FRAME)
    }
    /// A project pose as Biwi's ground truth would give it (centre: Biwi's head centre).
    pub fn to_biwi_centre(&self) -> HeadPose {
        self.recentred(BIWI_CENTRE_IN_HEAD_FRAME)
    }
}

/// Rows of a matrix (glam stores columns).
pub fn rows(m: &DMat3) -> [[f64; 3]; 3] {
    let t = m.transpose();
    [
        t.x_axis.to_array(),
        t.y_axis.to_array(),
        t.z_axis.to_array(),
    ]
}

/// Matrix from rows.
pub fn from_rows(r: &[[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(r).transpose()
}

/// Rotation vector (axis times angle, degrees) of a rotation matrix: a parametrisation with no
/// gimbal lock below 180 degrees, whose components near the identity are the project's
/// (pitch, yaw, roll) ([`Convention::PROJECT`] rotates about x, y, z). Mirroring the image maps
/// it as it maps those angles, `(x, -y, -z)`.
pub fn rotation_vector_deg(m: &DMat3) -> DVec3 {
    let q = glam::DQuat::from_mat3(m).normalize();
    // q and -q are the same rotation; w >= 0 is the one whose angle is at most 180 degrees.
    let q = if q.w < 0.0 { -q } else { q };
    q.to_scaled_axis() * 180.0 / std::f64::consts::PI
}

/// The rotation of a rotation vector in degrees (the inverse of [`rotation_vector_deg`]).
pub fn from_rotation_vector_deg(v: DVec3) -> DMat3 {
    DMat3::from_quat(glam::DQuat::from_scaled_axis(
        v * std::f64::consts::PI / 180.0,
    ))
}

/// Geodesic distance between two rotations, degrees: the angle of `a^T b`.
pub fn geodesic_deg(a: &DMat3, b: &DMat3) -> f64 {
    // atan2 of sine and cosine stays accurate near 0, where acos of the trace loses half the digits.
    let m = a.transpose() * *b;
    let at = |i: usize, j: usize| m.col(j)[i];
    let cos = (at(0, 0) + at(1, 1) + at(2, 2) - 1.0) / 2.0;
    let sin = DVec3::new(
        at(2, 1) - at(1, 2),
        at(0, 2) - at(2, 0),
        at(1, 0) - at(0, 1),
    )
    .length()
        / 2.0;
    sin.atan2(cos).to_degrees()
}

/// How far a matrix is from a rotation: max |M^T M - I| entry, and its determinant.
pub fn orthonormality_error(m: &DMat3) -> (f64, f64) {
    let d = m.transpose() * *m - DMat3::IDENTITY;
    let e = d
        .to_cols_array()
        .iter()
        .fold(0.0f64, |acc, v| acc.max(v.abs()));
    (e, m.determinant())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const ALL: [Convention; 3] = [
        Convention::Fanelli,
        Convention::DeepHeadPose,
        Convention::DeepHeadPoseOld,
    ];

    fn close(a: EulerDeg, b: EulerDeg, tol: f64) -> bool {
        (a.pitch - b.pitch).abs() < tol
            && (a.yaw - b.yaw).abs() < tol
            && (a.roll - b.roll).abs() < tol
    }

    #[test]
    fn biwi_pose_txt_vector_under_each_convention() {
        // datasets.md 1.5 / 1.7: seq 12 frame 00003.
        let m = from_rows(&[
            [0.980639, 0.109899, 0.162077],
            [-0.11023, 0.993882, -0.00697376],
            [-0.161851, -0.011027, 0.986754],
        ]);
        let a = Convention::DeepHeadPose.from_matrix(&m);
        let b = Convention::Fanelli.from_matrix(&m);
        let c = Convention::DeepHeadPoseOld.from_matrix(&m);
        assert!(
            close(a, EulerDeg::new(-0.405, 9.327, -6.394), 2e-3),
            "{a:?}"
        );
        assert!(close(b, EulerDeg::new(0.405, 9.327, -6.394), 2e-3), "{b:?}");
        assert!(close(c, EulerDeg::new(0.640, 9.314, -6.413), 2e-3), "{c:?}");
    }

    #[test]
    fn fixture_pose_bin_vectors() {
        // datasets.md 4.2: R = Rx Ry Rz of the pose.bin angles, then read under A and C.
        let cases = [
            (
                (-26.455, 19.148, 6.157),
                (0.939, -0.101, 0.328),
                (25.941, 19.862, -3.002),
            ),
            (
                (-18.969, 7.379, -2.820),
                (0.991, 0.049, 0.128),
                (19.420, 6.046, -5.090),
            ),
            (
                (-12.501, 3.284, -3.700),
                (0.996, 0.064, 0.057),
                (12.698, 2.398, -4.327),
            ),
        ];
        for ((p, y, r), row0, (cp, cy, cr)) in cases {
            let e = EulerDeg::new(p, y, r);
            let m = Convention::Fanelli.to_matrix(e);
            let got = rows(&m)[0];
            for (g, w) in got.iter().zip([row0.0, row0.1, row0.2]) {
                assert!((g - w).abs() < 6e-4, "{got:?}");
            }
            let a = Convention::DeepHeadPose.from_matrix(&m);
            assert!(close(a, EulerDeg::new(-p, y, r), 1e-9));
            let c = Convention::DeepHeadPoseOld.from_matrix(&m);
            assert!(close(c, EulerDeg::new(cp, cy, cr), 2e-3), "{c:?}");
        }
    }

    #[test]
    fn frontal_face_looks_at_the_camera_and_negative_pitch_looks_up() {
        let front = HeadPose::from_euler(EulerDeg::default(), DVec3::new(0.0, 0.0, 1000.0));
        assert!((front.face_direction() - DVec3::new(0.0, 0.0, -1.0)).length() < 1e-12);
        let up = HeadPose::from_euler(EulerDeg::new(-30.0, 0.0, 0.0), DVec3::ZERO);
        assert!(up.face_direction().y < -0.49, "camera y points down");
        let right = HeadPose::from_euler(EulerDeg::new(0.0, 30.0, 0.0), DVec3::ZERO);
        assert!(
            right.face_direction().x < -0.49,
            "positive yaw turns to image-left"
        );
    }

    #[test]
    fn rotation_vector_of_one_angle_is_that_angle() {
        for (e, want) in [
            (EulerDeg::new(20.0, 0.0, 0.0), DVec3::new(20.0, 0.0, 0.0)),
            (EulerDeg::new(0.0, -70.0, 0.0), DVec3::new(0.0, -70.0, 0.0)),
            (EulerDeg::new(0.0, 0.0, 45.0), DVec3::new(0.0, 0.0, 45.0)),
        ] {
            let v = rotation_vector_deg(&Convention::PROJECT.to_matrix(e));
            assert!((v - want).length() < 1e-9, "{e:?}: {v}");
        }
    }

    proptest! {
        /// Biwi's centre and ours are the same rigid point of the head in every pose: the
        /// conversion round-trips, keeps the rotation, and moves the centre by the offset's length.
        #[test]
        fn biwi_centre_conversion_is_rigid_and_round_trips(
            p in -89.0f64..89.0, y in -89.0f64..89.0, r in -179.0f64..179.0,
            cx in -300.0f64..300.0, cy in -300.0f64..300.0, cz in 400.0f64..2000.0,
        ) {
            let ours = HeadPose::from_euler(EulerDeg::new(p, y, r), DVec3::new(cx, cy, cz));
            let biwi = ours.to_biwi_centre();
            prop_assert_eq!(biwi.rotation, ours.rotation);
            let moved = (biwi.center - ours.center).length();
            prop_assert!((moved - BIWI_CENTRE_IN_HEAD_FRAME.length()).abs() < 1e-9);
            prop_assert!((biwi.center - ours.head_to_camera(BIWI_CENTRE_IN_HEAD_FRAME)).length() < 1e-9);
            prop_assert!((biwi.from_biwi_centre().center - ours.center).length() < 1e-9);
        }

        #[test]
        fn rotation_vector_round_trips_and_mirrors_like_the_angles(
            p in -89.0f64..89.0, y in -89.0f64..89.0, r in -90.0f64..90.0,
        ) {
            let e = EulerDeg::new(p, y, r);
            let m = Convention::PROJECT.to_matrix(e);
            let v = rotation_vector_deg(&m);
            prop_assert!(v.length() < 180.0);
            prop_assert!(geodesic_deg(&m, &from_rotation_vector_deg(v)) < 1e-9);
            let mv = rotation_vector_deg(&Convention::PROJECT.to_matrix(e.mirrored()));
            prop_assert!((mv - DVec3::new(v.x, -v.y, -v.z)).length() < 1e-9);
        }

        #[test]
        fn mirrored_angles_are_the_mirrored_rotation(
            p in -89.0f64..89.0, y in -89.0f64..89.0, r in -179.0f64..179.0,
        ) {
            let e = EulerDeg::new(p, y, r);
            let s = DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
            let want = s * Convention::PROJECT.to_matrix(e) * s;
            let got = Convention::PROJECT.to_matrix(e.mirrored());
            prop_assert!(geodesic_deg(&want, &got) < 1e-9);
        }

        #[test]
        fn angles_matrix_round_trip(p in -89.0f64..89.0, y in -89.0f64..89.0, r in -179.0f64..179.0) {
            for conv in ALL {
                let e = EulerDeg::new(p, y, r);
                let m = conv.to_matrix(e);
                let (err, det) = orthonormality_error(&m);
                prop_assert!(err < 1e-12 && (det - 1.0).abs() < 1e-12);
                let back = conv.from_matrix(&m);
                prop_assert!(close(back, e, 1e-7), "{conv:?} {e:?} -> {back:?}");
                prop_assert!(geodesic_deg(&m, &conv.to_matrix(back)) < 1e-6);
            }
        }

        #[test]
        fn conversions_preserve_the_rotation(p in -80.0f64..80.0, y in -80.0f64..80.0, r in -80.0f64..80.0) {
            let e = EulerDeg::new(p, y, r);
            for from in ALL {
                for to in ALL {
                    let there = from.convert(e, to);
                    prop_assert!(geodesic_deg(&from.to_matrix(e), &to.to_matrix(there)) < 1e-6);
                    // And back again.
                    prop_assert!(close(to.convert(there, from), e, 1e-6));
                }
            }
        }

        #[test]
        fn geodesic_of_single_axis_rotation_is_its_angle(a in -179.0f64..179.0) {
            let m = Convention::PROJECT.to_matrix(EulerDeg::new(0.0, a, 0.0));
            prop_assert!((geodesic_deg(&DMat3::IDENTITY, &m) - a.abs()).abs() < 1e-6);
        }
    }
}
