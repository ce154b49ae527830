//! The CPU training engine: forward and backward passes of [`crate::model::HeadPoseNet`]
//! written out by hand on the fast inference engine's layout ([`crate::infer`]), and the same
//! optimiser step as `train`'s burn optimiser (per-tensor gradient-norm clipping, then weight
//! decay, then SGD's momentum without dampening or Adam's update: [`Optim`]).
//!
//! Why: burn's flex autodiff trains this small network at 0.36-0.41x PyTorch's CPU speed
//! (docs/BENCHMARKS.md), most of it spent outside the arithmetic. Here one sample (or one Siamese
//! pair) runs forward and backward on one thread, keeping its activations in cache:
//! - the forward pass is the inference engine's, keeping each layer's output and, for the
//!   pooled layers, which input of each pool window was the maximum (a [`Tape`] a sample;
//!   gradient buffers are per thread, a [`Work`]);
//! - a pooled layer's output gradient reaches exactly one convolution output per pool window
//!   and channel (its maximum), so its weight and input
//!   gradients need a quarter of a dense backward's work: for each channel and kernel row, a
//!   sum of input window rows weighted by those gradients, accumulated in registers
//!   ([`gather`]); for each input window, a weighted sum of kernel rows;
//! - a batch is cut into a fixed number of chunks whose gradients are summed in order, so a
//!   step gives the same result whatever the thread count.
//!
//! Gradients are checked against burn's autodiff on the same weights and inputs (tests below).

use pulp::Simd;
use rayon::prelude::*;

use crate::infer::{FastNet, L, Params, SimdLevel, layer};
use crate::train::{ADAM_BETA_2, ADAM_EPSILON, Optimizer};

/// What the forward pass of one sample keeps for its backward pass.
#[derive(Debug, Clone, Default)]
pub struct Tape {
    /// The input, padded (the backward pass loads whole vectors past a row's end).
    input: Vec<f32>,
    /// Output of each layer (channels last, padded).
    acts: Vec<Vec<f32>>,
    /// Pooled layers: which input of each pool window was the maximum, `[block][py][px]`.
    argmax: Vec<Vec<[f32; L]>>,
}

/// Scratch memory of one worker thread, shared by the samples it runs.
#[derive(Debug, Clone, Default)]
pub struct Work {
    rows: Vec<[f32; L]>,
    /// Gradients with respect to a layer's output and its input.
    da: Vec<f32>,
    dx: Vec<f32>,
    /// Per output value of the layer being differentiated: gradient and source convolution
    /// output (see `output_grads`).
    gq: Vec<f32>,
    sq: Vec<u32>,
    /// Terms of one [`gather`].
    terms: Vec<(f32, u32)>,
}

impl Tape {
    fn fit(&mut self, net: &FastNet, sizes: &[[usize; 3]]) {
        let n = net.layers.len();
        if self.acts.len() != n {
            self.acts = vec![Vec::new(); n];
            self.argmax = vec![Vec::new(); n];
        }
        self.input
            .resize(net.input_size * net.input_size + PAD, 0.0);
        for (i, (l, [_, _, so])) in net.layers.iter().zip(sizes).enumerate() {
            self.acts[i].resize(so * so * l.cout + PAD, 0.0);
            if l.pool {
                self.argmax[i].resize(l.cout.div_ceil(L) * so * so, [0.0; L]);
            }
        }
    }
}

impl Work {
    fn fit(&mut self, net: &FastNet, sizes: &[[usize; 3]]) {
        let (mut max_grad, mut max_out) = (0, 0);
        for (l, [si, _, so]) in net.layers.iter().zip(sizes) {
            max_out = max_out.max(so * so * l.cout);
            max_grad = max_grad.max(so * so * l.cout).max(si * si * l.cin);
        }
        self.rows.resize(net.max_row, [0.0; L]);
        self.da.resize(max_grad, 0.0);
        self.dx.resize(max_grad, 0.0);
        self.gq.resize(max_out, 0.0);
        self.sq.resize(max_out, 0);
    }
}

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
        tape.fit(&self.net, &self.sizes);
        work.fit(&self.net, &self.sizes);
        tape.input[..input.len()].copy_from_slice(input);
        self.net.simd.run(Fwd {
            net: &self.net,
            tape,
            rows: &mut work.rows,
        })
    }

    /// Backward pass of the input whose forward pass is in `tape`: adds the gradient of the
    /// loss with respect to every parameter into `grads`, given `dy`, the loss's gradient
    /// with respect to the three outputs.
    pub fn backward(&self, tape: &Tape, work: &mut Work, dy: [f32; 3], grads: &mut Params) {
        work.fit(&self.net, &self.sizes);
        self.net.simd.run(Bwd {
            t: self,
            tape,
            work,
            dy,
            grads,
        })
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
    /// ([`crate::model::HeadPoseNetConfig::angles_and_jacobian`]), the targets are in that
    /// space, and the gradient goes back through `J^T`. `None` is the identity. `penalty` is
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

/// The optimiser step in burn's order (`burn::optim::Sgd` / `burn::optim::Adam` with
/// `GradientClipping::Norm`): clip each tensor's gradient, add `weight_decay * param`, then
/// SGD with momentum (`v = g` on the first step and `v = momentum * v + (1 - dampening) * g`
/// after, `param -= lr v`) or Adam (burn's update with `beta_1 = momentum`,
/// [`ADAM_BETA_2`], [`ADAM_EPSILON`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Optim {
    pub kind: Optimizer,
    pub momentum: f32,
    pub dampening: f32,
    pub weight_decay: f32,
    pub clip_norm: Option<f32>,
}

/// The optimiser's running state: SGD's velocity or Adam's first moment, Adam's second moment,
/// and the steps taken (Adam's bias correction).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OptimState {
    pub first: Option<Params>,
    pub second: Option<Params>,
    pub steps: u64,
}

impl Optim {
    /// `train`'s optimiser settings.
    pub fn from_config(c: &crate::TrainConfig) -> Self {
        Optim {
            kind: c.optimizer(),
            momentum: c.momentum as f32,
            dampening: c.dampening as f32,
            weight_decay: c.weight_decay as f32,
            clip_norm: c.grad_clip_norm.map(|n| n as f32),
        }
    }

    pub fn step(&self, lr: f32, params: &mut Params, mut grads: Params, state: &mut OptimState) {
        let first_step = state.first.is_none();
        state.steps += 1;
        let m = state.first.get_or_insert_with(|| params.zeros_like());
        // Adam's bias corrections, as burn folds them: `m * c2 / (1 - b1^t) / (sqrt(v) + eps c2)`
        // with `c2 = sqrt(1 - b2^t)`.
        let t = state.steps.min(i32::MAX as u64) as i32;
        let c2 = (1.0 - ADAM_BETA_2.powi(t)).sqrt();
        let factor = c2 / (1.0 - self.momentum.powi(t));
        // Adam's second moments, tensor by tensor beside the parameters; none for SGD.
        let mut seconds = match self.kind {
            Optimizer::Adam => Some(
                state
                    .second
                    .get_or_insert_with(|| params.zeros_like())
                    .tensors_mut(),
            ),
            Optimizer::Sgd => None,
        };
        for ((p, g), m) in params
            .tensors_mut()
            .zip(grads.tensors_mut())
            .zip(m.tensors_mut())
        {
            if let Some(max) = self.clip_norm {
                let norm = g.iter().map(|x| (x * x) as f64).sum::<f64>().sqrt() as f32;
                let coef = (max / (norm + f32::MIN_POSITIVE)).min(1.0);
                if coef < 1.0 {
                    g.iter_mut().for_each(|x| *x *= coef);
                }
            }
            match self.kind {
                Optimizer::Sgd => {
                    for ((p, g), v) in p.iter_mut().zip(g.iter()).zip(m.iter_mut()) {
                        let g = g + self.weight_decay * *p;
                        *v = if first_step {
                            g
                        } else {
                            self.momentum * *v + (1.0 - self.dampening) * g
                        };
                        *p -= lr * *v;
                    }
                }
                Optimizer::Adam => {
                    let v2 = seconds
                        .as_mut()
                        .and_then(|it| it.next())
                        .expect("Adam's second moment has the parameters' shapes");
                    let (b1, b2) = (self.momentum, ADAM_BETA_2);
                    for (((p, g), m), v) in p
                        .iter_mut()
                        .zip(g.iter())
                        .zip(m.iter_mut())
                        .zip(v2.iter_mut())
                    {
                        let g = g + self.weight_decay * *p;
                        *m = b1 * *m + (1.0 - b1) * g;
                        *v = b2 * *v + (1.0 - b2) * g * g;
                        *p -= lr * *m * factor / (v.sqrt() + ADAM_EPSILON * c2);
                    }
                }
            }
        }
    }
}

/// The forward pass for one instruction set (see `infer::Fwd`).
struct Fwd<'a> {
    net: &'a FastNet,
    tape: &'a mut Tape,
    rows: &'a mut [[f32; L]],
}

impl pulp::WithSimd for Fwd<'_> {
    type Output = [f32; 3];

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> [f32; 3] {
        match S::F32_LANES {
            16 => fwd::<S, 8, 2>(simd, self.net, self.tape, self.rows),
            8 => fwd::<S, 3, 4>(simd, self.net, self.tape, self.rows),
            4 => fwd::<S, 2, 8>(simd, self.net, self.tape, self.rows),
            _ => fwd::<S, 1, L>(simd, self.net, self.tape, self.rows),
        }
    }
}

#[inline(always)]
fn fwd<S: Simd, const P: usize, const V: usize>(
    simd: S,
    net: &FastNet,
    tape: &mut Tape,
    rows: &mut [[f32; L]],
) -> [f32; 3] {
    let Tape {
        input,
        acts,
        argmax,
    } = tape;
    let mut s = net.input_size;
    for (i, l) in net.layers.iter().enumerate() {
        let (done, rest) = acts.split_at_mut(i);
        let inp: &[f32] = if i == 0 { input } else { &done[i - 1] };
        let keep = l.pool.then_some(&mut argmax[i][..]);
        s = layer::<S, P, V>(simd, l, inp, s, &mut rest[0], rows, keep);
    }
    let out = &acts[acts.len() - 1];
    [out[0], out[1], out[2]]
}

/// The backward pass for one instruction set.
struct Bwd<'a> {
    t: &'a Trainee,
    tape: &'a Tape,
    work: &'a mut Work,
    dy: [f32; 3],
    grads: &'a mut Params,
}

impl pulp::WithSimd for Bwd<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        bwd(simd, self.t, self.tape, self.work, self.dy, self.grads)
    }
}

/// Floats of padding after every buffer the backward pass reads rows from (activations,
/// weights), so that a row's last vector loads whole; its extra lanes are discarded. One
/// AVX-512 vector would do; [`MAX_ACC`] of them leave room for changes to the row pieces.
const PAD: usize = 16 * MAX_ACC;

/// Most vectors [`gather`] keeps in registers (12 of AVX-512's 32).
const MAX_ACC: usize = 12;

/// `out[j] += sum_i c_i src[base + off_i + j]` for `j < out.len()`, with the sums in `N`
/// registers (`out.len()` needs `N` vectors): each term costs a load and a fused
/// multiply-add per vector, and `out` is read and written once (a first version, one `axpy`
/// per term, loaded, added and stored `out` for every term).
#[inline(always)]
fn gather<S: Simd, const N: usize>(
    simd: S,
    terms: &[(f32, u32)],
    base: usize,
    src: &[f32],
    out: &mut [f32],
) {
    let lanes = S::F32_LANES;
    let zero = simd.splat_f32s(0.0);
    let mut acc = [zero; N];
    if N <= 2 {
        // Few vectors: four independent sums, else each multiply-add waits for the last.
        let mut acc4 = [[zero; N]; 4];
        let quads = terms.chunks_exact(4);
        let rest = quads.remainder();
        for q in quads {
            for (a, &(c, off)) in acc4.iter_mut().zip(q) {
                let cv = simd.splat_f32s(c);
                let (xv, _) = S::as_simd_f32s(&src[base + off as usize..][..N * lanes]);
                for v in 0..N {
                    a[v] = simd.mul_add_f32s(cv, xv[v], a[v]);
                }
            }
        }
        for &(c, off) in rest {
            let cv = simd.splat_f32s(c);
            let (xv, _) = S::as_simd_f32s(&src[base + off as usize..][..N * lanes]);
            for v in 0..N {
                acc4[0][v] = simd.mul_add_f32s(cv, xv[v], acc4[0][v]);
            }
        }
        for v in 0..N {
            acc[v] = simd.add_f32s(
                simd.add_f32s(acc4[0][v], acc4[1][v]),
                simd.add_f32s(acc4[2][v], acc4[3][v]),
            );
        }
    } else {
        for &(c, off) in terms {
            let cv = simd.splat_f32s(c);
            let (xv, _) = S::as_simd_f32s(&src[base + off as usize..][..N * lanes]);
            for v in 0..N {
                acc[v] = simd.mul_add_f32s(cv, xv[v], acc[v]);
            }
        }
    }
    // `out` is N - 1 whole vectors and a part of one, or N whole vectors. Constant indices
    // only: a variable one would keep `acc` in memory instead of registers.
    let (oh, ot) = S::as_mut_simd_f32s(out);
    for v in 0..N - 1 {
        oh[v] = simd.add_f32s(oh[v], acc[v]);
    }
    if ot.is_empty() {
        oh[N - 1] = simd.add_f32s(oh[N - 1], acc[N - 1]);
    } else {
        let r = simd.add_f32s(simd.partial_load_f32s(ot), acc[N - 1]);
        simd.partial_store_f32s(ot, r);
    }
}

/// [`gather`] of all `K` kernel rows of each term at once, for rows of at most one vector
/// (the first layer's 5 floats): `K` independent sums and one pass over the terms, instead of
/// `K` passes each waiting on one sum.
#[inline(always)]
fn gather_patch<S: Simd, const K: usize>(
    simd: S,
    terms: &[(f32, u32)],
    row: usize,
    src: &[f32],
    out: &mut [f32],
) {
    let lanes = S::F32_LANES;
    let kc = out.len() / K;
    let zero = simd.splat_f32s(0.0);
    let mut acc = [zero; K];
    for &(c, off) in terms {
        let cv = simd.splat_f32s(c);
        let x = &src[off as usize..][..(K - 1) * row + lanes];
        for ky in 0..K {
            let (xv, _) = S::as_simd_f32s(&x[ky * row..][..lanes]);
            acc[ky] = simd.mul_add_f32s(cv, xv[0], acc[ky]);
        }
    }
    for ky in 0..K {
        let o = &mut out[ky * kc..(ky + 1) * kc];
        let r = simd.add_f32s(simd.partial_load_f32s(o), acc[ky]);
        simd.partial_store_f32s(o, r);
    }
}

/// [`gather`] for any row length, in pieces of at most [`MAX_ACC`] vectors.
#[inline(always)]
fn gather_row<S: Simd>(simd: S, terms: &[(f32, u32)], base: usize, src: &[f32], out: &mut [f32]) {
    let lanes = S::F32_LANES;
    let mut done = 0;
    while done < out.len() {
        let n = (out.len() - done).min(MAX_ACC * lanes);
        let (b, o) = (base + done, &mut out[done..done + n]);
        match n.div_ceil(lanes) {
            1 => gather::<S, 1>(simd, terms, b, src, o),
            2 => gather::<S, 2>(simd, terms, b, src, o),
            3 => gather::<S, 3>(simd, terms, b, src, o),
            4 => gather::<S, 4>(simd, terms, b, src, o),
            5 => gather::<S, 5>(simd, terms, b, src, o),
            6 => gather::<S, 6>(simd, terms, b, src, o),
            7 => gather::<S, 7>(simd, terms, b, src, o),
            8 => gather::<S, 8>(simd, terms, b, src, o),
            9 => gather::<S, 9>(simd, terms, b, src, o),
            10 => gather::<S, 10>(simd, terms, b, src, o),
            11 => gather::<S, 11>(simd, terms, b, src, o),
            _ => gather::<S, MAX_ACC>(simd, terms, b, src, o),
        }
        done += n;
    }
}

/// For every output value `(q, co)` of a layer: the gradient with respect to the convolution
/// output behind it (through tanh) into `gq[q * cout + co]`, and which convolution output that
/// is (the pool's maximum) into `sq`; bias gradients added to `gb`.
#[allow(clippy::too_many_arguments)]
fn output_grads(
    tanh: bool,
    pool: bool,
    da: &[f32],
    a: &[f32],
    argmax: &[[f32; L]],
    o: usize,
    so: usize,
    cout: usize,
    gq: &mut [f32],
    sq: &mut [u32],
    gb: &mut [f32],
) {
    for q in 0..so * so {
        let (py, px) = (q / so, q % so);
        for co in 0..cout {
            let i = q * cout + co;
            let g = if tanh {
                da[i] * (1.0 - a[i] * a[i])
            } else {
                da[i]
            };
            gq[i] = g;
            gb[co] += g;
            sq[i] = if pool {
                let m = argmax[(co / L) * so * so + q][co % L] as usize;
                ((2 * py + m / 2) * o + 2 * px + m % 2) as u32
            } else {
                (py * o + px) as u32
            };
        }
    }
}

#[inline(always)]
fn bwd<S: Simd>(
    simd: S,
    t: &Trainee,
    tape: &Tape,
    work: &mut Work,
    dy: [f32; 3],
    grads: &mut Params,
) {
    let Tape {
        input,
        acts,
        argmax,
    } = tape;
    let Work {
        da,
        dx,
        gq,
        sq,
        terms,
        ..
    } = work;
    let nl = t.net.layers.len();
    da[..3].copy_from_slice(&dy);
    for li in (0..nl).rev() {
        let l = &t.net.layers[li];
        let [si, o, so] = t.sizes[li];
        let (k, cin, cout) = (l.k, l.cin, l.cout);
        let nq = so * so;
        let (gw, gb) = (&mut grads.w[li], &mut grads.b[li]);
        output_grads(
            l.tanh,
            l.pool,
            da,
            &acts[li],
            &argmax[li],
            o,
            so,
            cout,
            gq,
            sq,
            gb,
        );
        let kc = k * cin;
        let row = si * cin;
        let x: &[f32] = if li == 0 { input } else { &acts[li - 1] };
        // Input offset of the window of convolution output `c`.
        let window = |c: u32| ((c as usize / o) * si + c as usize % o) * cin;
        // Weights: for each output channel and kernel row, the sum over output values of
        // gradient x input window row.
        for co in 0..cout {
            terms.clear();
            for q in 0..nq {
                let g = gq[q * cout + co];
                if g != 0.0 {
                    terms.push((g, window(sq[q * cout + co]) as u32));
                }
            }
            let gr = &mut gw[co * k * kc..][..k * kc];
            match (kc <= S::F32_LANES, k) {
                (true, 3) => gather_patch::<S, 3>(simd, terms, row, x, gr),
                (true, 4) => gather_patch::<S, 4>(simd, terms, row, x, gr),
                (true, 5) => gather_patch::<S, 5>(simd, terms, row, x, gr),
                _ => {
                    for ky in 0..k {
                        gather_row(simd, terms, ky * row, x, &mut gr[ky * kc..(ky + 1) * kc]);
                    }
                }
            }
        }
        if li == 0 {
            break;
        }
        // Input: for each output position and each distinct window behind it (up to four
        // with a pool), the sum over channels of gradient x kernel row.
        let dxs = &mut dx[..si * si * cin];
        dxs.fill(0.0);
        let w = &t.wpad[li];
        // Windows in an order where consecutive ones do not overlap (one pool offset and every
        // `stride`-th output column at a time), so that no load waits on the stores of the
        // window just before it.
        let f = if l.pool { 2 } else { 1 };
        let stride = k.div_ceil(f);
        let offsets: &[(usize, usize)] = if l.pool {
            &[(0, 0), (0, 1), (1, 0), (1, 1)]
        } else {
            &[(0, 0)]
        };
        for &(oy, ox) in offsets {
            for phase in 0..stride.min(so) {
                for py in 0..so {
                    for px in (phase..so).step_by(stride) {
                        let q = py * so + px;
                        let c = ((f * py + oy) * o + f * px + ox) as u32;
                        let sqs = &sq[q * cout..][..cout];
                        let gqs = &gq[q * cout..][..cout];
                        terms.clear();
                        for co in 0..cout {
                            if sqs[co] == c && gqs[co] != 0.0 {
                                terms.push((gqs[co], (co * k * kc) as u32));
                            }
                        }
                        if terms.is_empty() {
                            continue;
                        }
                        let off = window(c);
                        for ky in 0..k {
                            let r = off + ky * row;
                            gather_row(simd, terms, ky * kc, w, &mut dxs[r..r + kc]);
                        }
                    }
                }
            }
        }
        std::mem::swap(da, dx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::HeadPoseNetConfig;
    use burn::module::Module;
    use burn::optim::GradientsParams;
    use burn::tensor::{Device, Distribution, Tensor, TensorData};

    fn random_inputs(n: usize, device: &Device) -> Vec<f32> {
        Tensor::<4>::random([n, 1, 64, 64], Distribution::Normal(0.0, 1.0), device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap()
    }

    fn targets(n: usize) -> Vec<[f32; 3]> {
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

    fn max_rel_diff(a: &Params, b: &Params) -> f32 {
        let mut worst = 0.0f32;
        for (x, y) in a.tensors().zip(b.tensors()) {
            let scale = y.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-6);
            for (p, q) in x.iter().zip(y) {
                worst = worst.max((p - q).abs() / scale);
            }
        }
        worst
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

    /// A trainee of the paper's network drawn from `seed`, and the device that drew it.
    fn paper_trainee(seed: u64) -> (Trainee, Device) {
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let net = cfg.init_seeded(&device, seed);
        let t = Trainee::new(Params::from_burn(&net, &cfg).unwrap()).unwrap();
        (t, device)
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
    fn angle_weights_scale_each_angles_pull() {
        use crate::train::{AngleWeights, TrainConfig};
        let (t, device) = paper_trainee(23);
        let n = 8;
        let x = random_inputs(n, &device);
        let y = targets(n);
        let weighted = |pitch, roll, yaw| {
            let cfg =
                TrainConfig::new().with_angle_weights(Some(AngleWeights { pitch, roll, yaw }));
            cfg.validate().unwrap();
            assert!(cfg.loss_has_head());
            let ty: Vec<[f32; 3]> = y
                .iter()
                .map(|v| cfg.loss_target(v.map(|a| a as f64 * 90.0)))
                .collect();
            let ex: Vec<Example<'_>> = x.chunks(4096).zip(ty).collect();
            let head = |f: [f32; 3]| cfg.loss_space(f);
            let (g, l) =
                t.gradients_through(&ex[..4], Some(&ex[4..]), 0.5, Some(&head), Penalty::Squared);
            (g, l.total)
        };
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        // Equal weights w: w times the paper's loss and gradient, in every Siamese term.
        let (g1, StepLoss { total: l1 }) = t.gradients(&ex[..4], Some(&ex[4..]), 0.5);
        let (g4, l4) = weighted(4.0, 4.0, 4.0);
        let mut g1x4 = g1.zeros_like();
        for (d, s) in g1x4.tensors_mut().zip(g1.tensors()) {
            for (a, b) in d.iter_mut().zip(s) {
                *a = 4.0 * b;
            }
        }
        assert!(max_rel_diff(&g4, &g1x4) < 1e-4);
        assert!((l4 - 4.0 * l1).abs() < 1e-4 * l4, "{l4} {l1}");
        // Only pitch weighed (output 0): the pull of targets whose yaw and roll are the outputs.
        let (mut tape, mut work) = (Tape::default(), Work::default());
        let pitch_only: Vec<[f32; 3]> = x
            .chunks(4096)
            .zip(&y)
            .map(|(xi, yi)| {
                let f = t.forward(xi, &mut tape, &mut work);
                [yi[0], f[1], f[2]]
            })
            .collect();
        let ep: Vec<Example<'_>> = x.chunks(4096).zip(pitch_only).collect();
        let (gp, _) = t.gradients(&ep[..4], Some(&ep[4..]), 0.5);
        let (gw, _) = weighted(1.0, 0.0, 0.0);
        assert!(max_rel_diff(&gw, &gp) < 1e-4);
        // Bad weights are refused.
        for w in [[-1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [f64::NAN, 1.0, 1.0]] {
            let cfg = TrainConfig::new().with_angle_weights(Some(AngleWeights {
                pitch: w[0],
                roll: w[1],
                yaw: w[2],
            }));
            assert!(
                cfg.validate()
                    .unwrap_err()
                    .to_string()
                    .contains("--angle-weights")
            );
        }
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

    /// Three steps of `tc`'s optimiser at rates `lrs` on both engines end at the same weights:
    /// within `tol`, but for at most `allowed_over` of them, and none beyond `max_diff`.
    fn optimiser_step_matches_burn(
        tc: crate::TrainConfig,
        lrs: [f32; 3],
        tol: f32,
        allowed_over: usize,
        max_diff: f32,
    ) {
        let cfg = HeadPoseNetConfig::new();
        let ad = Device::flex().autodiff();
        let mut net = cfg.init_seeded(&ad, 3);
        let n = 4;
        let x = random_inputs(n, &ad);
        let y = targets(n);
        let fast = Optim::from_config(&tc);
        let mut optim = tc.burn_optimizer();
        let start = Params::from_burn(&net, &cfg).unwrap();
        let mut t = Trainee::new(start.clone()).unwrap();
        let mut state = OptimState::default();
        let ex: Vec<Example<'_>> = x.chunks(4096).zip(y.iter().copied()).collect();
        for lr in lrs {
            let (g, _) = t.gradients(&ex, None, 1.0);
            t.step(&fast, lr, g, &mut state);
            let xt = Tensor::<4>::from_data(TensorData::new(x.clone(), [n, 1, 64, 64]), &ad);
            let yt = Tensor::<2>::from_data(
                TensorData::new(y.iter().flatten().copied().collect(), [n, 3]),
                &ad,
            );
            let d = net.forward(xt) - yt;
            let loss = (d.clone() * d).sum();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            net = optim.step(lr as f64, net, grads);
        }
        assert_eq!(state.steps, 3);
        let want = Params::from_burn(&net.valid(), &cfg).unwrap();
        let mut diffs: Vec<f32> = t
            .params
            .tensors()
            .zip(want.tensors())
            .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs()))
            .collect();
        diffs.sort_by(f32::total_cmp);
        let (n, worst) = (diffs.len(), diffs[diffs.len() - 1]);
        let over = diffs.iter().filter(|&&d| d > tol).count();
        assert!(
            over <= allowed_over,
            "{over} of {n} parameters differ by more than {tol} after three steps (worst {worst})"
        );
        assert!(worst < max_diff, "worst difference {worst}");
        // And they moved.
        assert_ne!(start, t.params);
    }

    #[test]
    fn sgd_step_matches_burn() {
        // train's defaults (momentum 0.9 without dampening, weight decay 5e-4, clipping 1.0),
        // with large steps, so that clipping, decay and momentum all matter.
        optimiser_step_matches_burn(crate::TrainConfig::new(), [0.1, 0.05, 0.02], 1e-4, 0, 1e-4);
    }

    #[test]
    fn adam_step_matches_burn() {
        // Adam moves each weight by about lr a step whatever its gradient's size, so these
        // rates are large for it; decay and clipping as train's defaults. It divides by the
        // gradient's own size, so a weight whose gradient is near zero steps by what the last
        // bits of the two engines' differently ordered sums say (measured: 2 of 88,809 weights
        // differ by more than 1e-5, the worst by 1.1e-4, a hundredth of a step).
        let tc = crate::TrainConfig::new().with_optimizer(Some(crate::train::Optimizer::Adam));
        optimiser_step_matches_burn(tc, [0.01, 0.005, 0.002], 1e-5, 10, 1e-3);
    }

    #[test]
    fn adam_first_step_moves_every_weight_by_lr() {
        // With bias correction Adam's first step is lr * g / (|g| + eps): lr against the
        // gradient's sign, for every weight with a gradient well above epsilon.
        let optim = Optim {
            kind: crate::train::Optimizer::Adam,
            momentum: 0.9,
            dampening: 0.0,
            weight_decay: 0.0,
            clip_norm: None,
        };
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let start = Params::from_burn(&cfg.init_seeded(&device, 5), &cfg).unwrap();
        let mut grads = start.zeros_like();
        for (k, v) in grads.tensors_mut().enumerate() {
            for (i, g) in v.iter_mut().enumerate() {
                *g = if (i + k) % 2 == 0 { 1e-3 } else { -0.5 } * (1 + i % 7) as f32;
            }
        }
        let (mut p, mut state) = (start.clone(), OptimState::default());
        optim.step(0.01, &mut p, grads.clone(), &mut state);
        for ((a, b), g) in p.tensors().zip(start.tensors()).zip(grads.tensors()) {
            for ((a, b), g) in a.iter().zip(b).zip(g) {
                let want = b - 0.01 * g.signum();
                assert!((a - want).abs() < 1e-6, "{a} vs {want} (gradient {g})");
            }
        }
        assert!(state.second.is_some());
        // SGD keeps no second moment.
        let sgd = Optim {
            kind: crate::train::Optimizer::Sgd,
            ..optim
        };
        let (mut p, mut s) = (start.clone(), OptimState::default());
        sgd.step(0.01, &mut p, grads, &mut s);
        assert!(s.second.is_none() && s.first.is_some());
    }

    #[test]
    fn params_round_trip_through_burn() {
        let cfg = HeadPoseNetConfig::new();
        let device = Device::flex();
        let net = cfg.init_seeded(&device, 9);
        let p = Params::from_burn(&net, &cfg).unwrap();
        let mut q = p.clone();
        for v in q.tensors_mut() {
            v.iter_mut().for_each(|x| *x = *x * 2.0 + 0.01);
        }
        let back = Params::from_burn(&q.to_burn(net), &cfg).unwrap();
        assert_eq!(back, q);
    }
}
