//! One sample's training passes, written out by hand on the inference engine's layout: the
//! forward pass keeping each layer's output and, for the pooled layers, which input of each
//! pool window was the maximum (a [`Tape`] a sample; gradient buffers are per thread, a
//! [`Work`]), and the backward pass from the loss's gradient with respect to the three outputs
//! to every parameter's.
//!
//! Why by hand: a pooled layer's output gradient reaches exactly one convolution output per pool
//! window and channel (its maximum), so its weight and input gradients need a quarter of a dense
//! backward's work: for each channel and kernel row, a sum of input window rows weighted by
//! those gradients, accumulated in registers (`gather`); for each input window, a weighted sum
//! of kernel rows. The batch around these passes is [`super::trainee`]'s.

use pulp::Simd;

use super::forward::{FastNet, L, layer};
use super::params::Params;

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

/// What the backward pass reads of the network being trained: its engine, each layer's input,
/// convolution output and pooled output sides, and its weights with [`PAD`] zeros after each
/// layer's.
pub(super) struct Net<'a> {
    pub(super) net: &'a FastNet,
    pub(super) sizes: &'a [[usize; 3]],
    pub(super) wpad: &'a [Vec<f32>],
}

/// The forward pass of `input`, keeping what the backward pass needs in `tape`.
pub(super) fn taped_forward(
    net: &FastNet,
    sizes: &[[usize; 3]],
    input: &[f32],
    tape: &mut Tape,
    work: &mut Work,
) -> [f32; 3] {
    tape.fit(net, sizes);
    work.fit(net, sizes);
    tape.input[..input.len()].copy_from_slice(input);
    net.simd.run(Fwd {
        net,
        tape,
        rows: &mut work.rows,
    })
}

/// The backward pass of the input whose forward pass is in `tape`, given `dy`, the loss's
/// gradient with respect to the three outputs: adds every parameter's gradient into `grads`.
pub(super) fn backward(
    t: &Net<'_>,
    tape: &Tape,
    work: &mut Work,
    dy: [f32; 3],
    grads: &mut Params,
) {
    work.fit(t.net, t.sizes);
    t.net.simd.run(Bwd {
        t,
        tape,
        work,
        dy,
        grads,
    })
}

/// The forward pass for one instruction set (see [`super::forward`]'s `Fwd`).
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
    t: &'a Net<'a>,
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
pub(super) const PAD: usize = 16 * MAX_ACC;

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
    t: &Net<'_>,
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
