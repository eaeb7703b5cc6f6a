//! One segment at a fixed length `d`: the paper's equilibrium matrices (Eq. 14-16) and the pose
//! that its bending gives (Eq. 11-12, 32-35, 13).
//!
//! The tip is `p = d (s_x, s_y, sqrt(1 - |s|^2))` in the segment's own frame, with
//! `s = xi / d` and `|s| = sin(inclination)`; the no-torsion and no-shear constraints
//! (Sec. II-A) leave exactly these two bending degrees of freedom at a given length.

use nalgebra::{Matrix2, Matrix3, Quaternion, Vector2, Vector3};

use super::real::{along, squared, Real, Rows3};
use super::ring::RingSums;
use crate::model::SegmentGeometry;

/// The scalar `c = d (l0 - d) / (2R)` of Eq. 16 (mm^2 / mm = mm).
#[inline]
pub fn bending_scale(geometry: &SegmentGeometry, length: f64) -> f64 {
    length * (geometry.rest_length - length) / (2.0 * geometry.spring_radius)
}

/// The paper's `A` and `B` (Eq. 15-16) at segment length `d` (mm).
pub fn equilibrium_matrices(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    length: f64,
) -> (Matrix2<f64>, Vector2<f64>) {
    (sums.a, sums.b * bending_scale(geometry, length))
}

/// The equilibrium of one segment at a fixed length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentPose {
    /// Segment length `d = |p|` (Eq. 4), mm.
    pub length: f64,
    /// `s = xi / d`, the horizontal tip direction scaled by `sin(inclination)`.
    pub s: Vector2<f64>,
    /// Whether the plate-collision limit (Eq. 3) holds the tip.
    pub at_limit: bool,
}

impl SegmentPose {
    /// The straight segment of length `d`.
    pub fn straight(length: f64) -> Self {
        SegmentPose {
            length,
            s: Vector2::zeros(),
            at_limit: false,
        }
    }

    /// `cos(inclination) = z / d`.
    #[inline]
    pub fn cos_inclination(&self) -> f64 {
        cos_inclination(self.bending())
    }

    /// `s` as the generic code takes it.
    #[inline(always)]
    fn bending(&self) -> [f64; 2] {
        [self.s.x, self.s.y]
    }

    /// Tip `p = (x, y, z)` in the segment's frame (mm).
    #[inline]
    pub fn tip(&self) -> Vector3<f64> {
        self.length * Vector3::new(self.s.x, self.s.y, self.cos_inclination())
    }

    /// `xi = (x, y)` (mm).
    #[inline]
    pub fn xi(&self) -> Vector2<f64> {
        self.s * self.length
    }

    /// Top-plate orientation `[w, x, y, z] = [z/d, -y/d, x/d, 0]` (Eq. 11-12): a turn by twice
    /// the inclination about the horizontal axis perpendicular to the tilt.
    #[inline]
    pub fn quaternion(&self) -> Quaternion<f64> {
        Quaternion::new(self.cos_inclination(), -self.s.y, self.s.x, 0.0)
    }

    /// Top-plate rotation (Eq. 32-33), written in `s` and `cos(inclination)`.
    #[inline]
    pub fn rotation(&self) -> Matrix3<f64> {
        self.frame_parts().0
    }

    /// `(rotation, tip, quaternion)` together, sharing one square root.
    #[inline]
    pub fn frame_parts(&self) -> (Matrix3<f64>, Vector3<f64>, Quaternion<f64>) {
        let (rotation, [x, y, z], [w, i, j, k]) = frame_parts(self.bending(), self.length);
        (
            Matrix3::from_fn(|r, c| rotation[r][c]),
            Vector3::new(x, y, z),
            Quaternion::new(w, i, j, k),
        )
    }

    /// Length of spring `v` with direction `e_v` (Eq. 35): `|l_v| = d - 2R e_v . s` (mm).
    #[inline]
    pub fn spring_length(&self, geometry: &SegmentGeometry, direction: [f64; 2]) -> f64 {
        self.length - bending_shortening(geometry, direction, self.bending())
    }

    /// Vector along spring `v` (Eq. 34): parallel to `p`, `l_v = p |l_v| / d` (mm).
    #[inline]
    pub fn spring_vector(&self, geometry: &SegmentGeometry, direction: [f64; 2]) -> Vector3<f64> {
        self.tip() * (self.spring_length(geometry, direction) / self.length)
    }

    /// Segment energy (Eq. 13): `1/2 sum_v k_v (l0 - |l_v|)^2` (N mm).
    #[inline]
    pub fn energy(
        &self,
        geometry: &SegmentGeometry,
        stiffness: &[f64],
        directions: &[[f64; 2]],
    ) -> f64 {
        let mut energy = EnergySum::new();
        for (&k, &e) in stiffness.iter().zip(directions) {
            energy.add(k, geometry.rest_length - self.spring_length(geometry, e));
        }
        energy.total()
    }
}

/// `cos(inclination) = sqrt(1 - |s|^2)` of a bending `s` (rounding kept from going below 0).
#[inline(always)]
pub(crate) fn cos_inclination<T: Real>(s: [T; 2]) -> T {
    (T::splat(1.0) - squared(s)).max(T::splat(0.0)).sqrt()
}

/// A segment of bending `s` and length `d` (mm) in its base plate's frame: its top plate's
/// rotation (Eq. 32-33, written in `s` and `cos(inclination)`), its tip `p = d (s, cos)`
/// (Eq. 4) and the rotation as the quaternion `[w, x, y, z] = [cos, -s_y, s_x, 0]` (Eq. 11-12),
/// sharing one square root.
#[inline(always)]
pub(crate) fn frame_parts<T: Real>(s: [T; 2], length: T) -> (Rows3<T>, [T; 3], [T; 4]) {
    let ([sx, sy], cz) = (s, cos_inclination(s));
    let one = T::splat(1.0);
    let rotation = [
        [one - sx * 2.0 * sx, sx * -2.0 * sy, sx * 2.0 * cz],
        [sx * -2.0 * sy, one - sy * 2.0 * sy, sy * 2.0 * cz],
        [sx * -2.0 * cz, sy * -2.0 * cz, one - squared(s) * 2.0],
    ];
    let tip = [sx * length, sy * length, cz * length];
    (rotation, tip, [cz, -sy, sx, T::splat(0.0)])
}

/// How much the bending `s` shortens the spring with direction `e_v` beyond the segment's
/// own length: `2R e_v . s` (mm), so `|l_v| = d - 2R e_v . s` (Eq. 35) and its compression
/// is `(l0 - d) + 2R e_v . s`.
#[inline(always)]
pub(crate) fn bending_shortening<T: Real>(
    geometry: &SegmentGeometry,
    direction: [f64; 2],
    s: [T; 2],
) -> T {
    along(direction, s) * (2.0 * geometry.spring_radius)
}

/// Eq. 13 summed spring by spring: `1/2 sum_v k_v (l0 - |l_v|)^2` (N mm), the sum started at
/// `-0.0` as Rust's `Sum` starts it.
pub(crate) struct EnergySum<T>(T);

impl<T: Real> EnergySum<T> {
    /// No spring yet.
    #[inline(always)]
    pub(crate) fn new() -> Self {
        EnergySum(T::splat(-0.0))
    }

    /// A spring of stiffness `k` stretched by `l0 - |l_v|` (mm).
    #[inline(always)]
    pub(crate) fn add(&mut self, k: T, stretch: T) {
        self.0 = self.0 + k * stretch * stretch;
    }

    /// The segment's energy.
    #[inline(always)]
    pub(crate) fn total(self) -> T {
        self.0 * 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_matches_rotation_and_tip_eq11_12_32() {
        let pose = SegmentPose {
            length: 12.0,
            s: Vector2::new(0.3, -0.2),
            at_limit: false,
        };
        let q = nalgebra::UnitQuaternion::from_quaternion(pose.quaternion());
        let rot = q.to_rotation_matrix().into_inner();
        assert!((rot - pose.rotation()).norm() < 1e-14);
        // Eq. 32 in x, y, z, d.
        let p = pose.tip();
        let (x, y, z, d2) = (p.x, p.y, p.z, p.norm_squared());
        let eq32 = Matrix3::new(
            -x * x + y * y + z * z,
            -2.0 * x * y,
            2.0 * x * z,
            -2.0 * x * y,
            x * x - y * y + z * z,
            2.0 * y * z,
            -2.0 * x * z,
            -2.0 * y * z,
            -x * x - y * y + z * z,
        ) / d2;
        assert!((eq32 - pose.rotation()).norm() < 1e-14);
        assert!((p.norm() - 12.0).abs() < 1e-12);
        // No shear: the top plate's normal turns by twice the inclination.
        let normal = pose.rotation().column(2).into_owned();
        let inclination = (p.z / 12.0).acos();
        assert!((normal.z - (2.0 * inclination).cos()).abs() < 1e-14);
    }

    #[test]
    fn spring_vectors_from_eq2_match_eq34_35() {
        let geometry = SegmentGeometry::new(31.0, 25.0, 63.0);
        let pose = SegmentPose {
            length: 20.0,
            s: Vector2::new(0.1, 0.05),
            at_limit: false,
        };
        let rot = pose.rotation();
        let p = pose.tip();
        for v in 1..=6 {
            // Any angle: Eq. 34-35 hold for every spring placement.
            let theta = 2.0 * std::f64::consts::PI * v as f64 / 6.0 + 0.1 * v as f64;
            let r = Vector3::new(theta.cos(), theta.sin(), 0.0) * 25.0;
            let spring = p + rot * r - r; // Eq. 2
            let e = [theta.cos(), theta.sin()];
            let expected_len = pose.spring_length(&geometry, e);
            assert!((spring.norm() - expected_len).abs() < 1e-12);
            // Eq. 34: the whole vector, parallel to p.
            assert!((spring - pose.spring_vector(&geometry, e)).norm() < 1e-12);
            assert!(spring.cross(&p).norm() < 1e-10);
        }
    }
}
