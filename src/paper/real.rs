//! The number type the closed form (Sec. III) is written in: one configuration's `f64`, or
//! several configurations side by side (the four lanes of the vectorised forward).
//!
//! The closed form's arithmetic -- the ring sums (Eq. 15-17), the free bending (Eq. 14), the
//! radial projection onto the plate limit (Eq. 3), the springs in series (Eq. 18), the energy
//! (Eq. 13), the tendon's pull and the frames (Eq. 5, 32-33) -- is written once, generic over
//! [`Real`], and instantiated for `f64` by the one-configuration path and for the lanes by the
//! vectorised one. Every operation of a [`Real`] is the IEEE operation of `f64` (on each lane),
//! with no fused multiply-add and no reassociation, so the same generic code gives the same
//! bits in both: the equality holds by construction, and a change to the physics is made once.
//!
//! Control flow is the one thing the two cannot share, and the shared code has none on values
//! but [`Real::select`] between cheap sides. Where the scalar path branches around costly
//! arithmetic (the projection onto the plate limit, the pull of a limited segment), the shared
//! code is the arithmetic of each side, the scalar path branches to it (computing, and waiting
//! for, only the side taken) and the lanes compute both and select per lane. Where the scalar
//! path takes a road the lanes do not have (a pivoted solve, a force search, an error), the
//! lanes flag the configuration and leave it to the scalar path.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// Values that the closed form is computed in: `f64`, or lanes of `f64` computed side by side.
///
/// Each operation must be, per lane, exactly the `f64` operation of the same name (IEEE
/// rounding, no fused multiply-add, no reassociation); the shared code relies on nothing else.
/// The operations with an `f64` operand on the right apply that one value to every lane.
pub trait Real:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// Per lane truth values, as comparisons give them (`bool` for `f64`).
    type Mask: Copy
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;

    /// The same value in every lane.
    fn splat(value: f64) -> Self;

    /// `f64::sqrt` per lane.
    fn sqrt(self) -> Self;

    /// `f64::min` per lane.
    fn min(self, other: Self) -> Self;

    /// `f64::max` per lane.
    fn max(self, other: Self) -> Self;

    /// `f64::abs` per lane.
    fn abs(self) -> Self;

    /// `self > other` per lane.
    fn gt(self, other: Self) -> Self::Mask;

    /// `self < other` per lane.
    fn lt(self, other: Self) -> Self::Mask;

    /// `self <= other` per lane.
    fn le(self, other: Self) -> Self::Mask;

    /// `self >= other` per lane.
    fn ge(self, other: Self) -> Self::Mask;

    /// `self == other` per lane.
    fn eq(self, other: Self) -> Self::Mask;

    /// `f64::is_finite` per lane.
    fn is_finite(self) -> Self::Mask;

    /// Per lane `if mask { yes } else { no }`.
    fn select(mask: Self::Mask, yes: Self, no: Self) -> Self;

    /// A scalar function of one `f64` applied to each lane: how the closed form uses the
    /// geometry's own scalar formulas (the plate limit of Eq. 3 and its slope) on lanes.
    fn each(self, f: impl Fn(f64) -> f64) -> Self;

    /// The sum of `items`, started where Rust's `Sum` for `f64` starts, at `-0.0` (so that a
    /// sum of zeros is the scalar path's `-0.0` or `0.0` to the sign).
    #[inline(always)]
    fn sum(items: impl Iterator<Item = Self>) -> Self {
        items.fold(Self::splat(-0.0), |total, item| total + item)
    }
}

impl Real for f64 {
    type Mask = bool;

    #[inline(always)]
    fn splat(value: f64) -> Self {
        value
    }

    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }

    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }

    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }

    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }

    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }

    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self < other
    }

    #[inline(always)]
    fn le(self, other: Self) -> bool {
        self <= other
    }

    #[inline(always)]
    fn ge(self, other: Self) -> bool {
        self >= other
    }

    #[inline(always)]
    fn eq(self, other: Self) -> bool {
        self == other
    }

    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }

    #[inline(always)]
    fn select(mask: bool, yes: Self, no: Self) -> Self {
        if mask {
            yes
        } else {
            no
        }
    }

    #[inline(always)]
    fn each(self, f: impl Fn(f64) -> f64) -> Self {
        f(self)
    }
}

/// A 3x3 matrix, row-major.
pub type Rows3<T> = [[T; 3]; 3];

/// `e . s` of a spring's direction `e` and a bending `s`, `e_x s_x + e_y s_y`.
#[inline(always)]
pub(crate) fn along<T: Real>([ex, ey]: [f64; 2], [sx, sy]: [T; 2]) -> T {
    sx * ex + sy * ey
}

/// `a . b` of two plane vectors, `a_x b_x + a_y b_y`.
#[inline(always)]
pub(crate) fn dot<T: Real>([ax, ay]: [T; 2], [bx, by]: [T; 2]) -> T {
    ax * bx + ay * by
}

/// `s . s`: for a bending `s`, the squared sine of the segment's inclination (Sec. II-A).
#[inline(always)]
pub(crate) fn squared<T: Real>(s: [T; 2]) -> T {
    dot(s, s)
}
