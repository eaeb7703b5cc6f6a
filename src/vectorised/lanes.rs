//! Four `f64` lanes computed side by side, for the kernels that run four configurations at a
//! time. Every operation is the lane-wise IEEE operation of `f64` (no fused multiply-add, no
//! reassociation), so each lane is bit for bit what the same scalar code computes: the closed
//! form, written once over [`Real`], is instantiated for [`F64x4`] as for `f64`. The compiler
//! turns the lane loops into vector instructions ([`with_vector_units`]).

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use crate::paper::Real;

/// The number of lanes.
pub const LANES: usize = 4;

/// Four values, one per configuration (compared lane-wise by [`Real`], into a [`Mask4`]).
#[derive(Debug, Clone, Copy)]
#[repr(C, align(32))]
pub struct F64x4(pub [f64; LANES]);

/// Four truth values, one per lane, as all-ones or all-zero bits (the form vector compares
/// produce, so masks need no conversion).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mask4([u64; LANES]);

/// `[f(0), f(1), f(2), f(3)]`, written out: `std::array::from_fn` and `map` reach `f` through
/// closures the compiler does not always inline, and a call per lane costs more than the
/// lane's arithmetic.
#[inline(always)]
pub fn each_lane<T>(mut f: impl FnMut(usize) -> T) -> [T; LANES] {
    [f(0), f(1), f(2), f(3)]
}

impl F64x4 {
    /// Lane `i` from `f(i)`.
    #[inline(always)]
    pub fn from_fn(f: impl FnMut(usize) -> f64) -> Self {
        F64x4(each_lane(f))
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        F64x4(each_lane(|i| f(self.0[i])))
    }

    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        F64x4(each_lane(|i| f(self.0[i], other.0[i])))
    }

    #[inline(always)]
    fn compare(self, other: Self, f: impl Fn(f64, f64) -> bool) -> Mask4 {
        Mask4(each_lane(|i| bits(f(self.0[i], other.0[i]))))
    }
}

/// Each operation is the `f64` one per lane, which is what lets the closed form be written once
/// over [`Real`] for both.
impl Real for F64x4 {
    type Mask = Mask4;

    #[inline(always)]
    fn splat(value: f64) -> Self {
        F64x4([value; LANES])
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    #[inline(always)]
    fn min(self, other: Self) -> Self {
        self.zip(other, f64::min)
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        self.zip(other, f64::max)
    }

    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f64::abs)
    }

    #[inline(always)]
    fn gt(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a > b)
    }

    #[inline(always)]
    fn lt(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a < b)
    }

    #[inline(always)]
    fn le(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a <= b)
    }

    #[inline(always)]
    fn ge(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a >= b)
    }

    #[inline(always)]
    fn eq(self, other: Self) -> Mask4 {
        self.compare(other, |a, b| a == b)
    }

    #[inline(always)]
    fn is_finite(self) -> Mask4 {
        // |x| < inf is false for infinities and NaN alike.
        self.abs().lt(F64x4::splat(f64::INFINITY))
    }

    #[inline(always)]
    fn select(mask: Mask4, yes: Self, no: Self) -> Self {
        mask.select(yes, no)
    }

    #[inline(always)]
    fn each(self, f: impl Fn(f64) -> f64) -> Self {
        self.map(f)
    }
}

impl Mask4 {
    /// Every lane `value`.
    #[inline(always)]
    pub fn splat(value: bool) -> Self {
        Mask4([bits(value); LANES])
    }

    /// Lane `lane`.
    #[inline(always)]
    pub fn lane(self, lane: usize) -> bool {
        self.0[lane] != 0
    }

    /// The lanes as `bool`s (what the tests compare masks by).
    #[inline(always)]
    #[cfg_attr(not(test), allow(dead_code))]
    pub fn to_array(self) -> [bool; LANES] {
        each_lane(|i| self.lane(i))
    }

    /// Per lane: `if self { yes } else { no }`.
    #[inline(always)]
    pub fn select(self, yes: F64x4, no: F64x4) -> F64x4 {
        F64x4(each_lane(|i| {
            f64::from_bits((yes.0[i].to_bits() & self.0[i]) | (no.0[i].to_bits() & !self.0[i]))
        }))
    }
}

/// A truth value as the all-ones or all-zero bits of a mask lane.
#[inline(always)]
fn bits(value: bool) -> u64 {
    0u64.wrapping_sub(u64::from(value))
}

macro_rules! lane_wise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for F64x4 {
            type Output = F64x4;
            #[inline(always)]
            fn $method(self, other: F64x4) -> F64x4 {
                self.zip(other, |a, b| a $op b)
            }
        }

        impl $trait<f64> for F64x4 {
            type Output = F64x4;
            #[inline(always)]
            fn $method(self, other: f64) -> F64x4 {
                self.map(|a| a $op other)
            }
        }

        impl $trait<F64x4> for f64 {
            type Output = F64x4;
            #[inline(always)]
            fn $method(self, other: F64x4) -> F64x4 {
                other.map(|b| self $op b)
            }
        }
    };
}

lane_wise!(Add, add, +);
lane_wise!(Sub, sub, -);
lane_wise!(Mul, mul, *);
lane_wise!(Div, div, /);

impl Neg for F64x4 {
    type Output = F64x4;
    #[inline(always)]
    fn neg(self) -> F64x4 {
        self.map(|a| -a)
    }
}

impl BitAnd for Mask4 {
    type Output = Mask4;
    #[inline(always)]
    fn bitand(self, other: Mask4) -> Mask4 {
        Mask4(each_lane(|i| self.0[i] & other.0[i]))
    }
}

impl BitOr for Mask4 {
    type Output = Mask4;
    #[inline(always)]
    fn bitor(self, other: Mask4) -> Mask4 {
        Mask4(each_lane(|i| self.0[i] | other.0[i]))
    }
}

impl Not for Mask4 {
    type Output = Mask4;
    #[inline(always)]
    fn not(self) -> Mask4 {
        Mask4(each_lane(|i| !self.0[i]))
    }
}

/// Run `work` compiled for the widest vector units this processor has (AVX2 on x86-64 where
/// present, checked at run time; the baseline instruction set otherwise). The results are the
/// same either way: only IEEE operations without fused multiply-add are used.
#[inline(always)]
pub fn with_vector_units<R>(work: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn wide<R>(work: impl FnOnce() -> R) -> R {
            work()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (checked just above).
            return unsafe { wide(work) };
        }
    }
    work()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lanes_are_the_scalar_operations() {
        let a = F64x4([1.5, -0.0, 1e-300, f64::NAN]);
        let b = F64x4([3.0, 2.0, 1e300, 1.0]);
        for i in 0..LANES {
            let (x, y) = (a.0[i], b.0[i]);
            assert_eq!((a + b).0[i].to_bits(), (x + y).to_bits());
            assert_eq!((a * b).0[i].to_bits(), (x * y).to_bits());
            assert_eq!((a / b).0[i].to_bits(), (x / y).to_bits());
            assert_eq!((a - 2.0).0[i].to_bits(), (x - 2.0).to_bits());
            assert_eq!(Real::min(a, b).0[i].to_bits(), x.min(y).to_bits());
            assert_eq!(Real::sqrt(b).0[i].to_bits(), y.sqrt().to_bits());
            assert_eq!(a.gt(b).lane(i), x > y);
            assert_eq!(Real::is_finite(a).lane(i), x.is_finite());
            assert_eq!(a.each(f64::exp).0[i].to_bits(), x.exp().to_bits());
        }
        let chosen = F64x4::select(a.gt(F64x4::splat(0.0)), a, b);
        assert_eq!(chosen.0[..3], [1.5, 2.0, 1e-300]);
        assert_eq!(with_vector_units(|| (a * b).0[0]), 4.5);
    }
}
