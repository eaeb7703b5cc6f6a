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
        // D[k][b] = sum over the points beyond segment k of dP/dz_kb x F (the cross terms).
        moments.clear();
        moments.resize(n, [Vector3::zeros(); 3]);
        let mut work = 0.0;
        let gravity = self.loads.gravity;
        if gravity != Vector3::zeros() {
            // The plates' weights, gathered going down the chain: `force` and `first` are the
            // total weight beyond segment `seg` (in frames after it) and `sum w c^T` (`c` each
            // plate's centre, base frame), so that segment's derivatives of their work are one
            // sum over its jets whatever the number of plates (linear in the segments).
            let (mut force, mut first) = (Vector3::zeros(), Matrix3::zeros());
            for seg in (0..n).rev() {
                if self.arm.plate_mass(seg) > 0.0 {
                    let weight = gravity * self.arm.plate_mass(seg);
                    let offset = Vector3::z() * (-0.5 * self.arm.segments()[seg].plate_thickness);
                    let centre = origins[seg + 1] + rotations[seg + 1] * offset;
                    work += weight.dot(&centre);
                    force += weight;
                    first += weight * centre.transpose();
                }
                if force == Vector3::zeros() {
                    continue; // No weight beyond this segment.
                }
                let jet = &frames[seg];
                let (parent, child) = (&rotations[seg], &rotations[seg + 1]);
                // With c = O_seg + R_seg (t + R l) for each centre (l in the frame after the
                // segment): dW/dz_a = F' . dt/dz_a + <dR/dz_a, M>, F' = R_seg^T F and
                // M = sum w' l^T = R_seg^T (sum w (c - O_(seg+1))^T) R_(seg+1); the same for
                // the second derivatives.
                let local_force = parent.tr_mul(&force);
                let moment = parent.tr_mul(&(first - force * origins[seg + 1].transpose())) * child;
                let (o, k) = (offsets[seg], coordinates[seg].dim());
                for (a, moment_a) in moments[seg].iter_mut().enumerate().take(k) {
                    let (turn, shift) = jet.first_derivatives(a);
                    point.load_gradient[o + a] -= local_force.dot(&shift) + turn.dot(&moment);
                    // sum over the centres of dc/dz_a x w = R_seg (dt x F' + sum (dR l) x w'),
                    // the last the axial vector of dR M^T.
                    let spin = turn * moment.transpose();
                    let axial = Vector3::new(
                        spin[(1, 2)] - spin[(2, 1)],
                        spin[(2, 0)] - spin[(0, 2)],
                        spin[(0, 1)] - spin[(1, 0)],
                    );
                    *moment_a += parent * (shift.cross(&local_force) + axial);
                    for b in a..k {
                        let (turn, shift) = jet.second_derivatives(a, b);
                        let entry = local_force.dot(&shift) + turn.dot(&moment);
                        point.load_hessian[(o + a) + (o + b) * total] -= entry;
                        if b != a {
                            point.load_hessian[(o + b) + (o + a) * total] -= entry;
                        }
                    }
                }
            }
        }
        // The end effector, one point through every segment below it (its velocities are the
        // tip's Jacobian, needed with or without a tip force; a single point has nothing to
        // gather).
        let (tip, force) = (origins[n], self.loads.tip_force);
        work += force.dot(&tip);
        let pushed = force != Vector3::zeros();
        for seg in 0..n {
            let jet = &frames[seg];
            let local = rotations[seg + 1].transpose() * (tip - origins[seg + 1]);
            let parent = &rotations[seg];
            let (o, k) = (offsets[seg], coordinates[seg].dim());
            for (a, moment) in moments[seg].iter_mut().enumerate().take(k) {
                let velocity = parent * jet.point_velocity(&local, a);
                point.load_gradient[o + a] -= force.dot(&velocity);
                *moment += velocity.cross(&force);
                point.tip_jacobian[3 * (o + a)..3 * (o + a) + 3]
                    .copy_from_slice(velocity.as_slice());
                if pushed {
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

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector, Vector2, Vector3};

    use super::super::problem::{compression, Coordinates, LoadedProblem, Loads};
    use crate::jet::{FrameJets, Jet};
    use crate::model::{Collisions, SpringLaw};
    use crate::test_support::{loaded_arm, Rng};

    /// The potential's gradient and Hessian summed the long way, spring by spring and loaded
    /// point by point through every segment below it, with the frames' jets:
    /// `-sum_p f_p . d2P_p/dz2` and `sum_v k_v W(delta_v)` composed per spring.
    fn long_way(
        problem: &LoadedProblem<'_>,
        coordinates: &[Coordinates],
    ) -> (f64, DVector<f64>, DMatrix<f64>) {
        let arm = problem.arm;
        let n = coordinates.len();
        let offsets: Vec<usize> = (0..n)
            .map(|i| coordinates[..i].iter().map(|c| c.dim()).sum())
            .collect();
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        let (mut potential, mut gradient, mut hessian) =
            (0.0, DVector::zeros(total), DMatrix::zeros(total, total));
        let mut frames = Vec::new();
        for (i, c) in coordinates.iter().enumerate() {
            let (sx, sy, d) = problem.bending_jets(i, c);
            let geometry = &arm.segments()[i];
            let mut energy = Jet::constant(0.0);
            for (&k, &[ex, ey]) in problem.ring(i).iter().zip(arm.directions(i)) {
                let delta = compression(geometry, [ex, ey], sx, sy, d);
                let (force, slope, work) = arm.law(i).evaluate(delta.value);
                energy = energy + delta.compose(work, force, slope).scale(k);
            }
            potential += energy.value;
            for a in 0..c.dim() {
                gradient[offsets[i] + a] += energy.gradient[a];
                for b in 0..c.dim() {
                    hessian[(offsets[i] + a, offsets[i] + b)] += energy.hessian[(a, b)];
                }
            }
            frames.push(FrameJets::new(sx, sy, d, geometry.plate_thickness));
        }
        let (rotations, origins) = FrameJets::compose(&frames);
        let mut points = vec![(n, Vector3::zeros(), problem.loads.tip_force)];
        for i in 0..n {
            let offset = Vector3::z() * (-0.5 * arm.segments()[i].plate_thickness);
            points.push((i + 1, offset, problem.loads.gravity * arm.plate_mass(i)));
        }
        for (frame, offset, force) in points {
            let at = origins[frame] + rotations[frame] * offset;
            potential -= force.dot(&at);
            // dP/dz for every coordinate below the point, then d2P within and across segments.
            let mut velocities = vec![Vector3::zeros(); total];
            for seg in 0..frame {
                let local = rotations[seg + 1].transpose() * (at - origins[seg + 1]);
                for a in 0..coordinates[seg].dim() {
                    let row = offsets[seg] + a;
                    velocities[row] = rotations[seg] * frames[seg].point_velocity(&local, a);
                    gradient[row] -= force.dot(&velocities[row]);
                    for b in 0..coordinates[seg].dim() {
                        let second = rotations[seg] * frames[seg].point_acceleration(&local, a, b);
                        hessian[(row, offsets[seg] + b)] -= force.dot(&second);
                    }
                }
            }
            for j in 0..frame {
                for a in 0..coordinates[j].dim() {
                    let omega = frames[j].angular_velocity(&rotations[j], a);
                    for k in j + 1..frame {
                        for b in 0..coordinates[k].dim() {
                            let (row, column) = (offsets[j] + a, offsets[k] + b);
                            let entry = -force.dot(&omega.cross(&velocities[column]));
                            hessian[(row, column)] += entry;
                            hessian[(column, row)] += entry;
                        }
                    }
                }
            }
        }
        (potential, gradient, hessian)
    }

    /// The evaluation (each ring's two sums over its springs, each segment's force and moment
    /// matrix beyond it) is the long way's to rounding: free, held and closed segments, linear
    /// and stiffening laws, a tip force and gravity on plates of different masses, 1-4
    /// segments.
    #[test]
    fn the_gathered_sums_are_the_long_ways_to_rounding() {
        let mut rng = Rng(37);
        for trial in 0..60 {
            let n = 1 + trial % 4;
            let law = if trial % 2 == 0 {
                SpringLaw::Linear
            } else {
                SpringLaw::polynomial(&[0.03, 0.002]).unwrap()
            };
            let (arm, stiffness, _) = loaded_arm(&mut rng, n, law, true);
            let loads = Loads {
                tip_force: Vector3::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), -2.0),
                gravity: Vector3::new(rng.uniform(-9.0, 9.0), rng.uniform(-9.0, 9.0), -9.81),
            };
            let problem = LoadedProblem::new(&arm, &stiffness, 40.0, loads, Collisions::Exact);
            let coordinates: Vec<Coordinates> = (0..n)
                .map(|i| {
                    let d = arm.segments()[i].rest_length * rng.uniform(0.5, 0.9);
                    match rng.uniform(0.0, 1.0) {
                        u if u < 0.4 => Coordinates::limited(d, rng.uniform(0.0, 6.0)),
                        u if u < 0.9 => {
                            let r = arm.segments()[i].max_inclination_sine(d) * 0.6;
                            Coordinates::free(
                                d,
                                Vector2::new(rng.uniform(-r, r), rng.uniform(-r, r)),
                            )
                        }
                        _ => Coordinates::closed(),
                    }
                })
                .collect();
            let (potential, ours) = problem.evaluate(&coordinates);
            let (theirs_potential, gradient, hessian) = long_way(&problem, &coordinates);
            let scale = hessian.abs().max().max(1.0);
            assert!(
                (potential - theirs_potential).abs() <= 1e-12 * theirs_potential.abs().max(1.0),
                "{trial}: {potential} vs {theirs_potential}"
            );
            for (row, (a, b)) in ours.gradient.iter().zip(gradient.iter()).enumerate() {
                let allowed = 1e-12 * gradient.abs().max().max(1.0);
                assert!((a - b).abs() <= allowed, "{trial} g[{row}]: {a} vs {b}");
            }
            for (index, (a, b)) in ours.hessian.iter().zip(hessian.iter()).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-12 * scale,
                    "{trial} H[{index}]: {a} vs {b}"
                );
            }
        }
    }
}
