//! The scalar type the CPU rasteriser is generic over: `f32` for speed, `f64` for
//! finite-difference gradient checks.
//!
//! Written here rather than taken from `num-traits`/`simba` because the kernels need only a
//! dozen operations and a monotone depth sort key, and a local trait keeps them inlinable.

use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point scalar (`f32` or `f64`).
pub trait Real:
    Copy
    + Send
    + Sync
    + Default
    + PartialOrd
    + Debug
    + Sum
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    const ZERO: Self;
    const ONE: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64(self) -> f64;
    fn exp(self) -> Self;
    fn ln(self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn floor(self) -> Self;
    fn ceil(self) -> Self;
    fn is_finite(self) -> bool;
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
    /// `self` rounded to f32: the depth sort key shared by every backend.
    fn to_f32(self) -> f32;
    /// exp for the blending loops: branch-free and vectorisable for f32 (relative error
    /// below 1e-6 on [−12, 0], below 1e-5 down to x = −87 where it is clamped); `exp` for f64,
    /// so f64 renders are exact for finite-difference checks.
    fn fast_exp(self) -> Self {
        self.fast_exp_with::<Unfused>()
    }
    /// [`Real::fast_exp`] with the multiply-adds done the `M` way.
    fn fast_exp_with<M: MulAdd>(self) -> Self;
    /// self · a + b rounded once (an FMA instruction where the caller is compiled with it,
    /// a slow software routine otherwise: use it through [`Fused`] only).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// ⌊self⌋ as i32, saturating (NaN gives 0); inline, unlike `floor` on baseline x86-64.
    fn floor_i32(self) -> i32;
    /// ⌈self⌉ as i32, saturating (NaN gives 0).
    fn ceil_i32(self) -> i32;
}

macro_rules! impl_real {
    ($t:ty, $fast_exp:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn floor(self) -> Self {
                <$t>::floor(self)
            }
            #[inline(always)]
            fn ceil(self) -> Self {
                <$t>::ceil(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline(always)]
            fn fast_exp_with<M: MulAdd>(self) -> Self {
                $fast_exp(self)
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                <$t>::mul_add(self, a, b)
            }
            #[inline(always)]
            fn floor_i32(self) -> i32 {
                let i = self as i32;
                if (i as $t) > self {
                    i - 1
                } else {
                    i
                }
            }
            #[inline(always)]
            fn ceil_i32(self) -> i32 {
                let i = self as i32;
                if (i as $t) < self {
                    i + 1
                } else {
                    i
                }
            }
        }
    };
}

impl_real!(f32, fast_exp_f32::<M>);
impl_real!(f64, f64::exp);

/// How the blending kernels evaluate a·b + c: rounded twice ([`Unfused`], the portable build)
/// or once ([`Fused`], for kernels compiled with the `fma` target feature).
pub trait MulAdd {
    fn madd<T: Real>(a: T, b: T, c: T) -> T;
}

/// a·b + c as a multiply then an add.
pub struct Unfused;

impl MulAdd for Unfused {
    #[inline(always)]
    fn madd<T: Real>(a: T, b: T, c: T) -> T {
        a * b + c
    }
}

/// a·b + c as one fused multiply-add.
pub struct Fused;

impl MulAdd for Fused {
    #[inline(always)]
    fn madd<T: Real>(a: T, b: T, c: T) -> T {
        a.mul_add(b, c)
    }
}

/// exp(x) = 2ⁿ·2ᶠ with n = round(x·log₂e) and f ∈ [−½, ½], 2ᶠ by a degree-5 polynomial fitted
/// for relative error (iteratively reweighted least squares, constant term fixed to 1 so
/// exp(0) = 1; error < 2e-7 on [−½, ½] in f32). Rounding uses the 1.5·2²³ trick, so the
/// integer n is read off the float's bits and every step is plain arithmetic the compiler can
/// vectorise.
#[inline(always)]
fn fast_exp_f32<M: MulAdd>(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0; // 1.5 · 2^23
    let x = x.clamp(-87.0, 88.0);
    let shifted = M::madd(x, std::f32::consts::LOG2_E, MAGIC);
    let n = shifted - MAGIC;
    let f = M::madd(x, std::f32::consts::LOG2_E, -n);
    let ni = (shifted.to_bits() as i32).wrapping_sub(0x4B40_0000);
    let scale = f32::from_bits(((ni + 127) << 23) as u32);
    // The fitted coefficients as exact f32 bit patterns (≈ 0.693147, 0.2402224, 0.05550731,
    // 0.009671548, 0.001326577; not ln 2ᵏ/k!, which would be the Taylor series).
    const C: [f32; 6] = [
        1.0,
        f32::from_bits(0x3f31_7215),
        f32::from_bits(0x3e75_fcdd),
        f32::from_bits(0x3d63_5ba1),
        f32::from_bits(0x3c1e_756a),
        f32::from_bits(0x3aad_e08b),
    ];
    let p = M::madd(C[5], f, C[4]);
    let p = M::madd(p, f, C[3]);
    let p = M::madd(p, f, C[2]);
    let p = M::madd(p, f, C[1]);
    let p = M::madd(p, f, C[0]);
    p * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_exp_matches_exp() {
        // Relative error grows with |x| (x·log₂e is rounded to f32): < 1e-5 on the whole
        // range, < 1e-6 on [−12, 0] where blending powers live (f32 ε is 6e-8).
        let worst = |lo: f32, hi: f32| {
            let mut w = 0.0f64;
            let mut x = lo;
            while x <= hi {
                let exact = (x as f64).exp();
                w = w.max((fast_exp_f32::<Unfused>(x) as f64 - exact).abs() / exact);
                // Fused multiply-adds (software fma here) round differently, not worse.
                w = w.max((fast_exp_f32::<Fused>(x) as f64 - exact).abs() / exact);
                x += 0.000_37;
            }
            w
        };
        let all = worst(-87.0, 10.0);
        assert!(all < 1e-5, "worst relative error {all}");
        let blend = worst(-12.0, 0.0);
        assert!(blend < 1e-6, "worst relative error on [-12, 0]: {blend}");
        assert_eq!(1.0f64.fast_exp(), 1.0f64.exp());
    }
}
