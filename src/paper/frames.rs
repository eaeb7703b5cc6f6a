//! The plate frames (Sec. II, Eq. 5): each top plate's frame in the base frame, the segments'
//! transforms composed base first, and the 3x3 and quaternion products they are composed with,
//! written once over [`Real`] so that the four-lane forward (`crate::vectorised`) is the same
//! operations, in the same order, bit for bit.

use std::ops::{Add, Mul, Sub};

use nalgebra::{Matrix3, Quaternion, Vector3};

use super::segment::SegmentPose;

/// A plate frame in the global (base) frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Orientation of the plate in the base frame.
    pub rotation: Matrix3<f64>,
    /// Centre of the plate, mm.
    pub origin: Vector3<f64>,
    /// The same rotation as a quaternion `[w, x, y, z]`, kept to avoid a matrix-to-quaternion
    /// conversion.
    pub orientation: Quaternion<f64>,
}

impl Frame {
    /// This plate's frame followed by a segment and its top plate of `thickness` (mm): base
    /// first, `T_global,i = T_global,i-1 * T(S_i)` (the documented reading of Eq. 5), the plate a
    /// rigid offset along its normal. `first`: this frame is the base (identity), taken as is.
    pub(crate) fn then(&self, segment: &SegmentPose, thickness: f64, first: bool) -> Frame {
        let (rotation, chord, orientation) = segment.frame_parts();
        let tip = chord + rotation.column(2) * thickness;
        if first {
            return Frame {
                rotation,
                origin: tip,
                orientation,
            };
        }
        // Written once over `Real` for this and the four-lane forward (`closed_form_lanes`), which
        // must agree bit for bit.
        let previous = rows_of(&self.rotation);
        let turned = matrix_vector(&previous, &[tip.x, tip.y, tip.z]);
        let [w, x, y, z] = quaternion_product(
            &quaternion_parts(&self.orientation),
            &quaternion_parts(&orientation),
        );
        Frame {
            rotation: from_rows(&matrix_product(&previous, &rows_of(&rotation))),
            origin: self.origin + Vector3::from(turned),
            orientation: Quaternion::new(w, x, y, z),
        }
    }

    /// The base frame.
    pub fn identity() -> Self {
        Frame {
            rotation: Matrix3::identity(),
            origin: Vector3::zeros(),
            orientation: Quaternion::identity(),
        }
    }
}

/// A rotation's rows.
fn rows_of(m: &Matrix3<f64>) -> Rows3<f64> {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The rotation with rows `rows`.
fn from_rows(rows: &Rows3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| rows[r][c])
}

/// `[w, x, y, z]` (the library's quaternion order).
pub(crate) fn quaternion_parts(q: &Quaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// The arithmetic shared by scalar and lane code: what is written once over `Real` is the same
/// operations, in the same order, for `f64` and for each lane of [`F64x4`].
pub trait Real: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> {}

impl Real for f64 {}

/// A 3x3 matrix, row-major.
pub type Rows3<T> = [[T; 3]; 3];

/// The product `a b` of two 3x3 matrices.
#[inline(always)]
pub fn matrix_product<T: Real>(a: &Rows3<T>, b: &Rows3<T>) -> Rows3<T> {
    std::array::from_fn(|r| {
        std::array::from_fn(|c| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c])
    })
}

/// The product `a v` of a 3x3 matrix and a vector.
#[inline(always)]
pub fn matrix_vector<T: Real>(a: &Rows3<T>, v: &[T; 3]) -> [T; 3] {
    std::array::from_fn(|r| a[r][0] * v[0] + a[r][1] * v[1] + a[r][2] * v[2])
}

/// The Hamilton product `p q` of quaternions `[w, x, y, z]`.
#[inline(always)]
pub fn quaternion_product<T: Real>(p: &[T; 4], q: &[T; 4]) -> [T; 4] {
    let ([pw, px, py, pz], [qw, qx, qy, qz]) = (*p, *q);
    [
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ]
}
