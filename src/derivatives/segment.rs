//! One segment's derivatives at its pose (Sec. IV): the control matrix `M` (Eq. 19), the
//! bending's sensitivity `ds/dk` at a fixed length and `ds/dd` (Eq. 25-26), free, slid along
//! the plate limit, or on the exact disc's boundary.

use nalgebra::{Matrix2, Vector2};

use crate::exact::DiscKkt;
use crate::model::{Collisions, SegmentGeometry};
use crate::paper::{bending_scale, RingSums, SegmentPose};

/// The paper's `M` (Eq. 19) of one segment at its pose: the derivative of the equilibrium
/// residual `A xi + B` with respect to each `k_v` at a fixed tip, column `v` being
/// `e_v (e_v . xi + c)` with `c = d (l0 - d) / (2R)`. Units: mm. Written row-major into
/// `out` (`2 * n_springs` values: the x row, then the y row). At the rest length with a
/// straight segment, `M = 0`: stiffness has no bending authority there.
///
/// ```
/// use stiffarm::derivatives::control_matrix;
/// use stiffarm::paper::SegmentPose;
/// use stiffarm::ArmGeometry;
/// let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
/// let (geometry, directions) = (&arm.segments()[0], arm.directions(0));
/// let mut m = [0.0; 12];
/// // Straight at d = 21 mm: column v is e_v c, c = d (l0 - d) / (2R) = 4.2 mm.
/// control_matrix(geometry, directions, &SegmentPose::straight(21.0), &mut m);
/// assert!((m[0] - 4.2).abs() < 1e-12 && m[6] == 0.0); // spring 1, on +x
/// // At the rest length there is nothing to bend with.
/// control_matrix(geometry, directions, &SegmentPose::straight(31.0), &mut m);
/// assert!(m.iter().all(|&entry| entry.abs() < 1e-12));
/// ```
pub fn control_matrix(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    out: &mut [f64],
) {
    let n = directions.len();
    let xi = pose.xi();
    let c = bending_scale(geometry, pose.length);
    for (v, &[ex, ey]) in directions.iter().enumerate() {
        let weight = ex * xi.x + ey * xi.y + c;
        out[v] = ex * weight;
        out[n + v] = ey * weight;
    }
}

/// The inverse of a 2x2 matrix by its adjugate.
pub(crate) fn inverse(a: &Matrix2<f64>) -> Matrix2<f64> {
    let det = a[(0, 0)] * a[(1, 1)] - a[(0, 1)] * a[(1, 0)];
    Matrix2::new(a[(1, 1)], -a[(0, 1)], -a[(1, 0)], a[(0, 0)]) / det
}

/// Derivatives of one segment's bending `s = xi / d` as `forward` computes it (Eq. 14, then the
/// collision limit per `workspace`): writes `ds/dk_v` at fixed length into `by_stiffness`
/// (per N/mm) and returns `ds/dd` (per mm).
///
/// Free: `s* = -beta g`, `beta = (l0 - d)/(2R)`, `g = A^-1 b`, so
/// `ds*/dk_v = -beta A^-1 e_v (1 - e_v . g)` and `ds*/dd = g / (2R)`.
/// On the limit `s = sigma(d) n`, `n = s*/|s*|`, `sigma = d/(2 R_o)`: the tip slides along the
/// boundary, `ds = sigma/|s*| (I - n n^T) ds* + n dsigma`.
pub fn bending_derivatives(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    workspace: Collisions,
    by_stiffness: &mut [Vector2<f64>],
) -> Vector2<f64> {
    let a_inv = inverse(&sums.a);
    let g = a_inv * sums.b;
    let beta = (geometry.rest_length - pose.length) / (2.0 * geometry.spring_radius);
    let by_length_free = g / (2.0 * geometry.spring_radius);
    for (slot, &[ex, ey]) in by_stiffness.iter_mut().zip(directions) {
        let e = Vector2::new(ex, ey);
        *slot = -beta * (1.0 - e.dot(&g)) * (a_inv * e);
    }
    if !pose.at_limit || workspace == Collisions::None {
        return by_length_free;
    }
    if workspace == Collisions::Exact {
        return disc_boundary_derivatives(sums, geometry, directions, pose, by_stiffness);
    }
    let free = -beta * g;
    let free_norm = free.norm();
    let n = free / free_norm;
    let sigma = pose.s.norm();
    let tangent = (Matrix2::identity() - n * n.transpose()) * (sigma / free_norm);
    for slot in by_stiffness.iter_mut() {
        *slot = tangent * *slot;
    }
    // sigma = min(d / (2 R_o), 1): it grows with d until the cap.
    tangent * by_length_free + n * geometry.max_inclination_slope(pose.length)
}

/// `ds/dk_v` and `ds/dd` of the energy minimum on the disc's boundary (`workspace='exact'`
/// with the limit active), by implicit differentiation of its optimality conditions
/// `(H + mu I) s = -g`, `s . s = sigma^2` with `H = 4 R^2 A`, `g = 2 R (l0 - d) b`:
/// `[H + mu I, s; s^T, 0] [ds; dmu] = [-dg - dH s; sigma dsigma]`.
fn disc_boundary_derivatives(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    pose: &SegmentPose,
    by_stiffness: &mut [Vector2<f64>],
) -> Vector2<f64> {
    let kkt = DiscKkt::new(sums, geometry, pose.length, pose.s);
    let (r, u) = (geometry.spring_radius, geometry.rest_length - pose.length);
    for (slot, &[ex, ey]) in by_stiffness.iter_mut().zip(directions) {
        let e = Vector2::new(ex, ey);
        *slot = kkt
            .solve(-e * (2.0 * r * (u + 2.0 * r * e.dot(&pose.s))), 0.0)
            .0;
    }
    kkt.by_length(sums, geometry, pose.length, pose.s).0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{forward, ArmPose};
    use crate::model::Configuration;
    use crate::model::{LengthModel, Model};
    use crate::paper::equilibrium_matrices;
    use crate::test_support::{hardware_arm, FIG3};

    #[test]
    fn control_matrix_is_the_residual_derivative_and_gives_eq26() {
        let (arm, k) = (hardware_arm(1), FIG3);
        let mut pose = ArmPose::new(&arm);
        let options = Model::new(LengthModel::Paper, Collisions::None).unwrap();
        forward(&Configuration::new(&arm, &k, 24.0, options), &mut pose).unwrap();
        let geometry = &arm.segments()[0];
        let segment = pose.segments[0];
        let mut m = [0.0; 12];
        control_matrix(geometry, arm.directions(0), &segment, &mut m);
        // Residual A xi + B at the fixed tip, differentiated by each k_v numerically.
        let residual = |k: &[f64]| {
            let sums = RingSums::new(k, arm.directions(0));
            let (a, b) = equilibrium_matrices(&sums, geometry, 24.0);
            a * segment.xi() + b
        };
        for v in 0..6 {
            let (mut up, mut down) = (k, k);
            up[v] += 1e-6;
            down[v] -= 1e-6;
            let fd = (residual(&up) - residual(&down)) / 2e-6;
            assert!((fd.x - m[v]).abs() < 1e-7 && (fd.y - m[6 + v]).abs() < 1e-7);
        }
        // Eq. 26: dxi/dK = -A^-1 M equals d * ds/dk from the bending derivatives.
        let mut by_k = [Vector2::zeros(); 6];
        bending_derivatives(
            &pose.sums[0],
            geometry,
            arm.directions(0),
            &segment,
            Collisions::None,
            &mut by_k,
        );
        let a_inv = inverse(&pose.sums[0].a);
        for v in 0..6 {
            let eq26 = -(a_inv * Vector2::new(m[v], m[6 + v]));
            assert!((eq26 - by_k[v] * 24.0).norm() < 1e-12);
        }
        // Rest length: no bending authority.
        forward(&Configuration::new(&arm, &k, 31.0, options), &mut pose).unwrap();
        control_matrix(geometry, arm.directions(0), &pose.segments[0], &mut m);
        assert!(m.iter().all(|&v| v == 0.0));
    }
}
