//! The network's parameters in the engine's layout ([`Params`]): copied out of burn's module
//! once and written back into one for saving, so that checkpoints stay burn records while both
//! passes read weights laid out for them; and widening a trained network without changing what
//! it computes ([`Params::widened`]).

use anyhow::{Result, bail};
use burn::tensor::Tensor;

use crate::model::{HeadPoseNet, HeadPoseNetConfig};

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

/// The network's parameters in the engine's layout, shared by inference
/// ([`FastNet`](super::forward::FastNet)) and the CPU training engine
/// ([`Trainee`](super::trainee::Trainee)): per layer, weights `[co][ky][kx][ci]` (so that one
/// kernel row of one output channel is contiguous, as is an input window row of the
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
        let sd = crate::metrics::mean_std(&w.iter().map(|&v| v as f64).collect::<Vec<_>>()).std;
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

fn values<const D: usize>(t: Tensor<D>) -> Result<(Vec<usize>, Vec<f32>)> {
    let dims = t.dims().to_vec();
    let v = t
        .into_data()
        .convert::<f32>()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading weights: {e:?}"))?;
    Ok((dims, v))
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Device;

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
