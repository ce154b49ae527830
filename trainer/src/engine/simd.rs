//! The instruction set the engine runs on, chosen at run time ([`SimdLevel`]), and the tanh
//! both passes use: a rational approximation that vectorises, the same operations on a vector
//! (`tanh_simd`) as on one value ([`tanh_approx`]).
//!
//! Why `pulp` and not the auto-vectoriser: the passes are written with pulp's vector types and
//! compiled for AVX-512, AVX2 + FMA or plain scalar code inside its runtime dispatch, without
//! `unsafe` here; the same tile as plain loops measured 2x slower than burn's flex backend
//! (see [`super::forward`]).

use pulp::Simd;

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

/// Name of the instruction set [`FastNet::forward`](super::forward::FastNet::forward) dispatches
/// to on this CPU.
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
