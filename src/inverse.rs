//! The direct stiffness solve (DESIGN.md, not in the paper): at a fixed segment length the
//! equilibrium condition `A xi* + B = M(xi*) K = 0` (Eq. 14-16, 19) is linear in `K`, so the
//! ring that puts a free tip exactly at `xi*` is one QP.

use nalgebra::{DMatrix, DVector, Vector2};

use crate::error::Result;
use crate::geometry::SegmentGeometry;
use crate::qp::{BoxQp, QpOutcome};
use crate::segment::bending_scale;

/// The ring stiffness closest to `reference` (N/mm) with `M(xi*) K = 0` and
/// `lower <= K <= upper`, for tip `xi*` (mm) at segment length `length` (mm).
/// [`QpOutcome::Infeasible`] means no ring within the bounds holds the tip there.
pub fn ring_for_tip(
    geometry: &SegmentGeometry,
    directions: &[[f64; 2]],
    tip: Vector2<f64>,
    length: f64,
    lower: &[f64],
    upper: &[f64],
    reference: &[f64],
) -> Result<QpOutcome> {
    let n = directions.len();
    let c = bending_scale(geometry, length);
    // Row-scale M so the equality is well conditioned whatever the length scale.
    let scale = 1.0 / (tip.norm() + c.abs()).max(f64::MIN_POSITIVE);
    let mut m = DMatrix::<f64>::zeros(2, n);
    for (v, &[ex, ey]) in directions.iter().enumerate() {
        let weight = (ex * tip.x + ey * tip.y + c) * scale;
        m[(0, v)] = ex * weight;
        m[(1, v)] = ey * weight;
    }
    let hessian = DMatrix::<f64>::identity(n, n) * 2.0;
    let linear = DVector::from_iterator(n, reference.iter().map(|r| -2.0 * r));
    BoxQp {
        hessian: &hessian,
        linear: &linear,
        equality: Some(&m),
        lower,
        upper,
    }
    .solve()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ForwardOptions;
    use crate::geometry::ArmGeometry;

    #[test]
    fn the_solved_ring_puts_the_tip_there() {
        let arm = ArmGeometry::new(6, &[10.0], &[8.0], &[8.0]).unwrap();
        let target = Vector2::new(0.9, 0.3);
        let length = (0.9f64 * 0.9 + 0.3 * 0.3 + 4.5 * 4.5).sqrt();
        let QpOutcome::Solved(k) = ring_for_tip(
            &arm.segments()[0],
            arm.directions(),
            target,
            length,
            &[0.05; 6],
            &[2.0; 6],
            &[1.0; 6],
        )
        .unwrap() else {
            panic!("reachable")
        };
        let mut pose = arm.new_pose();
        arm.forward(&k, length, ForwardOptions::default(), &mut pose)
            .unwrap();
        assert!(
            (pose.segments[0].xi() - target).norm() < 1e-7,
            "{:?}",
            pose.segments[0].xi()
        );
        // Far outside what the bounds allow: infeasible.
        let far = ring_for_tip(
            &arm.segments()[0],
            arm.directions(),
            Vector2::new(3.0, 0.0),
            length,
            &[0.9; 6],
            &[1.1; 6],
            &[1.0; 6],
        )
        .unwrap();
        assert!(matches!(far, QpOutcome::Infeasible));
    }
}
