//! The network being trained on the CPU ([`Trainee`]): a batch's loss and gradient, its
//! samples (or Siamese pairs) in parallel, and the optimiser step that rebuilds the inference
//! engine from the new parameters.
//!
//! Why: burn's flex autodiff trains this small network at 0.36-0.41x PyTorch's CPU speed
//! (docs/BENCHMARKS.md), most of it spent outside the arithmetic. Here one sample (or one Siamese
//! pair) runs forward and backward on one thread, keeping its activations in cache
//! ([`super::backward`]), and a batch is cut into a fixed number of chunks whose gradients are
//! summed in order, so a step gives the same result whatever the thread count.
//!
//! Gradients are checked against burn's autodiff on the same weights and inputs (tests below).

use rayon::prelude::*;

use super::backward::{self, PAD, Tape, Work};
use super::forward::FastNet;
use super::optim::{Optim, OptimState};
use super::params::Params;
use super::simd::SimdLevel;

/// The network being trained: its parameters and the inference engine built from them.
#[derive(Debug, Clone)]
pub struct Trainee {
    pub params: Params,
    net: FastNet,
    sizes: Vec<[usize; 3]>,
    /// The weights with [`PAD`] zeros after each layer's (read by the backward pass).
    wpad: Vec<Vec<f32>>,
}

/// Squared-error losses of one step (summed over the batch, not divided).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepLoss {
    /// `sum L_cnn1 + L_cnn2 + L_siam` (Siamese) or `sum L_cnn` (single), over the batch.
    pub total: f64,
}

/// The penalty on each residual component of every loss term (`L_cnn1`, `L_cnn2`, `L_siam`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum Penalty {
    /// `d^2`, the paper's.
    #[default]
    Squared,
    /// Huber's: `d^2` while `|d| <= delta`, then `2 delta |d| - delta^2` (the same value and
    /// slope at `delta`): each frame's pull is capped at that of an error of `delta`, so the
    /// fit leans towards the per-angle absolute error (the metric) rather than the squared one.
    Huber { delta: f32 },
}

impl Penalty {
    pub fn value(self, d: f32) -> f64 {
        let d = d as f64;
        match self {
            Penalty::Squared => d * d,
            Penalty::Huber { delta } => {
                let delta = delta as f64;
                if d.abs() <= delta {
                    d * d
                } else {
                    2.0 * delta * d.abs() - delta * delta
                }
            }
        }
    }

    /// `d value / d d`.
    pub fn slope(self, d: f32) -> f32 {
        match self {
            Penalty::Squared => 2.0 * d,
            Penalty::Huber { delta } => 2.0 * d.clamp(-delta, delta),
        }
    }
}

/// A map of the three outputs to the loss's space and its Jacobian
/// ([`Trainee::gradients_through`]).
pub type Head<'a> = dyn Fn([f32; 3]) -> ([f32; 3], [[f32; 3]; 3]) + Sync + 'a;

/// One training example: a network input (`input_len()` floats) and its target (scaled
/// angles).
pub type Example<'a> = (&'a [f32], [f32; 3]);

impl Trainee {
    pub fn new(params: Params) -> anyhow::Result<Self> {
        let net = FastNet::from_params(&params)?;
        let sizes = params.sizes()?;
        let mut t = Trainee {
            params,
            net,
            sizes,
            wpad: Vec::new(),
        };
        t.pad_weights();
        Ok(t)
    }

    fn pad_weights(&mut self) {
        self.wpad = self
            .params
            .w
            .iter()
            .map(|w| {
                let mut v = Vec::with_capacity(w.len() + PAD);
                v.extend_from_slice(w);
                v.resize(w.len() + PAD, 0.0);
                v
            })
            .collect();
    }

    /// The same trainee on another instruction set (tests).
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.net = self.net.with_simd(level);
        self
    }

    /// The inference engine for the current parameters (validation).
    pub fn engine(&self) -> &FastNet {
        &self.net
    }

    /// Forward pass of one input, keeping what the backward pass needs in `tape`.
    pub fn forward(&self, input: &[f32], tape: &mut Tape, work: &mut Work) -> [f32; 3] {
        assert_eq!(input.len(), self.net.input_len(), "input size");
        backward::taped_forward(&self.net, &self.sizes, input, tape, work)
    }

    /// Backward pass of the input whose forward pass is in `tape`: adds the gradient of the
    /// loss with respect to every parameter into `grads`, given `dy`, the loss's gradient
    /// with respect to the three outputs.
    pub fn backward(&self, tape: &Tape, work: &mut Work, dy: [f32; 3], grads: &mut Params) {
        let t = backward::Net {
            net: &self.net,
            sizes: &self.sizes,
            wpad: &self.wpad,
        };
        backward::backward(&t, tape, work, dy, grads)
    }

    /// Gradient of the batch loss (`a` alone, or Siamese pairs `a[i]`, `b[i]`) with respect to
    /// every parameter, the loss multiplied by `scale` (1 / batch size for a mean), and the
    /// unscaled loss. Runs the batch in [`CHUNKS`] chunks in the current rayon pool, summed in
    /// order (deterministic whatever the thread count).
    ///
    /// # Panics
    /// If `b` is not as long as `a`.
    pub fn gradients(
        &self,
        a: &[Example<'_>],
        b: Option<&[Example<'_>]>,
        scale: f32,
    ) -> (Params, StepLoss) {
        self.gradients_through(a, b, scale, None, Penalty::Squared)
    }

    /// [`Trainee::gradients`] with the losses taken on `head(f(x))` instead of the outputs
    /// `f(x)`: `head` gives the loss-space value and its Jacobian `J[k][m] = d value_k / d f_m`
    /// ([`crate::model::HeadPoseNetConfig::angles_and_jacobian`]), the targets are in that space,
    /// and the gradient goes back through `J^T`. `None` is the identity. `penalty` is
    /// applied to every residual component.
    pub fn gradients_through(
        &self,
        a: &[Example<'_>],
        b: Option<&[Example<'_>]>,
        scale: f32,
        head: Option<&Head<'_>>,
        penalty: Penalty,
    ) -> (Params, StepLoss) {
        let through = |f: [f32; 3]| match head {
            None => (f, None),
            Some(h) => {
                let (v, j) = h(f);
                (v, Some(j))
            }
        };
        // J^T g: the gradient with respect to the outputs of one with respect to head(f).
        let back = |j: Option<[[f32; 3]; 3]>, g: [f32; 3]| match j {
            None => g,
            Some(j) => std::array::from_fn(|m| (0..3).map(|k| j[k][m] * g[k]).sum()),
        };
        if let Some(b) = b {
            assert_eq!(a.len(), b.len(), "pairs");
        }
        let n = a.len();
        let chunk = n.div_ceil(CHUNKS).max(1);
        let parts: Vec<(Params, f64)> = (0..n.div_ceil(chunk))
            .into_par_iter()
            .map_init(
                || (Tape::default(), Tape::default(), Work::default()),
                |(t1, t2, w), c| {
                    let mut g = self.params.zeros_like();
                    let mut loss = 0.0f64;
                    for i in c * chunk..((c + 1) * chunk).min(n) {
                        let (x1, y1) = a[i];
                        let (f1, j1) = through(self.forward(x1, t1, w));
                        let d1: [f32; 3] = std::array::from_fn(|k| f1[k] - y1[k]);
                        match b {
                            None => {
                                loss += d1.iter().map(|&d| penalty.value(d)).sum::<f64>();
                                let g1 = back(j1, d1.map(|d| scale * penalty.slope(d)));
                                self.backward(t1, w, g1, &mut g);
                            }
                            Some(b) => {
                                let (x2, y2) = b[i];
                                let (f2, j2) = through(self.forward(x2, t2, w));
                                let d2: [f32; 3] = std::array::from_fn(|k| f2[k] - y2[k]);
                                // L_siam's residual: (f1 - f2) - (y1 - y2).
                                let ds: [f32; 3] = std::array::from_fn(|k| d1[k] - d2[k]);
                                loss += (0..3)
                                    .map(|k| {
                                        penalty.value(d1[k])
                                            + penalty.value(d2[k])
                                            + penalty.value(ds[k])
                                    })
                                    .sum::<f64>();
                                let (s1, s2, ss) = (
                                    d1.map(|d| penalty.slope(d)),
                                    d2.map(|d| penalty.slope(d)),
                                    ds.map(|d| penalty.slope(d)),
                                );
                                let g1 = std::array::from_fn(|k| scale * (s1[k] + ss[k]));
                                let g2 = std::array::from_fn(|k| scale * (s2[k] - ss[k]));
                                let (g1, g2) = (back(j1, g1), back(j2, g2));
                                self.backward(t1, w, g1, &mut g);
                                self.backward(t2, w, g2, &mut g);
                            }
                        }
                    }
                    (g, loss)
                },
            )
            .collect();
        let mut it = parts.into_iter();
        let (mut g, mut loss) = it.next().unwrap_or_else(|| (self.params.zeros_like(), 0.0));
        for (p, l) in it {
            for (dst, src) in g.tensors_mut().zip(p.tensors()) {
                for (d, s) in dst.iter_mut().zip(src) {
                    *d += s;
                }
            }
            loss += l;
        }
        (g, StepLoss { total: loss })
    }

    /// Apply one optimiser step and rebuild the inference engine.
    pub fn step(&mut self, optim: &Optim, lr: f32, grads: Params, state: &mut OptimState) {
        optim.step(lr, &mut self.params, grads, state);
        // Shapes are unchanged, so the engine always rebuilds.
        let level = self.net.simd;
        self.net = FastNet::from_params(&self.params)
            .expect("unchanged shapes")
            .with_simd(level);
        self.pad_weights();
    }
}

/// Chunks a batch is cut into: enough to keep up to 16 threads busy (an even share on 2, 4, 8
/// or 16), few enough that summing the chunks' gradients costs little.
pub const CHUNKS: usize = 16;

/// Shared by the tests of the engine and of what trains with it.
#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::HeadPoseNetConfig;
    use burn::module::Module;
    use burn::tensor::{Device, Distribution, Tensor, TensorData};

    pub(crate) fn random_inputs(n: usize, device: &Device) -> Vec<f32> {
        Tensor::<4>::random([n, 1, 64, 64], Distribution::Normal(0.0, 1.0), device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    }

    pub(crate) fn targets(n: usize) -> Vec<[f32; 3]> {
        (0..n)
            .map(|i| {
                let f = i as f32;
                [
                    (0.3 * f).sin() * 0.5,
                    (0.7 * f).cos() * 0.4,
                    (1.1 * f).sin() * 0.3,
                ]
            })
            .collect()
    }

    /// burn's gradient of the same loss, as [`Params`].
    fn burn_grads(
        cfg: &HeadPoseNetConfig,
        net: &crate::model::HeadPoseNet,
        xa: &[f32],
        ta: &[[f32; 3]],
        b: Option<(&[f32], &[[f32; 3]])>,
        scale: f32,
        ad: &Device,
    ) -> Params {
        let n = ta.len();
        let x = |v: &[f32]| Tensor::<4>::from_data(TensorData::new(v.to_vec(), [n, 1, 64, 64]), ad);
        let t = |v: &[[f32; 3]]| {
            Tensor::<2>::from_data(
                TensorData::new(v.iter().flatten().copied().collect(), [n, 3]),
                ad,
            )
        };
        let y1 = net.forward(x(xa));
        let d1 = y1.clone() - t(ta);
        let mut loss = (d1.clone() * d1).sum();
        if let Some((xb, tb)) = b {
            let y2 = net.forward(x(xb));
            let d2 = y2.clone() - t(tb);
            let ds = (y1 - y2) - (t(ta) - t(tb));
            loss = loss + (d2.clone() * d2).sum() + (ds.clone() * ds).sum();
        }
        let loss = loss.mul_scalar(scale);
        let grads = loss.backward();
        // Gradients as a module: map each parameter to its gradient.
        struct ToGrad<'a>(&'a burn::tensor::Gradients);
        impl burn::module::ModuleMapper for ToGrad<'_> {
            fn map_float<const D: usize>(
                &mut self,
                p: burn::module::Param<Tensor<D>>,
            ) -> burn::module::Param<Tensor<D>> {
                let g = p.val().grad(self.0).expect("gradient of every parameter");
                p.map(|_| g)
            }
        }
        let gnet = net.clone().map(&mut ToGrad(&grads));
        Params::from_burn(&gnet, cfg).unwrap()
    }

    pub(crate) fn max_rel_diff(a: &Params, b: &Params) -> f32 {
        let mut worst = 0.0f32;
        for (x, y) in a.tensors().zip(b.tensors()) {
            let scale = y.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
            for (p, q) in x.iter().zip(y) {
                worst = worst.max((p - q).abs() / scale);
            }
        }
        worst
    }

    /// A trainee of the paper's network drawn from `seed`, and the device that drew it.
    pub(crate) fn paper_trainee(seed: u64) -> (Trainee, Device) {
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let net = cfg.init_seeded(&device, seed);
        let t = Trainee::new(Params::from_burn(&net, &cfg).unwrap()).unwrap();
        (t, device)
    }

    #[test]
    fn gradients_match_burn_autodiff() {
        // The paper's widths, and widths that are not multiples of the vector length (the
        // `train --filters/--features/--hidden` networks). Max pooling makes the comparison
        // exact only without near-ties: where two values of a pool window differ in the last
        // bit, burn's sums and ours (another order) can pick different maxima and send that
        // window's gradient elsewhere (seen at 3 seeds in 20, relative differences of 1e-3 to
        // 1.3e-2 in the layers below it). So each network is checked at five seeds: every
        // seed within a loose bound, three of the five exactly; a real mistake misses on all
        // of them.
        let odd = HeadPoseNetConfig::new()
            .with_filters(13)
            .with_features(21)
            .with_hidden(9);
        for cfg in [HeadPoseNetConfig::new(), odd] {
            let worst: Vec<f32> = (11..16)
                .map(|seed| gradient_difference(&cfg, seed))
                .collect();
            let exact = worst.iter().filter(|d| **d < 1e-4).count();
            assert!(
                exact >= 3 && worst.iter().all(|d| *d < 5e-2),
                "{cfg:?}: gradients differ from burn's by {worst:?} at seeds 11 to 15 \
                 (relative to each tensor's largest)"
            );
        }
    }

    /// The largest relative difference between this engine's gradients and burn's, over the
    /// single and Siamese losses and every instruction set, for a network drawn from `seed`.
    fn gradient_difference(cfg: &HeadPoseNetConfig, seed: u64) -> f32 {
        let ad = Device::flex().autodiff();
        let net = cfg.init_seeded(&ad, seed);
        let n = 6;
        let (xa, xb) = (random_inputs(n, &ad), random_inputs(n, &ad));
        let (ta, tb) = (targets(n), targets(n + 3)[3..].to_vec());
        let t = Trainee::new(Params::from_burn(&net, cfg).unwrap()).unwrap();
        let ex = |x: &[f32], y: &[[f32; 3]]| -> Vec<(Vec<f32>, [f32; 3])> {
            x.chunks(4096)
                .map(|c| c.to_vec())
                .zip(y.iter().copied())
                .collect()
        };
        let (ea, eb) = (ex(&xa, &ta), ex(&xb, &tb));
        let ra: Vec<Example<'_>> = ea.iter().map(|(x, y)| (&x[..], *y)).collect();
        let rb: Vec<Example<'_>> = eb.iter().map(|(x, y)| (&x[..], *y)).collect();
        let mut worst = 0.0f32;
        let levels = [SimdLevel::Best, SimdLevel::Avx2, SimdLevel::Scalar];
        for (siamese, level) in [false, true]
            .into_iter()
            .flat_map(|s| levels.map(|l| (s, l)))
        {
            let t = t.clone().with_simd(level);
            let scale = 1.0 / n as f32;
            let (ours, loss) = t.gradients(&ra, siamese.then_some(&rb[..]), scale);
            let want = burn_grads(
                cfg,
                &net,
                &xa,
                &ta,
                siamese.then_some((&xb[..], &tb[..])),
                scale,
                &ad,
            );
            worst = worst.max(max_rel_diff(&ours, &want));
            assert!(loss.total > 0.0 && loss.total.is_finite());
            // Every tensor has a non-zero gradient (no layer skipped).
            for g in ours.tensors() {
                assert!(g.iter().any(|v| *v != 0.0));
            }
        }
        worst
    }

    #[test]
    fn gradients_do_not_depend_on_thread_count() {
        let (t, device) = paper_trainee(5);
        let n = 40;
        let x = random_inputs(n, &device);
        let y = targets(n);
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| t.gradients(&ex[..20], Some(&ex[20..]), 0.05))
        };
        let (g1, l1) = run(1);
        let (g3, l3) = run(3);
        assert_eq!(l1, l3);
        assert_eq!(g1, g3);
    }

    #[test]
    fn gradients_through_a_head_go_back_through_its_jacobian() {
        // head(f) = 2 f: the loss sum (2 f - y)^2 is 4 sum (f - y / 2)^2, so its gradient is
        // 4 times that of the plain loss on targets y / 2, for the single and Siamese losses.
        let (t, device) = paper_trainee(9);
        let n = 8;
        let x = random_inputs(n, &device);
        let y = targets(n);
        let half: Vec<[f32; 3]> = y.iter().map(|v| v.map(|c| c / 2.0)).collect();
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        let eh: Vec<Example<'_>> = x.chunks(4096).zip(half.iter().copied()).collect();
        let double = |f: [f32; 3]| {
            let j = std::array::from_fn(|k| std::array::from_fn(|m| 2.0 * f32::from(k == m)));
            (f.map(|v| 2.0 * v), j)
        };
        for siamese in [false, true] {
            let (b, bh) = (siamese.then_some(&ex[4..]), siamese.then_some(&eh[4..]));
            let (g, l) = t.gradients_through(&ex[..4], b, 0.25, Some(&double), Penalty::Squared);
            let (gh, lh) = t.gradients(&eh[..4], bh, 0.25);
            assert!(
                (l.total - 4.0 * lh.total).abs() < 1e-4 * l.total,
                "{l:?} {lh:?}"
            );
            let mut want = gh.clone();
            want.tensors_mut()
                .for_each(|v| v.iter_mut().for_each(|c| *c *= 4.0));
            assert!(max_rel_diff(&g, &want) < 1e-5, "siamese {siamese}");
        }
    }

    #[test]
    fn huber_penalty_is_continuous_and_its_slope_is_its_derivative() {
        let p = Penalty::Huber { delta: 0.05 };
        for d in [-0.3f32, -0.05, -0.02, 0.0, 0.01, 0.05, 0.049, 0.051, 0.4] {
            let h = 1e-3f32;
            let num = (p.value(d + h) - p.value(d - h)) / (2.0 * h as f64);
            assert!(
                (num - p.slope(d) as f64).abs() < 1e-3,
                "{d}: {num} {}",
                p.slope(d)
            );
            // Never above the squared penalty, equal to it inside delta.
            assert!(p.value(d) <= Penalty::Squared.value(d) + 1e-12);
            if d.abs() <= 0.05 {
                assert_eq!(p.value(d), Penalty::Squared.value(d));
            }
        }
        assert!((p.value(0.05 + 1e-6) - p.value(0.05)).abs() < 1e-6);
    }

    #[test]
    fn huber_gradients_are_those_of_the_clamped_residuals() {
        // Single loss: Huber's slope at residual d is the squared loss's at clamp(d), so its
        // gradient is the squared loss's on targets f - clamp(f - y).
        let (t, device) = paper_trainee(21);
        let n = 8;
        let x = random_inputs(n, &device);
        let y = targets(n);
        let delta = 0.05f32;
        let (mut tape, mut work) = (Tape::default(), Work::default());
        let moved: Vec<[f32; 3]> = x
            .chunks(4096)
            .zip(&y)
            .map(|(xi, yi)| {
                let f = t.forward(xi, &mut tape, &mut work);
                std::array::from_fn(|k| f[k] - (f[k] - yi[k]).clamp(-delta, delta))
            })
            .collect();
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        let em: Vec<Example<'_>> = x.chunks(4096).zip(moved.iter().copied()).collect();
        let clamped = moved
            .iter()
            .zip(&y)
            .any(|(m, y)| (0..3).any(|k| m[k] != y[k]));
        assert!(
            clamped,
            "no residual beyond delta: the test would not test anything"
        );
        let (g, l) = t.gradients_through(&ex, None, 0.5, None, Penalty::Huber { delta });
        let (gm, _) = t.gradients(&em, None, 0.5);
        assert!(max_rel_diff(&g, &gm) < 1e-5);
        let (_, ls) = t.gradients(&ex, None, 0.5);
        assert!(l.total < ls.total, "{l:?} {ls:?}");
        // Siamese: the reported loss is the penalty summed over all three terms.
        let (_, l2) = t.gradients_through(
            &ex[..4],
            Some(&ex[4..]),
            0.5,
            None,
            Penalty::Huber { delta },
        );
        let f: Vec<[f32; 3]> = x
            .chunks(4096)
            .map(|xi| t.forward(xi, &mut tape, &mut work))
            .collect();
        let p = Penalty::Huber { delta };
        let want: f64 = (0..4)
            .flat_map(|i| (0..3).map(move |k| (i, k)))
            .map(|(i, k)| {
                let (d1, d2) = (f[i][k] - y[i][k], f[i + 4][k] - y[i + 4][k]);
                p.value(d1) + p.value(d2) + p.value(d1 - d2)
            })
            .sum();
        assert!((l2.total - want).abs() < 1e-4 * want, "{} {want}", l2.total);
    }
}
