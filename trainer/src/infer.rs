//! A fast CPU inference engine for a trained [`HeadPoseNet`]: the same function as burn's
//! forward pass, computed with direct convolutions on channels-last (HWC) activations.
//!
//! - Weights are copied out of the burn module once ([`FastNet::from_burn`]) into blocks of 32
//!   output channels (zero-padded), laid out `[ky][kx][cin] -> [f32; 32]`, so that for one
//!   kernel row the input window of an output pixel and the weights are both contiguous.
//! - The kernel computes `P` neighbouring output pixels x 32 channels at a time (a register
//!   tile: each input value is broadcast against 32 weights, each weight vector is reused for
//!   `P` pixels) with pulp's vector types and fused multiply-adds, inside [`pulp`]'s runtime
//!   dispatch: 8 pixels x 2 vectors on AVX-512, 3 x 4 on AVX2 + FMA, without `unsafe` here.
//! - The 2x2 max-pool is fused into the convolution (two conv rows, then the max), followed by
//!   tanh on the pooled values only, as in [`crate::model`]. The fully connected layers are 1x1
//!   convolutions on the 1x1 feature map.
//! - tanh is a rational minimax approximation (Eigen's `ptanh_float` coefficients, the
//!   numerator of degree 13 and denominator of degree 6), vectorisable, within 1e-6 of
//!   `f32::tanh` (tested).
//!
//! One frame runs on one thread; a batch runs its frames in parallel with rayon
//! ([`FastNet::forward_batch`]).

use anyhow::{Result, bail};
use burn::tensor::Tensor;
use pulp::Simd;
use rayon::prelude::*;

use crate::model::{HeadPoseNet, HeadPoseNetConfig};

/// Output channels per weight block (two AVX-512 registers, four AVX2 registers).
pub(crate) const L: usize = 32;

/// Which engine computes the forward pass in `eval` and `predict`.
/// The default per backend is [`crate::eval::default_engine`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Engine {
    /// This module's CPU engine (the default on the flex backend: burn's outputs, ~9x faster
    /// at batch 1 in docs/BENCHMARKS.md's 04:57 run).
    Fast,
    /// burn's forward pass on the chosen `--backend` (the default on GPU backends).
    Burn,
}

impl Engine {
    pub fn name(self) -> &'static str {
        match self {
            Engine::Fast => "fast",
            Engine::Burn => "burn",
        }
    }
}

/// Which instruction set the engines run on: the best this CPU has (the default), or a lower one,
/// so that tests run every code path (AVX-512, AVX2, scalar) on one machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimdLevel {
    #[default]
    Best,
    /// AVX2 + FMA (scalar where the CPU lacks it).
    Avx2,
    Scalar,
}

impl SimdLevel {
    /// Run `op` compiled for this level.
    pub(crate) fn run<Op: pulp::WithSimd>(self, op: Op) -> Op::Output {
        match self {
            // Not `pulp::Arch::new()`: with the features burn-flex's gemm builds pulp with
            // (x86-v4 without x86-v3) it knows only AVX-512 and scalar, so an AVX2 CPU ran the
            // scalar path, its f32 fused multiply-adds emulated in software (measured: a
            // 27-crop evaluation ran over 20 minutes on an AMD EPYC without AVX-512).
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Best => match pulp::x86::V4::try_new() {
                Some(s) => Simd::vectorize(s, op),
                None => SimdLevel::Avx2.run(op),
            },
            #[cfg(not(target_arch = "x86_64"))]
            SimdLevel::Best => pulp::Arch::new().dispatch(op),
            #[cfg(target_arch = "x86_64")]
            SimdLevel::Avx2 => match pulp::x86::V3::try_new() {
                Some(s) => Simd::vectorize(s, op),
                None => Simd::vectorize(pulp::Scalar::new(), op),
            },
            #[cfg(not(target_arch = "x86_64"))]
            SimdLevel::Avx2 => Simd::vectorize(pulp::Scalar::new(), op),
            SimdLevel::Scalar => Simd::vectorize(pulp::Scalar::new(), op),
        }
    }
}

/// Shape of one layer of the engine: a convolution, or a fully connected layer as a 1x1
/// convolution on a 1x1 feature map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerShape {
    pub k: usize,
    pub cin: usize,
    pub cout: usize,
    /// 2x2 max-pool (stride 2) after the convolution.
    pub pool: bool,
    /// tanh after the (pooled) convolution.
    pub tanh: bool,
}

/// The network's parameters in the engine's layout, shared by inference ([`FastNet`]) and the
/// CPU training engine ([`crate::fasttrain`]): per layer, weights `[co][ky][kx][ci]` (so that
/// one kernel row of one output channel is contiguous, as is an input window row of the
/// channels-last activations) and biases `[co]`. Converted from and to burn's module once, so
/// checkpoints stay burn records.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub input_size: usize,
    pub shapes: Vec<LayerShape>,
    pub w: Vec<Vec<f32>>,
    pub b: Vec<Vec<f32>>,
}

impl Params {
    /// Copy the weights out of a burn network (any backend), checking that the engine can run
    /// it.
    pub fn from_burn(net: &HeadPoseNet, cfg: &HeadPoseNetConfig) -> Result<Self> {
        let (mut shapes, mut ws, mut bs) = (Vec::new(), Vec::new(), Vec::new());
        let convs = [
            (&net.conv1, true),
            (&net.conv2, true),
            (&net.conv3, true),
            (&net.conv4, false),
            (&net.conv5, false),
        ];
        for (i, (c, pool)) in convs.into_iter().enumerate() {
            let unpadded = matches!(
                c.padding,
                burn::nn::PaddingConfig2d::Valid | burn::nn::PaddingConfig2d::Explicit(0, 0, 0, 0)
            );
            if c.stride != [1, 1] || c.dilation != [1, 1] || c.groups != 1 || !unpadded {
                bail!(
                    "conv{}: only stride 1, dilation 1, one group, no padding",
                    i + 1
                );
            }
            let (d, w) = values(c.weight.val())?;
            let (cout, cin, k) = (d[0], d[1], d[2]);
            if d[3] != k {
                bail!("conv{}: square kernels only, got {d:?}", i + 1);
            }
            let b = match &c.bias {
                Some(b) => values(b.val())?.1,
                None => vec![0.0; cout],
            };
            // burn's [co][ci][ky][kx] -> [co][ky][kx][ci].
            let mut o = vec![0.0f32; w.len()];
            for co in 0..cout {
                for ci in 0..cin {
                    for t in 0..k * k {
                        o[(co * k * k + t) * cin + ci] = w[(co * cin + ci) * k * k + t];
                    }
                }
            }
            shapes.push(LayerShape {
                k,
                cin,
                cout,
                pool,
                tanh: true,
            });
            ws.push(o);
            bs.push(b);
        }
        for (i, (fc, tanh)) in [(&net.fc1, true), (&net.fc2, false)]
            .into_iter()
            .enumerate()
        {
            let (d, w) = values(fc.weight.val())?;
            let (din, dout) = (d[0], d[1]);
            // burn's Linear is [d_input, d_output]; transpose to [out][in].
            let mut wt = vec![0.0f32; din * dout];
            for o in 0..dout {
                for n in 0..din {
                    wt[o * din + n] = w[n * dout + o];
                }
            }
            let b = match &fc.bias {
                Some(b) => values(b.val())?.1,
                None => vec![0.0; dout],
            };
            if b.len() != dout {
                bail!("fc{}: bias {} for {dout} outputs", i + 1, b.len());
            }
            shapes.push(LayerShape {
                k: 1,
                cin: din,
                cout: dout,
                pool: false,
                tanh,
            });
            ws.push(wt);
            bs.push(b);
        }
        let p = Params {
            input_size: cfg.input_size,
            shapes,
            w: ws,
            b: bs,
        };
        p.sizes()?;
        Ok(p)
    }

    /// `template` (a network of the same architecture, e.g. the one these parameters came
    /// from) with its parameters replaced by these; the parameter ids are kept.
    pub fn to_burn(&self, template: HeadPoseNet) -> HeadPoseNet {
        use burn::tensor::TensorData;
        let mut net = template;
        let conv = |c: burn::nn::conv::Conv2d, l: usize| {
            let sh = self.shapes[l];
            let (k, cin, cout) = (sh.k, sh.cin, sh.cout);
            let mut w = vec![0.0f32; self.w[l].len()];
            for co in 0..cout {
                for ci in 0..cin {
                    for t in 0..k * k {
                        w[(co * cin + ci) * k * k + t] = self.w[l][(co * k * k + t) * cin + ci];
                    }
                }
            }
            let b = self.b[l].clone();
            burn::nn::conv::Conv2d {
                weight: c
                    .weight
                    .map(|t| Tensor::from_data(TensorData::new(w, [cout, cin, k, k]), &t.device())),
                bias: c
                    .bias
                    .map(|p| p.map(|t| Tensor::from_data(TensorData::new(b, [cout]), &t.device()))),
                ..c
            }
        };
        let fc = |f: burn::nn::Linear, l: usize| {
            let sh = self.shapes[l];
            let (din, dout) = (sh.cin, sh.cout);
            let mut w = vec![0.0f32; din * dout];
            for o in 0..dout {
                for n in 0..din {
                    w[n * dout + o] = self.w[l][o * din + n];
                }
            }
            let b = self.b[l].clone();
            burn::nn::Linear {
                weight: f
                    .weight
                    .map(|t| Tensor::from_data(TensorData::new(w, [din, dout]), &t.device())),
                bias: f
                    .bias
                    .map(|p| p.map(|t| Tensor::from_data(TensorData::new(b, [dout]), &t.device()))),
            }
        };
        net.conv1 = conv(net.conv1, 0);
        net.conv2 = conv(net.conv2, 1);
        net.conv3 = conv(net.conv3, 2);
        net.conv4 = conv(net.conv4, 3);
        net.conv5 = conv(net.conv5, 4);
        net.fc1 = fc(net.fc1, 5);
        net.fc2 = fc(net.fc2, 6);
        net
    }

    /// The same shapes, all zero (gradient and velocity buffers).
    pub fn zeros_like(&self) -> Self {
        Params {
            input_size: self.input_size,
            shapes: self.shapes.clone(),
            w: self.w.iter().map(|v| vec![0.0; v.len()]).collect(),
            b: self.b.iter().map(|v| vec![0.0; v.len()]).collect(),
        }
    }

    /// Every parameter tensor (weights and biases of each layer), in a fixed order.
    pub fn tensors(&self) -> impl Iterator<Item = &Vec<f32>> {
        self.w.iter().zip(&self.b).flat_map(|(w, b)| [w, b])
    }

    /// [`Params::tensors`], mutable.
    pub fn tensors_mut(&mut self) -> impl Iterator<Item = &mut Vec<f32>> {
        self.w
            .iter_mut()
            .zip(self.b.iter_mut())
            .flat_map(|(w, b)| [w, b])
    }

    /// Input side of each layer, its convolution's output side and its (pooled) output side,
    /// checked layer by layer.
    pub fn sizes(&self) -> Result<Vec<[usize; 3]>> {
        let mut s = self.input_size;
        let mut c = 1;
        let mut out = Vec::new();
        if self.shapes.len() != self.w.len() || self.shapes.len() != self.b.len() {
            bail!(
                "parameters of {} layers for {} shapes",
                self.w.len(),
                self.shapes.len()
            );
        }
        for (i, l) in self.shapes.iter().enumerate() {
            if l.cin != c {
                bail!("layer {}: {} input channels, expected {c}", i + 1, l.cin);
            }
            if s < l.k {
                bail!("layer {}: input {s}x{s} smaller than the kernel", i + 1);
            }
            if self.w[i].len() != l.cout * l.k * l.k * l.cin || self.b[i].len() != l.cout {
                bail!("layer {}: parameter sizes do not match its shape", i + 1);
            }
            let o = s - l.k + 1;
            let so = if l.pool { o / 2 } else { o };
            out.push([s, o, so]);
            s = so;
            c = l.cout;
            if i >= 5 && s != 1 {
                bail!("the feature map is {s}x{s} before the fully connected layers");
            }
        }
        if c != 3 {
            bail!("the network has {c} outputs, expected 3");
        }
        Ok(out)
    }

    /// Layer `layer` with `cout` outputs computing the same function, so that a wider network
    /// starts where a trained narrower one ended instead of from scratch. Each new unit's
    /// incoming weights and bias are those of an existing unit (picked at random) plus Gaussian
    /// noise of `noise` times the layer's weight standard deviation, and its outgoing weights in
    /// the next layer are zero: the outputs are exactly the narrower network's, whatever the
    /// noise. Unlike Net2WiderNet's split copies (Chen, Goodfellow and Shlens 2016), which
    /// share their original's gradient and so stay near-copies (a widened network built with them
    /// matched the narrower one's validation error after an epoch; docs/experiments.md,
    /// "Network width"), the new units differ from the start and their outgoing weights get
    /// their own gradient at the first step. The units copied depend on `seed` alone, the noise
    /// on `seed` and `noise`.
    pub fn widened(&self, layer: usize, cout: usize, noise: f32, seed: u64) -> Result<Params> {
        use rand::{Rng, SeedableRng};
        use rand_distr::Distribution;
        let Some(&sh) = self.shapes.get(layer) else {
            bail!("no layer {} to widen", layer + 1);
        };
        if layer + 1 >= self.shapes.len() {
            bail!("the output layer has its 3 outputs and cannot be widened");
        }
        if cout < sh.cout {
            bail!(
                "layer {}: {cout} outputs would narrow its {}",
                layer + 1,
                sh.cout
            );
        }
        let old = sh.cout;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let source: Vec<usize> = (0..cout)
            .map(|j| if j < old { j } else { rng.random_range(0..old) })
            .collect();
        let w = &self.w[layer];
        let sd = crate::eval::mean_std(&w.iter().map(|&v| v as f64).collect::<Vec<_>>()).std;
        let gauss = rand_distr::Normal::new(0.0, (noise as f64 * sd).max(0.0))
            .map_err(|e| anyhow::anyhow!("noise {noise}: {e}"))?;
        let mut noise_rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6e6f_6973_6521);
        let kkc = sh.k * sh.k * sh.cin;
        let mut p = self.clone();
        p.shapes[layer].cout = cout;
        p.w[layer] = Vec::with_capacity(cout * kkc);
        for (j, &s) in source.iter().enumerate() {
            let start = p.w[layer].len();
            p.w[layer].extend_from_slice(&w[s * kkc..(s + 1) * kkc]);
            if j >= old && noise > 0.0 {
                for v in &mut p.w[layer][start..] {
                    *v += gauss.sample(&mut noise_rng) as f32;
                }
            }
        }
        p.b[layer] = source.iter().map(|&s| self.b[layer][s]).collect();
        // The next layer reads the old channels as before and the new ones with weight 0:
        // [co][ky][kx][ci] with ci fastest.
        let next = self.shapes[layer + 1];
        p.shapes[layer + 1].cin = cout;
        let wn = &self.w[layer + 1];
        p.w[layer + 1] = wn
            .chunks(old)
            .flat_map(|taps| {
                taps.iter()
                    .copied()
                    .chain(std::iter::repeat_n(0.0, cout - old))
            })
            .collect();
        debug_assert_eq!(p.w[layer + 1].len(), next.cout * next.k * next.k * cout);
        p.sizes()?;
        Ok(p)
    }

    /// These parameters widened ([`Params::widened`]) to `cfg`'s widths, layer by layer (layer
    /// `l` from seed `seed + l`).
    pub fn widened_to(&self, cfg: &HeadPoseNetConfig, noise: f32, seed: u64) -> Result<Params> {
        let mut p = self.clone();
        for (l, &c) in cfg.widths().iter().enumerate() {
            if c != p.shapes[l].cout {
                p = p.widened(l, c, noise, seed.wrapping_add(l as u64))?;
            }
        }
        Ok(p)
    }
}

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

fn values<const D: usize>(t: Tensor<D>) -> Result<(Vec<usize>, Vec<f32>)> {
    let dims = t.dims().to_vec();
    let v = t
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading weights: {e:?}"))?;
    Ok((dims, v))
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

// Eigen's `ptanh_float` coefficients (see [`tanh_approx`]).
const CLAMP: f32 = 7.905_311;
const A1: f32 = 4.893_524_6e-3;
const A3: f32 = 6.372_619_3e-4;
const A5: f32 = 1.485_722_4e-5;
const A7: f32 = 5.122_297e-8;
const A9: f32 = -8.604_672e-11;
const A11: f32 = 2.000_188e-13;
const A13: f32 = -2.760_768_5e-16;
const B0: f32 = 4.893_525e-3;
const B2: f32 = 2.268_434_7e-3;
const B4: f32 = 1.185_347e-4;
const B6: f32 = 1.198_258_4e-6;
const TINY: f32 = 4e-4;

/// [`tanh_approx`] on a vector, the same operations in the same order.
#[inline(always)]
pub(crate) fn tanh_simd<S: Simd>(simd: S, x: S::f32s) -> S::f32s {
    // Constants splatted one by one, not through a closure (see [`act`]).
    let c = simd.min_f32s(
        simd.max_f32s(x, simd.splat_f32s(-CLAMP)),
        simd.splat_f32s(CLAMP),
    );
    let x2 = simd.mul_f32s(c, c);
    let mut p = simd.mul_add_f32s(x2, simd.splat_f32s(A13), simd.splat_f32s(A11));
    for a in [A9, A7, A5, A3, A1] {
        p = simd.mul_add_f32s(x2, p, simd.splat_f32s(a));
    }
    let p = simd.mul_f32s(c, p);
    let mut q = simd.mul_add_f32s(x2, simd.splat_f32s(B6), simd.splat_f32s(B4));
    for b in [B2, B0] {
        q = simd.mul_add_f32s(x2, q, simd.splat_f32s(b));
    }
    let r = simd.div_f32s(p, q);
    let small = simd.less_than_f32s(simd.abs_f32s(x), simd.splat_f32s(TINY));
    simd.select_f32s(small, x, r)
}

/// tanh as a rational function (Eigen's `ptanh_float` coefficients): odd numerator of degree
/// 13 over an even denominator of degree 6 on |x| <= 7.9053 (beyond which tanh rounds to
/// +-1 in f32), and x itself for |x| < 4e-4.
#[inline(always)]
pub fn tanh_approx(x: f32) -> f32 {
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let mut p = x2.mul_add(A13, A11);
    for a in [A9, A7, A5, A3, A1] {
        p = x2.mul_add(p, a);
    }
    let p = c * p;
    let mut q = x2.mul_add(B6, B4);
    for b in [B2, B0] {
        q = x2.mul_add(q, b);
    }
    let r = p / q;
    if x.abs() < TINY { x } else { r }
}

/// What [`bench`] measured (medians), in the current rayon pool.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    pub threads: usize,
    pub reps: usize,
    /// Instruction set the fast engine was compiled for at run time.
    pub simd: &'static str,
    pub fast_batch1_ms: f64,
    pub burn_batch1_ms: f64,
    pub fast_batch64_frames_per_s: f64,
    pub burn_batch64_frames_per_s: f64,
    /// Crop + normalise of one 640x480 frame (the preprocessing before the network), ms.
    pub crop_ms: f64,
    /// Crop + normalise + fast forward of one frame, ms.
    pub end_to_end_fast_ms: f64,
    /// Crop + normalise + burn forward of one frame, ms.
    pub end_to_end_burn_ms: f64,
    /// Largest |fast - burn| over the batch-64 outputs.
    pub max_abs_diff: f32,
}

/// Name of the instruction set [`FastNet::forward`] dispatches to on this CPU.
pub fn simd_name() -> &'static str {
    struct Name;
    impl pulp::WithSimd for Name {
        type Output = &'static str;
        #[inline(always)]
        fn with_simd<S: Simd>(self, _: S) -> &'static str {
            match S::F32_LANES {
                16 => "16 lanes (AVX-512)",
                8 => "8 lanes (AVX2 + FMA)",
                4 => "4 lanes",
                _ => "scalar",
            }
        }
    }
    SimdLevel::Best.run(Name)
}

fn median_ms(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2] * 1e3
}

/// Median wall time of `reps` calls of `f` in ms, after `reps / 10` (at least 2) warm-up calls.
pub fn time_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    for _ in 0..reps.div_ceil(10).max(2) {
        f();
    }
    median_ms(
        (0..reps)
            .map(|_| {
                let t0 = std::time::Instant::now();
                f();
                t0.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Speed of the fast engine against burn's forward on `net` (same weights, same inputs):
/// batch 1 on the calling thread, batch 64 in the current rayon pool, and end to end
/// (crop + normalise + forward) on `frame`. `reps` timed repetitions per batch-1 figure
/// (a tenth of that, at least 3, for batch 64).
pub fn bench(
    net: &HeadPoseNet,
    cfg: &HeadPoseNetConfig,
    device: &burn::tensor::Device,
    frame: (
        &headpose_core::DepthImage,
        &headpose_core::Intrinsics,
        &crate::preprocess::CropSpec,
    ),
    reps: usize,
) -> Result<BenchReport> {
    use burn::tensor::TensorData;
    let fast = FastNet::from_burn(net, cfg)?;
    let n = fast.input_len();
    let s = cfg.input_size;
    let (depth, k, spec) = frame;
    let x1 = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry())?;
    let x64: Vec<f32> = (0..64)
        .flat_map(|i| x1.iter().map(move |v| v + 0.01 * ((i * 7919) % 13) as f32))
        .collect();
    let burn_fwd = |x: &[f32], b: usize| -> Vec<f32> {
        let t = Tensor::<4>::from_data(TensorData::new(x.to_vec(), [b, 1, s, s]), device);
        net.forward(t)
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default()
    };
    let mut scratch = Scratch::default();
    let fast_batch1_ms = time_ms(reps, || {
        std::hint::black_box(fast.forward(&x1, &mut scratch));
    });
    let burn_batch1_ms = time_ms(reps, || {
        std::hint::black_box(burn_fwd(&x1, 1));
    });
    let r64 = (reps / 10).max(3);
    let fast64 = time_ms(r64, || {
        std::hint::black_box(fast.forward_batch(&x64));
    });
    let burn64 = time_ms(r64, || {
        std::hint::black_box(burn_fwd(&x64, 64));
    });
    let crop_ms = time_ms(reps, || {
        std::hint::black_box(
            crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()).ok(),
        );
    });
    let end_to_end_fast_ms = time_ms(reps, || {
        if let Ok(x) = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()) {
            std::hint::black_box(fast.forward(&x, &mut scratch));
        }
    });
    let end_to_end_burn_ms = time_ms(reps, || {
        if let Ok(x) = crate::preprocess::network_input(depth, k, spec, cfg.crop_geometry()) {
            std::hint::black_box(burn_fwd(&x, 1));
        }
    });
    let a = fast.forward_batch(&x64);
    let b = burn_fwd(&x64, 64);
    let max_abs_diff = a
        .iter()
        .flatten()
        .zip(&b)
        .fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
    debug_assert_eq!(x64.len(), 64 * n);
    Ok(BenchReport {
        threads: rayon::current_num_threads(),
        reps,
        simd: simd_name(),
        fast_batch1_ms,
        burn_batch1_ms,
        fast_batch64_frames_per_s: 64e3 / fast64,
        burn_batch64_frames_per_s: 64e3 / burn64,
        crop_ms,
        end_to_end_fast_ms,
        end_to_end_burn_ms,
        max_abs_diff,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, Distribution, TensorData};

    /// x86 only: elsewhere there is no second vector level for `Best` to miss.
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn best_level_uses_the_vector_units_the_cpu_has() {
        // pulp's V4 is these five AVX-512 extensions on top of V3 (AVX2 + FMA).
        let avx512 = is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512cd")
            && is_x86_feature_detected!("avx512dq")
            && is_x86_feature_detected!("avx512vl");
        let want = if avx512 {
            "16 lanes (AVX-512)"
        } else if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
            "8 lanes (AVX2 + FMA)"
        } else {
            "scalar"
        };
        assert_eq!(simd_name(), want);
    }

    #[test]
    fn tanh_approx_is_tanh() {
        let mut worst = 0.0f32;
        let n = 200_000;
        for i in 0..=n {
            let x = -12.0 + 24.0 * i as f32 / n as f32;
            worst = worst.max((tanh_approx(x) - x.tanh()).abs());
        }
        for x in [0.0f32, 1e-8, -1e-8, 3.9e-4, 4e-4, 1e4, -1e4, 7.9, -7.9] {
            worst = worst.max((tanh_approx(x) - x.tanh()).abs());
        }
        assert!(worst < 1e-6, "max abs error {worst}");
        // Odd, bounded, monotone at the clamp.
        assert_eq!(tanh_approx(-0.3), -tanh_approx(0.3));
        assert!(tanh_approx(1e30) <= 1.0 && tanh_approx(-1e30) >= -1.0);
    }

    #[test]
    fn tanh_simd_is_tanh_approx() {
        struct Check;
        impl pulp::WithSimd for Check {
            type Output = f32;
            #[inline(always)]
            fn with_simd<S: Simd>(self, simd: S) -> f32 {
                let xs: Vec<f32> = (0..4096)
                    .map(|i| -10.0 + 20.0 * i as f32 / 4095.0)
                    .chain([0.0, 1e-5, -3e-4, 4e-4, 1e30, -1e30])
                    .collect();
                let mut worst = 0.0f32;
                for c in xs.chunks(S::F32_LANES) {
                    let v = simd.partial_load_f32s(c);
                    let mut y = vec![0.0f32; S::F32_LANES];
                    simd.partial_store_f32s(&mut y, tanh_simd(simd, v));
                    for (x, y) in c.iter().zip(&y) {
                        worst = worst.max((tanh_approx(*x) - y).abs());
                    }
                }
                worst
            }
        }
        let worst = pulp::Arch::new().dispatch(Check);
        assert!(
            worst <= 1e-7,
            "vector tanh differs from the scalar one by {worst}"
        );
    }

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
