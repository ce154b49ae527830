//! The inference pass ([`FastNet`]): the same function as burn's forward pass of a trained
//! [`HeadPoseNet`], computed with direct convolutions on channels-last (HWC) activations.
//!
//! - Weights are copied out of the parameters once ([`FastNet::from_params`]) into blocks of 32
//!   output channels (zero-padded), laid out `[ky][kx][cin] -> [f32; 32]`, so that for one
//!   kernel row the input window of an output pixel and the weights are both contiguous.
//! - The kernel computes `P` neighbouring output pixels x 32 channels at a time (a register
//!   tile: each input value is broadcast against 32 weights, each weight vector is reused for
//!   `P` pixels) with pulp's vector types and fused multiply-adds, inside [`pulp`]'s runtime
//!   dispatch: 8 pixels x 2 vectors on AVX-512, 3 x 4 on AVX2 + FMA, without `unsafe` here.
//! - The 2x2 max-pool is fused into the convolution (two conv rows, then the max), followed by
//!   tanh on the pooled values only, as in [`crate::model`]. The fully connected layers are 1x1
//!   convolutions on the 1x1 feature map.
//! - tanh is a rational minimax approximation ([`super::simd::tanh_approx`]), vectorisable,
//!   within 1e-6 of `f32::tanh` (tested).
//!
//! One frame runs on one thread; a batch runs its frames in parallel with rayon
//! ([`FastNet::forward_batch`]). The training pass ([`super::backward`]) runs the same
//! `layer` kernel, keeping what its backward pass needs.

use anyhow::Result;
use pulp::Simd;
use rayon::prelude::*;

use super::params::{LayerShape, Params};
use super::simd::{SimdLevel, tanh_simd};
use crate::model::{HeadPoseNet, HeadPoseNetConfig};

/// Output channels per weight block (two AVX-512 registers, four AVX2 registers).
pub(crate) const L: usize = 32;

/// One layer with its weights in blocks of [`L`] output channels (zero-padded).
#[derive(Debug, Clone)]
pub(crate) struct Layer {
    pub(crate) k: usize,
    pub(crate) cin: usize,
    pub(crate) cout: usize,
    pub(crate) pool: bool,
    pub(crate) tanh: bool,
    /// Per block: `k * k * cin` weight vectors (`[ky][kx][cin]`) and the bias.
    blocks: Vec<(Vec<[f32; L]>, [f32; L])>,
}

impl Layer {
    /// From `w[co][ky][kx][ci]` and `b[co]` ([`Params`]' layout).
    fn new(sh: LayerShape, w: &[f32], b: &[f32]) -> Self {
        let LayerShape {
            k,
            cin,
            cout,
            pool,
            tanh,
        } = sh;
        let kkc = k * k * cin;
        assert_eq!(w.len(), cout * kkc);
        assert_eq!(b.len(), cout);
        let blocks = (0..cout.div_ceil(L))
            .map(|blk| {
                let mut ws = vec![[0.0f32; L]; kkc];
                let mut bias = [0.0f32; L];
                for j in 0..L {
                    let co = blk * L + j;
                    if co >= cout {
                        break;
                    }
                    bias[j] = b[co];
                    for (t, v) in ws.iter_mut().enumerate() {
                        v[j] = w[co * kkc + t];
                    }
                }
                (ws, bias)
            })
            .collect();
        Layer {
            k,
            cin,
            cout,
            pool,
            tanh,
            blocks,
        }
    }
}

/// The trained network's weights, ready for [`FastNet::forward`].
#[derive(Debug, Clone)]
pub struct FastNet {
    pub(crate) layers: Vec<Layer>,
    pub(crate) input_size: usize,
    /// Largest activation (floats) between two layers, for the scratch buffers.
    max_act: usize,
    /// Largest conv output row (pixels), for the row buffers.
    pub(crate) max_row: usize,
    pub(crate) simd: SimdLevel,
}

/// Scratch memory of one worker (reused across frames).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    a: Vec<f32>,
    b: Vec<f32>,
    rows: Vec<[f32; L]>,
}

impl FastNet {
    /// Copy the weights out of a burn network (any backend).
    pub fn from_burn(net: &HeadPoseNet, cfg: &HeadPoseNetConfig) -> Result<Self> {
        Self::from_params(&Params::from_burn(net, cfg)?)
    }

    /// The engine for these parameters (checked: shapes chain, 3 outputs).
    pub fn from_params(p: &Params) -> Result<Self> {
        let sizes = p.sizes()?;
        let layers = (0..p.shapes.len())
            .map(|i| Layer::new(p.shapes[i], &p.w[i], &p.b[i]))
            .collect::<Vec<_>>();
        let mut max_act = p.input_size * p.input_size;
        let mut max_row = 0;
        for (l, [_, o, so]) in layers.iter().zip(&sizes) {
            max_row = max_row.max(2 * o);
            max_act = max_act.max(so * so * l.cout);
        }
        Ok(FastNet {
            layers,
            input_size: p.input_size,
            max_act,
            max_row,
            simd: SimdLevel::Best,
        })
    }

    /// The same engine on another instruction set (tests).
    pub fn with_simd(mut self, level: SimdLevel) -> Self {
        self.simd = level;
        self
    }

    /// Pixels of one input (`input_size`²).
    pub fn input_len(&self) -> usize {
        self.input_size * self.input_size
    }

    /// One frame: a normalised `input_size` x `input_size` crop (row-major) -> the three
    /// outputs, as burn's `forward` (scaled angles).
    pub fn forward(&self, input: &[f32], scratch: &mut Scratch) -> [f32; 3] {
        assert_eq!(input.len(), self.input_len(), "input size");
        if scratch.a.len() < self.max_act {
            scratch.a.resize(self.max_act, 0.0);
            scratch.b.resize(self.max_act, 0.0);
        }
        if scratch.rows.len() < self.max_row {
            scratch.rows.resize(self.max_row, [0.0; L]);
        }
        self.simd.run(Fwd {
            net: self,
            input,
            scratch,
        })
    }

    /// A batch of frames (`n * input_len()` floats), in parallel over frames with rayon.
    pub fn forward_batch(&self, inputs: &[f32]) -> Vec<[f32; 3]> {
        let n = self.input_len();
        assert_eq!(inputs.len() % n, 0, "batch of whole frames");
        inputs
            .par_chunks_exact(n)
            .map_init(Scratch::default, |s, x| self.forward(x, s))
            .collect()
    }

    /// The whole pass for one instruction set `S`, `P` output pixels x `V` vectors (= [`L`]
    /// channels) per register tile.
    #[inline(always)]
    fn forward_simd<S: Simd, const P: usize, const V: usize>(
        &self,
        simd: S,
        input: &[f32],
        scratch: &mut Scratch,
    ) -> [f32; 3] {
        let Scratch { a, b, rows } = scratch;
        a[..input.len()].copy_from_slice(input);
        let (mut src, mut dst) = (a, b);
        let mut s = self.input_size;
        for l in &self.layers {
            s = layer::<S, P, V>(simd, l, &src[..], s, &mut dst[..], rows, None);
            std::mem::swap(&mut src, &mut dst);
        }
        [src[0], src[1], src[2]]
    }
}

/// One forward pass as a [`pulp::WithSimd`] operation: `with_simd` is inlined into pulp's
/// `#[target_feature]` function and everything below it is `#[inline(always)]`, so the whole
/// pass is compiled for that instruction set (a closure would not be: its body is a separate
/// function without the target features). The arithmetic is written with pulp's vector types
/// (`S::f32s`) rather than left to the auto-vectoriser: the same tile as plain loops over
/// `[f32; 32]` arrays measured 7.8 ms a frame, 2x slower than burn flex.
struct Fwd<'a> {
    net: &'a FastNet,
    input: &'a [f32],
    scratch: &'a mut Scratch,
}

impl pulp::WithSimd for Fwd<'_> {
    type Output = [f32; 3];

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> [f32; 3] {
        let (net, x, s) = (self.net, self.input, self.scratch);
        // Register tiles: AVX-512 has 32 vector registers (8 x 2 accumulators), AVX2 16
        // (3 x 4), the scalar fallback keeps one pixel.
        match S::F32_LANES {
            16 => net.forward_simd::<S, 8, 2>(simd, x, s),
            8 => net.forward_simd::<S, 3, 4>(simd, x, s),
            4 => net.forward_simd::<S, 2, 8>(simd, x, s),
            _ => net.forward_simd::<S, 1, L>(simd, x, s),
        }
    }
}

/// [`L`] floats as `V` vectors.
#[inline(always)]
pub(crate) fn load<S: Simd, const V: usize>(x: &[f32; L]) -> [S::f32s; V] {
    let (head, _) = S::as_simd_f32s(&x[..]);
    // A copy, not `array::from_fn` (a closure: see [`act`]).
    let mut out = [head[0]; V];
    out.copy_from_slice(&head[..V]);
    out
}

#[inline(always)]
pub(crate) fn store<S: Simd, const V: usize>(out: &mut [f32; L], v: &[S::f32s; V]) {
    let (head, _) = S::as_mut_simd_f32s(&mut out[..]);
    head[..V].copy_from_slice(v);
}

/// `P` output pixels (row `oy`, columns `ox..ox + P`) of one weight block.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile<S: Simd, const P: usize, const V: usize>(
    simd: S,
    inp: &[f32],
    w_in: usize,
    l: &Layer,
    ws: &[[f32; L]],
    bias: &[f32; L],
    oy: usize,
    ox: usize,
    out: &mut [[f32; L]],
) {
    let (k, cin) = (l.k, l.cin);
    let kc = k * cin;
    let mut acc = [load::<S, V>(bias); P];
    for ky in 0..k {
        let base = ((oy + ky) * w_in + ox) * cin;
        // The window of pixel p for this kernel row is inp[base + p cin ..][..k cin].
        let x = &inp[base..base + (P - 1) * cin + kc];
        let wk = &ws[ky * kc..(ky + 1) * kc];
        for (t, w) in wk.iter().enumerate() {
            let wv = load::<S, V>(w);
            for (p, a) in acc.iter_mut().enumerate() {
                let xv = simd.splat_f32s(x[p * cin + t]);
                for v in 0..V {
                    a[v] = simd.mul_add_f32s(xv, wv[v], a[v]);
                }
            }
        }
    }
    for (o, a) in out[..P].iter_mut().zip(&acc) {
        store::<S, V>(o, a);
    }
}

/// One output row of one block into `out[..ow]`, in tiles of `P` pixels, then 4, 2, 1.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn conv_row<S: Simd, const P: usize, const V: usize>(
    simd: S,
    inp: &[f32],
    w_in: usize,
    ow: usize,
    l: &Layer,
    blk: &(Vec<[f32; L]>, [f32; L]),
    oy: usize,
    out: &mut [[f32; L]],
) {
    let (ws, bias) = (&blk.0[..], &blk.1);
    let mut ox = 0;
    while ox + P <= ow {
        tile::<S, P, V>(simd, inp, w_in, l, ws, bias, oy, ox, &mut out[ox..]);
        ox += P;
    }
    if P > 4 && ox + 4 <= ow {
        tile::<S, 4, V>(simd, inp, w_in, l, ws, bias, oy, ox, &mut out[ox..]);
        ox += 4;
    }
    while P > 2 && ox + 2 <= ow {
        tile::<S, 2, V>(simd, inp, w_in, l, ws, bias, oy, ox, &mut out[ox..]);
        ox += 2;
    }
    while ox < ow {
        tile::<S, 1, V>(simd, inp, w_in, l, ws, bias, oy, ox, &mut out[ox..]);
        ox += 1;
    }
}

/// One layer: `inp` is `s x s x cin` (HWC); writes `s' x s' x cout` into `out`, returns `s'`.
/// With `keep` (training), a pooled layer records which of the four inputs of each pool
/// window was its maximum (0 to 3, row by row, as floats), `[block][py][px] -> [f32; L]`,
/// for the backward pass.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn layer<S: Simd, const P: usize, const V: usize>(
    simd: S,
    l: &Layer,
    inp: &[f32],
    s: usize,
    out: &mut [f32],
    rows: &mut [[f32; L]],
    mut keep: Option<&mut [[f32; L]]>,
) -> usize {
    let o = s - l.k + 1;
    let cout = l.cout;
    let (r0s, r1s) = rows.split_at_mut(o);
    let r1s = &mut r1s[..o];
    let mut m = [0.0f32; L];
    let (zero, one) = (simd.splat_f32s(0.0), simd.splat_f32s(1.0));
    let (two, three) = (simd.splat_f32s(2.0), simd.splat_f32s(3.0));
    for (bi, blk) in l.blocks.iter().enumerate() {
        let c0 = bi * L;
        let nc = L.min(cout - c0);
        if l.pool {
            let p = o / 2;
            for py in 0..p {
                conv_row::<S, P, V>(simd, inp, s, o, l, blk, 2 * py, r0s);
                conv_row::<S, P, V>(simd, inp, s, o, l, blk, 2 * py + 1, r1s);
                for px in 0..p {
                    let a = load::<S, V>(&r0s[2 * px]);
                    let b = load::<S, V>(&r0s[2 * px + 1]);
                    let c = load::<S, V>(&r1s[2 * px]);
                    let d = load::<S, V>(&r1s[2 * px + 1]);
                    let mut mx = a;
                    for v in 0..V {
                        mx[v] = simd.max_f32s(simd.max_f32s(a[v], b[v]), simd.max_f32s(c[v], d[v]));
                    }
                    if let Some(z) = keep.as_deref_mut() {
                        // Which of the four was the maximum (the first of equal values).
                        let mut idx = mx;
                        for v in 0..V {
                            let mut i = three;
                            i = simd.select_f32s(simd.equal_f32s(c[v], mx[v]), two, i);
                            i = simd.select_f32s(simd.equal_f32s(b[v], mx[v]), one, i);
                            i = simd.select_f32s(simd.equal_f32s(a[v], mx[v]), zero, i);
                            idx[v] = i;
                        }
                        store::<S, V>(&mut z[(bi * p + py) * p + px], &idx);
                    }
                    act::<S, V>(simd, l.tanh, &mut m, &mut mx);
                    out[(py * p + px) * cout + c0..][..nc].copy_from_slice(&m[..nc]);
                }
            }
        } else {
            for oy in 0..o {
                conv_row::<S, P, V>(simd, inp, s, o, l, blk, oy, r0s);
                for ox in 0..o {
                    act::<S, V>(simd, l.tanh, &mut m, &mut load::<S, V>(&r0s[ox]));
                    out[(oy * o + ox) * cout + c0..][..nc].copy_from_slice(&m[..nc]);
                }
            }
        }
    }
    if l.pool { o / 2 } else { o }
}

/// tanh (if `tanh`) of `v`, stored into `m`. A function, not a closure or `array::map`: a
/// closure body is compiled without the target features of the `pulp` dispatch around it, so
/// the vector operations inside would become calls (measured: 15 % of a training forward pass).
#[inline(always)]
fn act<S: Simd, const V: usize>(simd: S, tanh: bool, m: &mut [f32; L], v: &mut [S::f32s; V]) {
    if tanh {
        for x in v.iter_mut() {
            *x = tanh_simd(simd, *x);
        }
    }
    store::<S, V>(m, v);
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution, Tensor, TensorData};

    #[test]
    fn widening_keeps_the_function_with_new_units_that_differ() {
        let device = Device::flex();
        let cfg = HeadPoseNetConfig::new();
        let narrow = Params::from_burn(&cfg.init_seeded(&device, 7), &cfg).unwrap();
        let wide_cfg = HeadPoseNetConfig::new()
            .with_filters(37)
            .with_features(240)
            .with_hidden(100);
        assert!(cfg.widens_to(&wide_cfg) && !wide_cfg.widens_to(&cfg) && !cfg.widens_to(&cfg));
        let x: Vec<f32> = (0..3 * 64 * 64)
            .map(|i| ((i * 7919 % 1000) as f32 / 500.0 - 1.0) * 1.5)
            .collect();
        let want = FastNet::from_params(&narrow).unwrap().forward_batch(&x);
        let exact = narrow.widened_to(&wide_cfg, 0.0, 1).unwrap();
        let widths: Vec<usize> = exact.shapes.iter().map(|s| s.cout).collect();
        assert_eq!(widths, [37, 37, 37, 37, 240, 100, 3]);
        let diff = |p: &Params| {
            let got = FastNet::from_params(p).unwrap().forward_batch(&x);
            got.iter()
                .flatten()
                .zip(want.iter().flatten())
                .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()))
        };
        assert!(
            diff(&exact) < 1e-5,
            "widened without noise: {}",
            diff(&exact)
        );
        // It also survives the round trip through a burn module of the wider architecture.
        let back = Params::from_burn(&exact.to_burn(wide_cfg.init(&device)), &wide_cfg).unwrap();
        assert_eq!(back, exact);
        let noisy = narrow.widened_to(&wide_cfg, 0.5, 1).unwrap();
        assert!(diff(&noisy) < 1e-5, "widened with noise: {}", diff(&noisy));
        // The new units are not copies of the old ones; the old ones are untouched.
        let kkc = 25 * 37;
        assert_eq!(noisy.w[1][..30 * kkc], exact.w[1][..30 * kkc]);
        assert_ne!(noisy.w[1][30 * kkc..], exact.w[1][30 * kkc..]);
        assert!(narrow.widened(6, 4, 0.0, 1).is_err());
        assert!(exact.widened(0, 30, 0.0, 1).is_err());
    }

    fn burn_forward(net: &HeadPoseNet, x: &[f32], n: usize, device: &Device) -> Vec<f32> {
        let t = Tensor::<4>::from_data(TensorData::new(x.to_vec(), [n, 1, 64, 64]), device);
        net.forward(t).into_data().try_to_vec::<f32>().unwrap()
    }

    fn check(exp_tanh: bool, seed: u64) {
        let device = Device::flex();
        let cfg = HeadPoseNetConfig::new().with_exp_tanh(exp_tanh);
        let net = cfg.init_seeded(&device, seed);
        let fast = FastNet::from_burn(&net, &cfg).unwrap();
        let n = 5;
        let x = Tensor::<4>::random([n, 1, 64, 64], Distribution::Normal(0.0, 1.0), &device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let want = burn_forward(&net, &x, n, &device);
        for level in [SimdLevel::Avx2, SimdLevel::Scalar] {
            let other = fast.clone().with_simd(level).forward_batch(&x);
            let d = other
                .iter()
                .flatten()
                .zip(&want)
                .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(d < 1e-4, "{level:?}: max abs diff {d}");
        }
        let got = fast.forward_batch(&x);
        let mut scratch = Scratch::default();
        let mut worst = 0.0f32;
        for i in 0..n {
            let one = fast.forward(&x[i * 4096..(i + 1) * 4096], &mut scratch);
            assert_eq!(one, got[i], "batch and single frame differ");
            for k in 0..3 {
                worst = worst.max((got[i][k] - want[i * 3 + k]).abs());
            }
        }
        // Outputs of a random network are small; also make sure they are not all ~0.
        let spread = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(spread > 1e-3, "degenerate outputs {want:?}");
        assert!(worst < 1e-4, "max abs diff {worst} (exp_tanh {exp_tanh})");
    }

    #[test]
    fn matches_burn_on_random_weights() {
        check(true, 1);
        check(false, 2);
        check(true, 3);
    }

    #[test]
    fn matches_burn_with_large_weights() {
        // Scale every parameter up so that the tanh layers saturate and pre-activations are
        // large: the harder case for the tanh approximation and accumulation order.
        let device = Device::flex();
        let cfg = HeadPoseNetConfig::new();
        let net = cfg.init_seeded(&device, 7);
        let net = burn::module::Module::map(net, &mut Scale(3.0));
        let fast = FastNet::from_burn(&net, &cfg).unwrap();
        let x = Tensor::<4>::random([3, 1, 64, 64], Distribution::Normal(0.0, 2.0), &device)
            .into_data()
            .try_to_vec::<f32>()
            .unwrap();
        let want = burn_forward(&net, &x, 3, &device);
        let got = fast.forward_batch(&x);
        for i in 0..3 {
            for k in 0..3 {
                let d = (got[i][k] - want[i * 3 + k]).abs();
                assert!(d < 1e-4 * want[i * 3 + k].abs().max(1.0), "{d}");
            }
        }
    }

    struct Scale(f32);

    impl burn::module::ModuleMapper for Scale {
        fn map_float<const D: usize>(
            &mut self,
            param: burn::module::Param<Tensor<D>>,
        ) -> burn::module::Param<Tensor<D>> {
            let s = self.0;
            param.map(|t| t.mul_scalar(s))
        }
    }

    #[test]
    fn rejects_a_network_of_another_shape() {
        let device = Device::flex();
        let cfg = HeadPoseNetConfig::new();
        let net = cfg.init(&device);
        let bad = cfg.clone().with_input_size(72);
        assert!(FastNet::from_burn(&net, &bad).is_err());
    }
}
