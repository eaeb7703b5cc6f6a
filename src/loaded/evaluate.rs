//! The potential of a loaded problem at one point with its exact gradient and Hessian:
//! each segment's spring energy from its jets and, under loads, the work of the tip force and
//! of gravity on the plates through the chain of frames (Eq. 5, 32-33), written into a
//! workspace [`Point`].

use nalgebra::{Matrix3, Vector3};

#[cfg(test)]
use super::problem::Evaluation;
use super::problem::{Coordinates, LoadedProblem};
use super::workspace::{Chain, Point};
use crate::jet::FrameJets;

impl LoadedProblem<'_> {
    /// The potential (N mm), its gradient and Hessian in the coordinates and the tip's
    /// Jacobian.
    #[cfg(test)]
    pub(super) fn evaluate(&self, coordinates: &[Coordinates]) -> (f64, Evaluation) {
        let mut point = Point::default();
        self.evaluate_into(coordinates, true, &mut point, &mut Chain::default());
        (point.potential, point.to_evaluation())
    }

    /// The potential with its gradient and Hessian at `coordinates`, into `point` (in the
    /// memory it has) and, with `frames`, the loads' part (the work of the tip force and of
    /// gravity on the plates, through the chain of frames), the tip and its Jacobian; without,
    /// the springs' energy alone, which is the potential when there is no load.
    pub(super) fn evaluate_into(
        &self,
        coordinates: &[Coordinates],
        frames: bool,
        point: &mut Point,
        chain: &mut Chain,
    ) {
        let n = coordinates.len();
        chain.offsets.clear();
        let mut total = 0;
        for c in coordinates {
            chain.offsets.push(total);
            total += c.dim();
        }
        point.reset(coordinates, self.loads, frames, total);
        chain.frames.clear();
        let (mut energy, mut least_slope) = (0.0, f64::INFINITY);
        for (i, c) in coordinates.iter().enumerate() {
            let bending = self.bending_jets(i, c);
            let (jet, least) = self.spring_energy(i, bending);
            let (o, k) = (chain.offsets[i], c.dim());
            energy += jet.value;
            least_slope = least_slope.min(least);
            for a in 0..k {
                point.gradient[o + a] += jet.gradient[a];
                for b in 0..k {
                    point.hessian[(o + a) + (o + b) * total] += jet.hessian[(a, b)];
                }
            }
            if frames {
                let (sx, sy, d) = bending;
                let thickness = self.arm.segments()[i].plate_thickness;
                chain.frames.push(FrameJets::new(sx, sy, d, thickness));
            }
        }
        point.energy = energy;
        point.potential = energy;
        point.least_slope = least_slope;
        if !frames {
            return;
        }
        let Chain {
            frames,
            rotations,
            origins,
            moments,
            offsets,
        } = chain;
        rotations.clear();
        origins.clear();
        rotations.push(Matrix3::identity());
        origins.push(Vector3::zeros());
        for (i, jets) in frames.iter().enumerate() {
            let t = Vector3::from_fn(|r, _| jets.translation[r].value);
            origins.push(origins[i] + rotations[i] * t);
            rotations.push(rotations[i] * jets.rotation_value());
        }
        // The loaded points: each plate's centre (its mass) and the end effector.
        let gravity = self.loads.gravity;
        let mut work = 0.0;
        // D[k][b] = sum over the points beyond segment k of dP/dz_kb x F (the cross terms).
        moments.clear();
        moments.resize(n, [Vector3::zeros(); 3]);
        for index in 0..=n {
            let (frame, offset, force, is_tip) = if index < n {
                if !(self.arm.plate_mass(index) > 0.0 && gravity != Vector3::zeros()) {
                    continue;
                }
                let thickness = self.arm.segments()[index].plate_thickness;
                let offset = Vector3::z() * (-0.5 * thickness);
                (
                    index + 1,
                    offset,
                    gravity * self.arm.plate_mass(index),
                    false,
                )
            } else {
                (n, Vector3::zeros(), self.loads.tip_force, true)
            };
            let point_at = origins[frame] + rotations[frame] * offset;
            work += force.dot(&point_at);
            for seg in 0..frame {
                let jet = &frames[seg];
                let local = rotations[seg + 1].transpose() * (point_at - origins[seg + 1]);
                let parent = &rotations[seg];
                let (o, k) = (offsets[seg], coordinates[seg].dim());
                for (a, moment) in moments[seg].iter_mut().enumerate().take(k) {
                    let velocity = parent * jet.point_velocity(&local, a);
                    point.load_gradient[o + a] -= force.dot(&velocity);
                    *moment += velocity.cross(&force);
                    if is_tip {
                        point.tip_jacobian[3 * (o + a)..3 * (o + a) + 3]
                            .copy_from_slice(velocity.as_slice());
                    }
                    for b in 0..k {
                        let second = parent * jet.point_acceleration(&local, a, b);
                        point.load_hessian[(o + a) + (o + b) * total] -= force.dot(&second);
                    }
                }
            }
        }
        // d2P / dz_ja dz_kb = omega_ja x dP/dz_kb for j < k (FrameJets::angular_velocity).
        for j in 0..n {
            for a in 0..coordinates[j].dim() {
                let omega = frames[j].angular_velocity(&rotations[j], a);
                for k in j + 1..n {
                    for (b, moment) in moments[k].iter().enumerate().take(coordinates[k].dim()) {
                        let entry = -omega.dot(moment);
                        let (row, column) = (offsets[j] + a, offsets[k] + b);
                        point.load_hessian[row + column * total] += entry;
                        point.load_hessian[column + row * total] += entry;
                    }
                }
            }
        }
        for (value, load) in point.gradient.iter_mut().zip(&point.load_gradient) {
            *value += load;
        }
        for (value, load) in point.hessian.iter_mut().zip(&point.load_hessian) {
            *value += load;
        }
        point.potential = energy - work;
        point.tip = origins[n];
    }
}
