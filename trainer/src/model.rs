//! The network of Venturelli et al. (VISAPP 2017), one branch of the Siamese pair.
//!
//! Input 1 x 64 x 64 (a normalised depth crop). Unpadded convolutions, tanh after every layer but
//! the last, max-pooling 2x2 applied *before* the tanh (tanh is increasing, so
//! `pool(tanh(x)) == tanh(pool(x))` exactly, with 4x fewer tanh evaluations):
//!
//! | layer | output |
//! |---|---|
//! | conv 5x5 x30, pool 2, tanh | 30 x 60 x 60 -> 30 x 30 x 30 |
//! | conv 5x5 x30, pool 2, tanh | 30 x 26 x 26 -> 30 x 13 x 13 |
//! | conv 4x4 x30, pool 2, tanh | 30 x 10 x 10 -> 30 x 5 x 5 |
//! | conv 3x3 x30, tanh | 30 x 3 x 3 |
//! | conv 3x3 x120, tanh | 120 x 1 x 1 |
//! | FC 120 -> 84, tanh | 84 |
//! | FC 84 -> 3 (linear) | pitch, yaw, roll / [`HeadPoseNetConfig::angle_scale_deg`] |
//!
//! About 19.5 M multiply-adds a frame ([`HeadPoseNetConfig::multiply_adds`]).
//!
//! **Output scale**: the three outputs are (pitch, yaw, roll) in degrees (project convention,
//! `headpose_core::Convention::PROJECT`) divided by `angle_scale_deg` = 90, so +-90 degrees maps
//! to +-1 (the paper normalises angles to [-1, 1]). With [`PoseTarget::RotationVector`] (not
//! the paper's) they are the rotation vector in degrees divided by the same scale instead.

use burn::config::Config;
use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Tensor};
use glam::DVec3;
use headpose_core::pose::{Convention, EulerDeg, from_rotation_vector_deg, rotation_vector_deg};
use serde::{Deserialize, Serialize};

use crate::preprocess::CropGeometry;

/// What the network's three outputs mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum PoseTarget {
    /// The paper's: (pitch, yaw, roll), project convention.
    #[default]
    Euler,
    /// The rotation vector (axis times angle, [`rotation_vector_deg`]): the same three numbers
    /// near the frontal pose, but without the Euler angles' coupling of pitch and roll as |yaw|
    /// grows (their Jacobian's determinant is cos(yaw)). Decoded to Euler angles for every metric.
    RotationVector,
}

/// Architecture of one branch. Saved as `model.json` beside the weights.
#[derive(Config, Debug, PartialEq)]
pub struct HeadPoseNetConfig {
    /// Input side, pixels.
    #[config(default = 64)]
    pub input_size: usize,
    /// Filters of the four 30-filter convolutions.
    #[config(default = 30)]
    pub filters: usize,
    /// Filters of the last convolution (the 1x1 feature vector).
    #[config(default = 120)]
    pub features: usize,
    /// Hidden units of the first fully connected layer.
    #[config(default = 84)]
    pub hidden: usize,
    /// Degrees that map to an output of 1 (pitch, yaw and roll alike).
    #[config(default = 90.0)]
    pub angle_scale_deg: f64,
    /// Compute tanh as `1 - 2 / (exp(2x) + 1)` (the same function): flex's own tanh is about
    /// 5x slower than its exp (measured, see docs/BENCHMARKS.md).
    #[config(default = true)]
    pub exp_tanh: bool,
    /// What the outputs mean; absent (`None`, as in every model.json written before it
    /// existed) is [`PoseTarget::Euler`], the paper's.
    pub target: Option<PoseTarget>,
    /// Which camera the input is cropped in and the pose is relative to; absent (every
    /// model.json written before it existed) is [`CropGeometry::Planar`], the paper's.
    pub crop: Option<CropGeometry>,
    /// Trained on mirrored frames only (`train --mirror-prob 1`): a network of the other
    /// projector side, to which every reader of it ([`crate::frames::predict_frames`],
    /// [`crate::run::Trained::predict`]) gives the input flipped left-right, mapping its answer
    /// back, so it answers for the frame as given. Absent (every model.json written before it
    /// existed) is false.
    pub mirrored: Option<bool>,
}

impl HeadPoseNetConfig {
    /// Whether the network reads its frames mirrored ([`HeadPoseNetConfig::mirrored`]).
    pub fn reads_mirrored(&self) -> bool {
        self.mirrored.unwrap_or(false)
    }

    /// Spatial sizes after each layer: conv1, pool1, conv2, pool2, conv3, pool3, conv4, conv5.
    pub fn sizes(&self) -> [usize; 8] {
        let c1 = self.input_size - 4;
        let p1 = c1 / 2;
        let c2 = p1 - 4;
        let p2 = c2 / 2;
        let c3 = p2 - 3;
        let p3 = c3 / 2;
        let c4 = p3 - 2;
        let c5 = c4 - 2;
        [c1, p1, c2, p2, c3, p3, c4, c5]
    }

    /// What the outputs mean.
    pub fn pose_target(&self) -> PoseTarget {
        self.target.unwrap_or_default()
    }

    /// Which camera the input is cropped in.
    pub fn crop_geometry(&self) -> CropGeometry {
        self.crop.unwrap_or_default()
    }

    /// The network's target for a pose, (pitch, yaw, roll) in degrees, project convention: the
    /// one definition of the output scale and meaning, used by training and by every reader.
    pub fn encode(&self, angles: [f64; 3]) -> [f32; 3] {
        let v = match self.pose_target() {
            PoseTarget::Euler => angles,
            PoseTarget::RotationVector => {
                let e = EulerDeg::new(angles[0], angles[1], angles[2]);
                rotation_vector_deg(&Convention::PROJECT.to_matrix(e)).to_array()
            }
        };
        v.map(|a| (a / self.angle_scale_deg) as f32)
    }

    /// (pitch, yaw, roll) in degrees, project convention, of the network's outputs (the inverse
    /// of [`HeadPoseNetConfig::encode`]).
    pub fn decode(&self, y: [f32; 3]) -> [f64; 3] {
        self.decode_f64(y.map(f64::from))
    }

    /// The pose (as [`HeadPoseNetConfig::decode`]) of the input the network was given, from its
    /// outputs for it: a network that reads mirrored frames ([`HeadPoseNetConfig::mirrored`])
    /// was given that input flipped, so its answer is mirrored back.
    pub fn answer_for_input(&self, y: [f32; 3]) -> [f64; 3] {
        let a = self.decode(y);
        if self.reads_mirrored() {
            EulerDeg::new(a[0], a[1], a[2]).mirrored().as_array()
        } else {
            a
        }
    }

    /// [`HeadPoseNetConfig::decode`] of outputs held in f64 (the Jacobian's differences).
    fn decode_f64(&self, y: [f64; 3]) -> [f64; 3] {
        let v = y.map(|a| a * self.angle_scale_deg);
        match self.pose_target() {
            PoseTarget::Euler => v,
            PoseTarget::RotationVector => Convention::PROJECT
                .from_matrix(&from_rotation_vector_deg(DVec3::from_array(v)))
                .as_array(),
        }
    }

    /// The network's outputs `y` as scaled Euler angles (what [`HeadPoseNetConfig::encode`]
    /// gives under the Euler target) and the Jacobian `J[k][m] = d angle_k / d y_m` of that
    /// map, for a loss on the angles whatever the target (`train --loss-on angles`). The
    /// rotation vector's Jacobian is taken by central differences (step 1e-4 of the scaled
    /// output, 0.009 degrees): six decodes, nothing next to the network.
    pub fn angles_and_jacobian(&self, y: [f32; 3]) -> ([f32; 3], [[f32; 3]; 3]) {
        if self.pose_target() == PoseTarget::Euler {
            let id = std::array::from_fn(|k| std::array::from_fn(|m| f32::from(k == m)));
            return (y, id);
        }
        let angles = |y: [f64; 3]| self.decode_f64(y).map(|a| a / self.angle_scale_deg);
        let y64 = y.map(f64::from);
        let a = angles(y64).map(|v| v as f32);
        let h = 1e-4;
        let mut j = [[0f32; 3]; 3];
        for m in 0..3 {
            let (mut up, mut down) = (y64, y64);
            up[m] += h;
            down[m] -= h;
            let (au, ad) = (angles(up), angles(down));
            for k in 0..3 {
                j[k][m] = ((au[k] - ad[k]) / (2.0 * h)) as f32;
            }
        }
        (a, j)
    }

    /// The same weights fit both and their outputs have the same scale (`exp_tanh` is how tanh
    /// is computed, not what). The target and the crop geometry may differ: a warm restart onto
    /// the other target starts from an output layer that near the frontal pose means about the
    /// same, and onto the tilted crop from one whose frames look nearly the same.
    pub fn same_network(&self, other: &Self) -> bool {
        (
            self.input_size,
            self.filters,
            self.features,
            self.hidden,
            self.angle_scale_deg,
        ) == (
            other.input_size,
            other.filters,
            other.features,
            other.hidden,
            other.angle_scale_deg,
        )
    }

    /// Outputs of each hidden layer: conv1-conv4 (`filters`), conv5 (`features`), fc1
    /// (`hidden`); the output layer has 3.
    pub fn widths(&self) -> [usize; 6] {
        let f = self.filters;
        [f, f, f, f, self.features, self.hidden]
    }

    /// `wider` is this network ([`HeadPoseNetConfig::same_network`] but for its widths) with
    /// some layers wider and none narrower: a run of it can start from this one's weights
    /// widened ([`crate::engine::Params::widened_to`]).
    pub fn widens_to(&self, wider: &Self) -> bool {
        let (a, b) = (self.widths(), wider.widths());
        let narrowed = Self {
            filters: self.filters,
            features: self.features,
            hidden: self.hidden,
            ..wider.clone()
        };
        self.same_network(&narrowed) && a.iter().zip(&b).all(|(x, y)| x <= y) && a != b
    }

    /// Multiply-adds of one forward pass.
    pub fn multiply_adds(&self) -> u64 {
        let s = self.sizes().map(|v| v as u64);
        let f = self.filters as u64;
        s[0] * s[0] * f * 25
            + s[2] * s[2] * f * f * 25
            + s[4] * s[4] * f * f * 16
            + s[6] * s[6] * f * f * 9
            + s[7] * s[7] * self.features as u64 * f * 9
            + self.features as u64 * self.hidden as u64
            + self.hidden as u64 * 3
    }

    /// A network of this architecture with burn's default initialisation, drawn from burn's
    /// generator as it stands (templates to load weights into; [`Self::init_seeded`] for a
    /// reproducible start).
    pub fn init(&self, device: &Device) -> HeadPoseNet {
        let _draw = draw_lock();
        self.build(device).drawn()
    }

    /// The network `seed` draws, whatever other threads of the process draw meanwhile: the
    /// start of every `train` run. burn keeps one random generator per process (flex: a global
    /// behind a mutex), `seed` only resets it, and a module's parameters are drawn lazily, at
    /// their first read; so a seed gave that seed's weights only if no other thread drew
    /// before the network was first read. Every network this crate makes is drawn in full
    /// under one lock, in the order the training engines first read it (each layer's weight,
    /// then its bias, input to output), so two trainings in one process (the tests) no longer
    /// land draws in each other's networks, and runs started before this existed start from
    /// the same weights. Seeding the autodiff device or the plain one resets the same
    /// generator.
    pub fn init_seeded(&self, device: &Device, seed: u64) -> HeadPoseNet {
        let _draw = draw_lock();
        device.seed(seed);
        self.build(device).drawn()
    }

    fn build(&self, device: &Device) -> HeadPoseNet {
        assert_eq!(
            self.sizes()[7],
            1,
            "input size {} does not end at 1x1",
            self.input_size
        );
        let f = self.filters;
        let conv =
            |cin: usize, cout: usize, k: usize| Conv2dConfig::new([cin, cout], [k, k]).init(device);
        HeadPoseNet {
            conv1: conv(1, f, 5),
            conv2: conv(f, f, 5),
            conv3: conv(f, f, 4),
            conv4: conv(f, f, 3),
            conv5: conv(f, self.features, 3),
            pool: MaxPool2dConfig::new([2, 2]).init(),
            fc1: LinearConfig::new(self.features, self.hidden).init(device),
            fc2: LinearConfig::new(self.hidden, 3).init(device),
            exp_tanh: self.exp_tanh,
        }
    }
}

/// Held while a network is drawn (see [`HeadPoseNetConfig::init_seeded`]); a panic in another
/// draw leaves nothing half-done that matters here, so a poisoned lock is taken over.
fn draw_lock() -> std::sync::MutexGuard<'static, ()> {
    static DRAW: std::sync::Mutex<()> = std::sync::Mutex::new(());
    DRAW.lock().unwrap_or_else(|e| e.into_inner())
}

/// One branch of the Siamese network (the two branches share these weights).
#[derive(Module, Debug)]
pub struct HeadPoseNet {
    pub conv1: Conv2d,
    pub conv2: Conv2d,
    pub conv3: Conv2d,
    pub conv4: Conv2d,
    pub conv5: Conv2d,
    pub pool: MaxPool2d,
    pub fc1: Linear,
    pub fc2: Linear,
    /// See [`HeadPoseNetConfig::exp_tanh`] (a constant, not a parameter).
    pub exp_tanh: bool,
}

/// tanh, either burn's or as `1 - 2 / (exp(2x) + 1)`. The input is clamped to +-20 first: in
/// f32 tanh is exactly +-1 beyond +-9.1, so the forward values are unchanged, but without the
/// clamp exp(2x) overflows for x > 44 and the backward pass computes 0 * inf = NaN (a Siamese
/// run at lr 0.1 died of it).
fn act<const D: usize>(x: Tensor<D>, exp_tanh: bool) -> Tensor<D> {
    if exp_tanh {
        x.clamp(-20.0, 20.0)
            .mul_scalar(2.0)
            .exp()
            .add_scalar(1.0)
            .recip()
            .mul_scalar(-2.0)
            .add_scalar(1.0)
    } else {
        x.tanh()
    }
}

impl HeadPoseNet {
    /// Every parameter drawn now (burn draws them at their first read), in the order the
    /// training engines read them first: `Params::from_burn` and the forward pass.
    fn drawn(self) -> Self {
        for c in [
            &self.conv1,
            &self.conv2,
            &self.conv3,
            &self.conv4,
            &self.conv5,
        ] {
            let _ = c.weight.val();
            if let Some(b) = &c.bias {
                let _ = b.val();
            }
        }
        for f in [&self.fc1, &self.fc2] {
            let _ = f.weight.val();
            if let Some(b) = &f.bias {
                let _ = b.val();
            }
        }
        self
    }

    /// `[batch, 1, 64, 64]` -> `[batch, 3]` (pitch, yaw, roll, scaled).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        self.forward_traced(x, &mut |_, _| {})
    }

    /// Forward pass that reports every intermediate shape to `trace` (layer name, dims).
    pub fn forward_traced(
        &self,
        x: Tensor<4>,
        trace: &mut dyn FnMut(&str, Vec<usize>),
    ) -> Tensor<2> {
        let e = self.exp_tanh;
        let x = self.conv1.forward(x);
        trace("conv1", x.dims().to_vec());
        let x = act(self.pool.forward(x), e);
        trace("pool1", x.dims().to_vec());
        let x = self.conv2.forward(x);
        trace("conv2", x.dims().to_vec());
        let x = act(self.pool.forward(x), e);
        trace("pool2", x.dims().to_vec());
        let x = self.conv3.forward(x);
        trace("conv3", x.dims().to_vec());
        let x = act(self.pool.forward(x), e);
        trace("pool3", x.dims().to_vec());
        let x = act(self.conv4.forward(x), e);
        trace("conv4", x.dims().to_vec());
        let x = act(self.conv5.forward(x), e);
        trace("conv5", x.dims().to_vec());
        let x: Tensor<2> = x.flatten(1, 3);
        let x = act(self.fc1.forward(x), e);
        trace("fc1", x.dims().to_vec());
        let x = self.fc2.forward(x);
        trace("fc2", x.dims().to_vec());
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_tanh_is_tanh_with_finite_gradients_when_saturated() {
        let ad = Device::flex().autodiff();
        let xs = [100.0f32, -100.0, 50.0, 0.5, -3.0, 0.0];
        let x = Tensor::<1>::from_data(burn::tensor::TensorData::new(xs.to_vec(), [6]), &ad)
            .require_grad();
        let y = act(x.clone(), true);
        let grads = y.clone().sum().backward();
        let yv = y.into_data().try_to_vec::<f32>().unwrap();
        for (v, x) in yv.iter().zip(xs) {
            assert!((v - x.tanh()).abs() < 1e-6, "tanh({x}) = {v}");
        }
        let g = x
            .grad(&grads)
            .expect("x has a gradient")
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        for (g, x) in g.iter().zip(xs) {
            assert!(g.is_finite(), "d tanh / dx at {x} is {g}");
            let want = 1.0 - x.tanh() * x.tanh();
            assert!((g - want).abs() < 1e-5, "d tanh / dx at {x}: {g} vs {want}");
        }
    }

    /// The weights of `net`, flattened in module order.
    fn weights(net: &HeadPoseNet) -> Vec<f32> {
        let mut all = Vec::new();
        for c in [&net.conv1, &net.conv2, &net.conv3, &net.conv4, &net.conv5] {
            all.extend(c.weight.val().into_data().try_to_vec::<f32>().unwrap());
        }
        for f in [&net.fc1, &net.fc2] {
            all.extend(f.weight.val().into_data().try_to_vec::<f32>().unwrap());
        }
        all
    }

    #[test]
    fn a_seeded_network_is_the_same_whatever_other_threads_draw() {
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let ad = device.clone().autodiff();
        let want = weights(&cfg.init_seeded(&ad, 11));
        // What `train` drew before: seed the plain device, read the lazy network in the
        // engine's order.
        let before = {
            let _draw = draw_lock();
            device.seed(11);
            crate::engine::Params::from_burn(&cfg.build(&ad), &cfg).unwrap()
        };
        let now = crate::engine::Params::from_burn(&cfg.init_seeded(&ad, 11), &cfg).unwrap();
        assert_eq!(now, before);
        assert_eq!(weights(&cfg.init_seeded(&device, 11)), want);
        assert_ne!(weights(&cfg.init_seeded(&device, 12)), want);
        use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
        let (stop, drawn) = (AtomicBool::new(false), AtomicUsize::new(0));
        std::thread::scope(|s| {
            for _ in 0..2 {
                s.spawn(|| {
                    while !stop.load(Ordering::Relaxed) {
                        drop(cfg.init(&device));
                        drawn.fetch_add(1, Ordering::Relaxed);
                    }
                });
            }
            let mut seeded = 0;
            // Until the other threads have drawn many times meanwhile (without the lock the
            // first few seeded draws differ, measured).
            while seeded < 5 || drawn.load(Ordering::Relaxed) < 40 {
                let got = weights(&cfg.init_seeded(&ad, 11));
                stop.store(got != want, Ordering::Relaxed);
                assert_eq!(got, want, "seeded draw {seeded} differs");
                seeded += 1;
            }
            stop.store(true, Ordering::Relaxed);
        });
    }

    #[test]
    fn shapes_run_as_in_the_paper() {
        let cfg = HeadPoseNetConfig::new();
        assert_eq!(cfg.sizes(), [60, 30, 26, 13, 10, 5, 3, 1]);
        let ma = cfg.multiply_adds();
        assert!((19_400_000..19_600_000).contains(&ma), "{ma}");
        let device = Device::flex();
        let net = cfg.init(&device);
        let mut seen = Vec::new();
        let y = net.forward_traced(Tensor::zeros([2, 1, 64, 64], &device), &mut |n, d| {
            seen.push((n.to_string(), d))
        });
        assert_eq!(y.dims(), [2, 3]);
        let want: Vec<(&str, Vec<usize>)> = vec![
            ("conv1", vec![2, 30, 60, 60]),
            ("pool1", vec![2, 30, 30, 30]),
            ("conv2", vec![2, 30, 26, 26]),
            ("pool2", vec![2, 30, 13, 13]),
            ("conv3", vec![2, 30, 10, 10]),
            ("pool3", vec![2, 30, 5, 5]),
            ("conv4", vec![2, 30, 3, 3]),
            ("conv5", vec![2, 120, 1, 1]),
            ("fc1", vec![2, 84]),
            ("fc2", vec![2, 3]),
        ];
        let got: Vec<(&str, Vec<usize>)> =
            seen.iter().map(|(n, d)| (n.as_str(), d.clone())).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn exp_tanh_is_tanh() {
        let device = Device::flex();
        let xs: Vec<f32> = vec![
            -1e4, -30.0, -3.0, -0.5, -1e-4, 0.0, 1e-4, 0.7, 4.0, 40.0, 1e4,
        ];
        let x = Tensor::<1>::from_data(
            burn::tensor::TensorData::new(xs.clone(), [xs.len()]),
            &device,
        );
        let y = act(x, true).into_data().try_to_vec::<f32>().unwrap();
        for (a, b) in xs.iter().zip(&y) {
            assert!((a.tanh() - b).abs() < 1e-6, "{a}: {b}");
        }
    }

    #[test]
    fn targets_decode_what_they_encode() {
        let euler = HeadPoseNetConfig::new();
        let rv = HeadPoseNetConfig::new().with_target(Some(PoseTarget::RotationVector));
        assert_eq!(euler.pose_target(), PoseTarget::Euler);
        for a in [
            [0.0, 0.0, 0.0],
            [-55.0, 72.0, 41.0],
            [30.0, -60.0, -45.0],
            [12.0, 5.0, -3.0],
        ] {
            assert_eq!(euler.encode(a), a.map(|v| (v / 90.0) as f32));
            for cfg in [&euler, &rv] {
                let back = cfg.decode(cfg.encode(a));
                for k in 0..3 {
                    assert!(
                        (back[k] - a[k]).abs() < 1e-3,
                        "{:?} {a:?}: {back:?}",
                        cfg.target
                    );
                }
            }
        }
        // Away from the frontal pose the two targets differ: the rotation vector of a pose at
        // 70 degrees of yaw with pitch and roll is not its Euler angles.
        let a = [40.0, 70.0, 40.0];
        let d = rv
            .encode(a)
            .iter()
            .zip(euler.encode(a))
            .map(|(x, y)| (x - y).abs())
            .sum::<f32>();
        assert!(d > 0.1, "{d}");
    }

    #[test]
    fn the_angles_jacobian_matches_the_decode() {
        let rv = HeadPoseNetConfig::new().with_target(Some(PoseTarget::RotationVector));
        for a in [[0.0, 0.0, 0.0], [-40.0, 70.0, 30.0], [25.0, -55.0, -45.0]] {
            let y = rv.encode(a);
            let (angles, j) = rv.angles_and_jacobian(y);
            for k in 0..3 {
                assert!(
                    (angles[k] as f64 * 90.0 - a[k]).abs() < 1e-3,
                    "{a:?}: {angles:?}"
                );
            }
            // A small step of the outputs moves the decoded angles by J times the step.
            let dy = [3e-4f32, -2e-4, 1e-4];
            let moved = rv.decode(std::array::from_fn(|m| y[m] + dy[m]));
            for k in 0..3 {
                let lin = angles[k] + (0..3).map(|m| j[k][m] * dy[m]).sum::<f32>();
                let err = (moved[k] / 90.0 - lin as f64).abs();
                // The step moves each angle by up to about 1e-3: J is right to 1 %.
                assert!(err < 1e-5, "{a:?} angle {k}: {err}");
            }
        }
        // Near the frontal pose the rotation vector is the angles: J is about the identity.
        let (_, j) = rv.angles_and_jacobian([0.0; 3]);
        for (k, row) in j.iter().enumerate() {
            for (m, v) in row.iter().enumerate() {
                assert!((v - f32::from(k == m)).abs() < 1e-3, "{j:?}");
            }
        }
        let euler = HeadPoseNetConfig::new();
        assert_eq!(
            euler.angles_and_jacobian([0.2, -0.1, 0.3]).0,
            [0.2, -0.1, 0.3]
        );
    }

    #[test]
    fn a_model_json_without_target_or_crop_is_the_papers_euler_output_on_its_crop() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("model.json");
        std::fs::write(
            &path,
            r#"{"input_size": 64, "filters": 30, "features": 120, "hidden": 84,
                "angle_scale_deg": 90.0, "exp_tanh": true}"#,
        )
        .unwrap();
        let cfg = HeadPoseNetConfig::load(&path).unwrap();
        assert_eq!(cfg.pose_target(), PoseTarget::Euler);
        assert_eq!(cfg.crop_geometry(), CropGeometry::Planar);
        assert_eq!(cfg, HeadPoseNetConfig::new());
        // And the tilted crop round-trips by name.
        let tilt = HeadPoseNetConfig::new().with_crop(Some(CropGeometry::Tilt));
        tilt.save(&path).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains(r#""crop": "tilt""#), "{text}");
        assert_eq!(HeadPoseNetConfig::load(&path).unwrap(), tilt);
    }

    #[test]
    fn config_and_weights_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = HeadPoseNetConfig::new()
            .with_angle_scale_deg(60.0)
            .with_target(Some(PoseTarget::RotationVector));
        cfg.save(dir.path().join("model.json")).unwrap();
        let back = HeadPoseNetConfig::load(dir.path().join("model.json")).unwrap();
        assert_eq!(back, cfg);

        let device = Device::flex();
        let net = cfg.init(&device);
        let x = Tensor::<4>::random(
            [3, 1, 64, 64],
            burn::tensor::Distribution::Normal(0.0, 1.0),
            &device,
        );
        let y = net
            .forward(x.clone())
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        net.save_file(dir.path().join("w.bpk")).unwrap();
        let fresh = back
            .init(&device)
            .try_load_file(dir.path().join("w.bpk"))
            .unwrap();
        let y2 = fresh.forward(x).into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(y, y2);
    }
}
