//! The per-pixel randomness of the sensor models: a counter-based generator cheap enough to
//! draw per pixel, and spatially correlated Gaussian noise (white noise blurred and rescaled),
//! which both Kinect models use for depth noise.

use super::{Region, refill};

/// A small, fast, portable generator (wyrand) for the per-pixel draws; ChaCha is kept for
/// parameter draws. Its Gaussian is Irwin-Hall of four 16-bit uniforms (unit variance, tails cut
/// at 3.46 sigma), which is plenty for sub-pixel jitter and noise that is blurred anyway.
pub(super) struct FastRng(u64);

impl FastRng {
    pub(super) fn new(seed: u64) -> Self {
        FastRng(seed)
    }
    const STEP: u64 = 0xa076_1d64_78bd_642f;
    /// Advance by `n` draws of [`FastRng::next`] at once (the state is a counter).
    #[inline]
    pub(super) fn skip(&mut self, n: u64) {
        self.0 = self.0.wrapping_add(n.wrapping_mul(Self::STEP));
    }
    #[inline]
    pub(super) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(Self::STEP);
        let t = (self.0 as u128).wrapping_mul((self.0 ^ 0xe703_7ed1_a0b4_28db) as u128);
        ((t >> 64) ^ t) as u64
    }
    #[inline]
    pub(super) fn uniform(&mut self) -> f32 {
        (self.next() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }
    #[inline]
    pub(super) fn gauss(&mut self) -> f32 {
        Self::gauss_of(self.gauss_sum())
    }
    /// The integer part of [`FastRng::gauss`]: the sum of four 16-bit uniforms.
    #[inline]
    pub(super) fn gauss_sum(&mut self) -> u32 {
        let v = self.next();
        ((v & 0xffff) + ((v >> 16) & 0xffff) + ((v >> 32) & 0xffff) + (v >> 48)) as u32
    }
    /// [`FastRng::gauss`] of a [`FastRng::gauss_sum`].
    #[inline]
    pub(super) fn gauss_of(s: u32) -> f32 {
        (s as f32 * (1.0 / 65536.0) - 2.0) * 1.732_050_8
    }
}

/// Buffers of [`NoiseWork::rows`], reused from frame to frame.
#[derive(Default)]
pub(super) struct NoiseWork {
    kern: Vec<f32>,
    /// One padded row of white noise.
    white: Vec<f32>,
    /// The horizontally blurred rows the vertical pass needs, a ring of `2 rad + 1`.
    ring: Vec<f32>,
    out: Vec<f32>,
}

impl NoiseWork {
    /// i.i.d. N(0, 1) over `r` blurred by a Gaussian of `sigma` px and rescaled back to unit
    /// variance, handed to `f` a row at a time (`f(y, row)`, y = 0..r.h in order). The white noise
    /// is drawn on a padded grid in row order, so both passes run without bounds clamping, and
    /// the blur streams through a ring of rows that stays in cache.
    pub(super) fn rows(
        &mut self,
        r: &Region,
        sigma: f32,
        seed: u64,
        mut f: impl FnMut(usize, &[f32]),
    ) {
        let mut rng = FastRng::new(seed);
        let (w, h) = (r.w, r.h);
        refill(&mut self.out, w, 0.0);
        if sigma <= 0.05 {
            for y in 0..h {
                self.out.iter_mut().for_each(|v| *v = rng.gauss());
                f(y, &self.out);
            }
            return;
        }
        let rad = (3.0 * sigma).ceil() as usize;
        self.kern.clear();
        self.kern.extend((0..=2 * rad).map(|i| {
            let d = i as f32 - rad as f32;
            (-d * d / (2.0 * sigma * sigma)).exp()
        }));
        let s: f32 = self.kern.iter().sum();
        self.kern.iter_mut().for_each(|v| *v /= s);
        // Two passes of a unit-sum kernel shrink the variance by (sum k^2)^2.
        let gain = 1.0 / self.kern.iter().map(|v| v * v).sum::<f32>();
        let taps = 2 * rad + 1;
        let pw = w + 2 * rad;
        refill(&mut self.white, pw, 0.0);
        refill(&mut self.ring, taps * w, 0.0);
        // Horizontal pass of padded row `y` into its ring slot.
        let mut blur_row = |y: usize, white: &mut [f32], ring: &mut [f32], kern: &[f32]| {
            white.iter_mut().for_each(|v| *v = rng.gauss());
            let dst = &mut ring[(y % taps) * w..(y % taps + 1) * w];
            convolve(kern, dst, |j| &white[j..j + w]);
        };
        for yb in 0..taps - 1 {
            blur_row(yb, &mut self.white, &mut self.ring, &self.kern);
        }
        for y in 0..h {
            blur_row(y + taps - 1, &mut self.white, &mut self.ring, &self.kern);
            let dst = &mut self.out[..w];
            let ring = &self.ring;
            convolve(&self.kern, dst, |j| {
                let slot = (y + j) % taps;
                &ring[slot * w..(slot + 1) * w]
            });
            dst.iter_mut().for_each(|v| *v *= gain);
            f(y, dst);
        }
    }
}

/// `dst[x] = sum over j of kern[j] * src(j)[x]`, summed from 0 in the order j = 0, 1, ... (so the
/// result is the same, to the bit, as accumulating pass by pass into a zeroed `dst`). The kernel
/// sizes the noise uses (7 to 17 taps) run with the taps unrolled and the sum kept in registers,
/// one pass over `dst` instead of one a tap.
fn convolve<'a>(kern: &[f32], dst: &mut [f32], src: impl Fn(usize) -> &'a [f32]) {
    fn fixed<'a, const T: usize>(kern: &[f32], dst: &mut [f32], src: impl Fn(usize) -> &'a [f32]) {
        let k: [f32; T] = kern.try_into().expect("kernel of T taps");
        let s: [&[f32]; T] = std::array::from_fn(|j| &src(j)[..dst.len()]);
        for (x, o) in dst.iter_mut().enumerate() {
            let mut acc = 0.0;
            for j in 0..T {
                acc += k[j] * s[j][x];
            }
            *o = acc;
        }
    }
    match kern.len() {
        7 => fixed::<7>(kern, dst, src),
        9 => fixed::<9>(kern, dst, src),
        11 => fixed::<11>(kern, dst, src),
        13 => fixed::<13>(kern, dst, src),
        15 => fixed::<15>(kern, dst, src),
        17 => fixed::<17>(kern, dst, src),
        _ => {
            dst.fill(0.0);
            for (j, kv) in kern.iter().enumerate() {
                for (o, s) in dst.iter_mut().zip(src(j)) {
                    *o += kv * s;
                }
            }
        }
    }
}

/// i.i.d. N(0, 1) blurred by a Gaussian of `sigma` px and rescaled back to unit variance.
pub(super) fn correlated_noise(r: &Region, sigma: f32, seed: u64) -> Vec<f32> {
    let mut out = Vec::with_capacity(r.len());
    NoiseWork::default().rows(r, sigma, seed, |_, row| out.extend_from_slice(row));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unrolled_convolution_sums_in_the_same_order() {
        let mut rng = FastRng::new(7);
        for taps in 1..=19 {
            let kern: Vec<f32> = (0..taps).map(|_| rng.uniform()).collect();
            let w = 37;
            let src: Vec<f32> = (0..w + taps).map(|_| rng.gauss()).collect();
            let mut fast = vec![0f32; w];
            convolve(&kern, &mut fast, |j| &src[j..j + w]);
            let mut slow = vec![0f32; w];
            for (j, kv) in kern.iter().enumerate() {
                for (o, s) in slow.iter_mut().zip(&src[j..j + w]) {
                    *o += kv * s;
                }
            }
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&fast), bits(&slow), "{taps} taps");
        }
    }
}
