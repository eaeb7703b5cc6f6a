//! The plate frames (Sec. II, Eq. 5): each top plate's frame in the base frame, the segments'
//! transforms composed base first, and the 3x3 and quaternion products they are composed with,
//! written once over [`Real`] so that the four-lane forward (`crate::vectorised`) is the same
//! operations, in the same order, bit for bit.

use nalgebra::{Matrix3, Quaternion, Vector3};

use super::real::{Real, Rows3};
use super::segment::{frame_parts, SegmentPose};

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
        let top = Placement::of_segment([segment.s.x, segment.s.y], segment.length, thickness);
        let placement = if first {
            top
        } else {
            self.placement().then(&top)
        };
        let Placement {
            rotation,
            origin: [x, y, z],
            orientation: [w, i, j, k],
        } = placement;
        Frame {
            rotation: Matrix3::from_fn(|r, c| rotation[r][c]),
            origin: Vector3::new(x, y, z),
            orientation: Quaternion::new(w, i, j, k),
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

    /// This frame as the generic code holds it.
    fn placement(&self) -> Placement<f64> {
        let m = &self.rotation;
        let row = |r: usize| [m[(r, 0)], m[(r, 1)], m[(r, 2)]];
        Placement {
            rotation: [row(0), row(1), row(2)],
            origin: [self.origin.x, self.origin.y, self.origin.z],
            orientation: quaternion_parts(&self.orientation),
        }
    }
}

/// `[w, x, y, z]` (the library's quaternion order).
pub(crate) fn quaternion_parts(q: &Quaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// A plate's frame in another's: rotation, origin (mm) and the rotation as a quaternion
/// `[w, x, y, z]`, for one configuration (`f64`) or several side by side.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Placement<T> {
    pub rotation: Rows3<T>,
    pub origin: [T; 3],
    pub orientation: [T; 4],
}

impl<T: Real> Placement<T> {
    /// The top plate of a segment of bending `s` and length `d` (mm) in its base plate's frame:
    /// the segment's tip (Eq. 4) and rotation (Eq. 32-33, 11-12), the plate's centre offset by
    /// `thickness` (mm) along its normal (the rotation's third column).
    #[inline(always)]
    pub(crate) fn of_segment(s: [T; 2], length: T, thickness: f64) -> Self {
        let (rotation, [x, y, z], orientation) = frame_parts(s, length);
        let normal = [rotation[0][2], rotation[1][2], rotation[2][2]];
        Placement {
            rotation,
            origin: [
                x + normal[0] * thickness,
                y + normal[1] * thickness,
                z + normal[2] * thickness,
            ],
            orientation,
        }
    }

    /// `next`, given in this frame, in this frame's frame: `T T_next` (Eq. 5, base first).
    #[inline(always)]
    pub(crate) fn then(&self, next: &Placement<T>) -> Self {
        let ([x, y, z], [dx, dy, dz]) = (self.origin, matrix_vector(&self.rotation, &next.origin));
        Placement {
            rotation: matrix_product(&self.rotation, &next.rotation),
            origin: [x + dx, y + dy, z + dz],
            orientation: quaternion_product(&self.orientation, &next.orientation),
        }
    }
}

// The products are written out entry by entry: `std::array::from_fn`'s closures are not
// always inlined into the lanes' loop, and each call there costs more than its arithmetic.

/// The product `a b` of two 3x3 matrices.
#[inline(always)]
pub(crate) fn matrix_product<T: Real>(a: &Rows3<T>, b: &Rows3<T>) -> Rows3<T> {
    let entry = |r: usize, c: usize| a[r][0] * b[0][c] + a[r][1] * b[1][c] + a[r][2] * b[2][c];
    [
        [entry(0, 0), entry(0, 1), entry(0, 2)],
        [entry(1, 0), entry(1, 1), entry(1, 2)],
        [entry(2, 0), entry(2, 1), entry(2, 2)],
    ]
}

/// The product `a v` of a 3x3 matrix and a vector.
#[inline(always)]
pub(crate) fn matrix_vector<T: Real>(a: &Rows3<T>, v: &[T; 3]) -> [T; 3] {
    let entry = |r: usize| a[r][0] * v[0] + a[r][1] * v[1] + a[r][2] * v[2];
    [entry(0), entry(1), entry(2)]
}

/// The Hamilton product `p q` of quaternions `[w, x, y, z]`.
#[inline(always)]
pub(crate) fn quaternion_product<T: Real>(p: &[T; 4], q: &[T; 4]) -> [T; 4] {
    let ([pw, px, py, pz], [qw, qx, qy, qz]) = (*p, *q);
    [
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ]
}
