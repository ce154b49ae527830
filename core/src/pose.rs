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
//! The matrix is the authority; angles are a way of showing it.
//!
//! **Angles shown to users** ([`Convention::REPORTED`], [`Convention::Biwi`]): Biwi's official
//! convention `R = Rz(roll) Ry(yaw) Rx(pitch)`, degrees, the one every published Biwi table is
//! computed in (datasets.md 1.6-1.7). Labels, `pose.bin` files, eval tables, reports and
//! predictions all use it.
//!
//! **Angles inside** ([`Convention::PROJECT`], [`Convention::Fanelli`]): the generator samples
//! poses as, and the networks regress, the angles of `R = Rx(pitch) Ry(yaw) Rz(roll)`. The two
//! agree to first order (negative pitch looks up, positive yaw turns the face towards
//! image-left, positive roll tilts the head clockwise in the image) and differ at second order
//! (12 degrees of roll at pitch -20, yaw 33). This one is kept inside because seeded datasets and
//! trained networks are defined by it; the two meet only through the matrix.
//!
//! **Biwi's head frame** is not ours: its origin (the centre its labels give) and axes are
//! related to ours by [`biwi_head_frame`], measured from Biwi's own template mesh.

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
    /// Biwi's official labels (`db_annotations` `pose.bin`, every published Biwi table):
    /// `M = Rz(roll) Ry(yaw) Rx(pitch)`, M the rows of `pose.txt`.
    Biwi,
    /// Fanelli's demo package `pose.bin`, and the generator's sampling and the networks'
    /// target: `M = Rx(pitch) Ry(yaw) Rz(roll)`.
    Fanelli,
    /// deep-head-pose / Hopenet / FSA-Net on `pose.txt` rows: `M = Rx(-pitch) Ry(yaw) Rz(roll)`.
    DeepHeadPose,
    /// The older deep-head-pose revision (no transpose): `M = Rz(roll) Ry(yaw) Rx(-pitch)`.
    DeepHeadPoseOld,
}

impl Convention {
    /// The angles the generator samples and the networks regress (see the module notes).
    pub const PROJECT: Convention = Convention::Fanelli;
    /// The convention of every angle the project shows or writes: labels, `pose.bin`, tables,
    /// reports, predictions.
    pub const REPORTED: Convention = Convention::Biwi;

    pub fn describe(&self) -> &'static str {
        match self {
            Convention::Biwi => {
                "biwi: R = Rz(roll) Ry(yaw) Rx(pitch), degrees, p_cam = R p_head + c (Biwi's \
                 official labels)"
            }
            Convention::Fanelli => {
                "fanelli: R = Rx(pitch) Ry(yaw) Rz(roll), degrees, p_cam = R p_head + c (Fanelli's \
                 demo pose.bin)"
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
            Convention::Biwi => rz(r) * ry(y) * rx(p),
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
            Convention::Biwi => (
                at(2, 1).atan2(at(2, 2)),
                (-at(2, 0)).clamp(-1.0, 1.0).asin(),
                at(1, 0).atan2(at(0, 0)),
            ),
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

/// A rigid map from another head frame into ours: `p_ours = rotation * p_other + offset` (mm),
/// `offset` being where the other frame's origin lies in ours.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameMap {
    pub rotation: DMat3,
    pub offset: DVec3,
}

impl FrameMap {
    /// The pose of our head frame, given the pose `other` of the mapped frame
    /// (`p_cam = M p_other + c`): `R = M Q^T`, `c' = c - R b`.
    pub fn to_ours(&self, other: &HeadPose) -> HeadPose {
        let rotation = other.rotation * self.rotation.transpose();
        HeadPose {
            rotation,
            center: other.center - rotation * self.offset,
        }
    }

    /// The pose of the mapped frame, given ours: `M = R Q`, `c = c' + R b`.
    pub fn from_ours(&self, ours: &HeadPose) -> HeadPose {
        HeadPose {
            rotation: ours.rotation * self.rotation,
            center: ours.head_to_camera(self.offset),
        }
    }

    /// Where the mapped frame's origin (e.g. Biwi's labelled head centre, `c`) puts ours for a
    /// head of rotation `rotation` (ours): the crop anchor `c - R b`. No label's rotation may
    /// come in here on real frames: it is called with a network's own estimate.
    pub fn our_centre(&self, other_origin: DVec3, rotation: &DMat3) -> DVec3 {
        other_origin - *rotation * self.offset
    }
}

/// Biwi's head frame in ours, measured from Biwi's template of subject F01
/// (`fixtures/biwi/hpdb/01.obj`, in the frame its labels describe) with
/// `gen head-frame --mesh 01.obj --ict meshes/ict-facekit`: the ICT narrow face, its identity
/// shape fitted too, placed into the template by point-to-plane ICP. Biwi's labelled centre sits
/// inside the head, below and behind our origin (the eyeball midpoint), and Biwi's axes are
/// turned slightly from ours; both matter, since a network reads pose from where a crop sits
/// (about 0.5 degrees a mm) and any rotation between the frames is a bias of every label.
pub fn biwi_head_frame() -> FrameMap {
    FrameMap {
        rotation: from_rotation_vector_deg(BIWI_FRAME_ROTATION_VECTOR_DEG),
        offset: BIWI_FRAME_OFFSET_MM,
    }
}

/// [`biwi_head_frame`]'s rotation, as a rotation vector in degrees: 2.5 degrees, nearly all
/// about x (Biwi's axes are pitched 2.48 degrees up against ours: a network that reads our
/// frame's pose reads Biwi's labels' pitch that much off unless the frames are mapped). The fit
/// behind it matched 88 % of the narrow face at a median point-to-plane distance of 0.74 mm
/// (90th percentile 1.92 mm); the neutral face alone, without its identity shape, gives
/// (-3.01, 0.47, 0.38) degrees at 1.53 mm.
pub const BIWI_FRAME_ROTATION_VECTOR_DEG: DVec3 = DVec3::new(-2.4848, 0.2799, 0.0693);
/// [`biwi_head_frame`]'s offset: Biwi's centre in our head frame, mm (inside the head, 37 mm
/// below and 14 mm behind the eyeball midpoint).
pub const BIWI_FRAME_OFFSET_MM: DVec3 = DVec3::new(0.158, 37.239, 13.805);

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
    /// A Biwi ground-truth pose (Biwi's head frame and centre) as the pose of our head frame
    /// ([`biwi_head_frame`]).
    pub fn from_biwi_frame(&self) -> HeadPose {
        biwi_head_frame().to_ours(self)
    }
    /// A pose of our head frame as Biwi's ground truth would give it.
    pub fn to_biwi_frame(&self) -> HeadPose {
        biwi_head_frame().from_ours(self)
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

    const ALL: [Convention; 4] = [
        Convention::Biwi,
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
        let official = Convention::Biwi.from_matrix(&m);
        // datasets.md 1.7: equal to the official pose.bin and POSEidon's angles.txt.
        assert!(
            close(official, EulerDeg::new(-0.640, 9.314, -6.413), 2e-3),
            "{official:?}"
        );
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
    fn official_convention_vectors_and_their_distance_from_the_demo_convention() {
        // datasets.md 1.6-1.7: 12/00054 official (pitch, yaw, roll).
        let official = EulerDeg::new(-19.847, 33.283, -3.160);
        let m = Convention::Biwi.to_matrix(official);
        // The official decoding: pitch = atan2(M21, M22), yaw = -asin(M20), roll = atan2(M10, M00).
        let at = |i: usize, j: usize| m.col(j)[i];
        assert!((at(2, 1).atan2(at(2, 2)).to_degrees() - official.pitch).abs() < 1e-9);
        assert!(((-at(2, 0)).asin().to_degrees() - official.yaw).abs() < 1e-9);
        assert!((at(1, 0).atan2(at(0, 0)).to_degrees() - official.roll).abs() < 1e-9);
        // The same matrix in the demo convention: about 12 degrees of roll away (the issue's
        // measured gap at this frame), so a decoder in the wrong convention cannot pass.
        let demo = Convention::Biwi.convert(official, Convention::Fanelli);
        assert!(
            (demo.roll - official.roll).abs() > 10.0,
            "{demo:?} vs {official:?}"
        );
        // Fanelli's demo frame 00100: demo (-26.46, 19.15, 6.16) is official (-25.94, 19.86, -3.00).
        let demo_00100 = EulerDeg::new(-26.455, 19.148, 6.157);
        let off = Convention::Fanelli.convert(demo_00100, Convention::Biwi);
        assert!(
            close(off, EulerDeg::new(-25.941, 19.862, -3.002), 2e-3),
            "{off:?}"
        );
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
        /// Biwi's frame and ours are rigidly attached to the head: the map round-trips, keeps
        /// the rotation between the two frames in every pose, and puts Biwi's centre at the
        /// measured head-frame point.
        #[test]
        fn biwi_frame_conversion_is_rigid_and_round_trips(
            p in -89.0f64..89.0, y in -89.0f64..89.0, r in -179.0f64..179.0,
            cx in -300.0f64..300.0, cy in -300.0f64..300.0, cz in 400.0f64..2000.0,
        ) {
            let map = biwi_head_frame();
            let ours = HeadPose::from_euler(EulerDeg::new(p, y, r), DVec3::new(cx, cy, cz));
            let biwi = ours.to_biwi_frame();
            prop_assert!(geodesic_deg(&(ours.rotation.transpose() * biwi.rotation), &map.rotation) < 1e-9);
            prop_assert!((biwi.center - ours.head_to_camera(map.offset)).length() < 1e-9);
            let back = biwi.from_biwi_frame();
            prop_assert!(geodesic_deg(&back.rotation, &ours.rotation) < 1e-9);
            prop_assert!((back.center - ours.center).length() < 1e-9);
            prop_assert!((map.our_centre(biwi.center, &ours.rotation) - ours.center).length() < 1e-9);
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
