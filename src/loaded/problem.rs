//! The loaded problem of one configuration and what its solve and derivatives share: each
//! segment's coordinates as it is held (free, on its plate limit, closed), its frame
//! (Eq. 32-33) and spring energy as second-order jets, and the total potential with its exact
//! gradient and Hessian.

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, Vector2, Vector3};

use crate::jet::{FrameJets, Jet};
use crate::model::validate::named_options;
use crate::model::{ArmGeometry, Collisions, SegmentGeometry, SpringLaw};
use crate::paper::SegmentPose;

/// The loads on one configuration, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loads {
    /// Force on the end effector, N.
    pub tip_force: Vector3<f64>,
    /// Gravitational acceleration on every plate's mass, m/s^2 (kg m/s^2 = N).
    pub gravity: Vector3<f64>,
}

impl Loads {
    /// No load.
    pub fn none() -> Self {
        Loads {
            tip_force: Vector3::zeros(),
            gravity: Vector3::zeros(),
        }
    }
}

/// How the tendon responds to a small extra load (`tip_compliance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TendonHold {
    /// Its length is held (a position-controlled winch): a taut tendon keeps `sum d = l_t`.
    Length,
    /// Its force is held (a force-controlled winch): the lengths are free.
    Force,
}

named_options!(TendonHold, "hold", { Length => "length", Force => "force" });

/// How a segment is held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Mode {
    /// By its springs only.
    Free,
    /// On its plate limit (Eq. 3).
    Limit,
    /// Closed, `d = 0`: its plates together.
    Closed,
}

/// One segment's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Coordinates {
    /// Free: `(d, s_x, s_y)`; limited: `(d, angle, unused)`; closed: unused.
    pub(super) values: [f64; 3],
    pub(super) mode: Mode,
}

impl Coordinates {
    pub(super) fn free(length: f64, s: Vector2<f64>) -> Self {
        Coordinates {
            values: [length, s.x, s.y],
            mode: Mode::Free,
        }
    }

    pub(super) fn limited(length: f64, angle: f64) -> Self {
        Coordinates {
            values: [length, angle, 0.0],
            mode: Mode::Limit,
        }
    }

    pub(super) fn closed() -> Self {
        Coordinates {
            values: [0.0; 3],
            mode: Mode::Closed,
        }
    }

    pub(super) fn dim(&self) -> usize {
        match self.mode {
            Mode::Free => 3,
            Mode::Limit => 2,
            Mode::Closed => 0,
        }
    }

    /// The segment's length, mm.
    pub(super) fn length(&self) -> f64 {
        self.values[0]
    }
}

/// Where each segment's coordinates start in the concatenated vector.
pub(super) fn offsets(coordinates: &[Coordinates]) -> Vec<usize> {
    coordinates
        .iter()
        .scan(0, |start, c| {
            let here = *start;
            *start += c.dim();
            Some(here)
        })
        .collect()
}

/// The rows of the lengths of the segments that are not closed.
pub(super) fn length_rows(coordinates: &[Coordinates]) -> Vec<usize> {
    offsets(coordinates)
        .into_iter()
        .zip(coordinates)
        .filter(|(_, c)| c.mode != Mode::Closed)
        .map(|(row, _)| row)
        .collect()
}

/// Spring compression `delta_v = l0 - |l_v| = l0 - d + 2R e_v . s` (Eq. 35) as a jet.
pub(super) fn compression(
    geometry: &SegmentGeometry,
    direction: [f64; 2],
    sx: Jet,
    sy: Jet,
    d: Jet,
) -> Jet {
    (sx.scale(direction[0]) + sy.scale(direction[1])).scale(2.0 * geometry.spring_radius) - d
        + geometry.rest_length
}

/// The largest `|s|` at length `d`: the plate limit (Eq. 3) with the plates, else the folded-flat
/// `|s| = 1`, which is no pose.
pub(super) fn cone_radius(geometry: &SegmentGeometry, workspace: Collisions, length: f64) -> f64 {
    match workspace {
        Collisions::Exact => geometry.max_inclination_sine(length),
        _ => 1.0,
    }
}

/// A segment's frame (Eq. 32-33 and its plate offset) as jets in its coordinates.
pub(super) struct SegmentJets {
    pub(super) frame: FrameJets,
    /// The top plate's orientation `[w, x, y, z] = [c, -s_y, s_x, 0]` (Eq. 11-12).
    pub(super) quaternion: [Jet; 4],
}

/// The potential's derivatives in all coordinates at an equilibrium, as its derivatives use
/// them.
pub(super) struct Evaluation {
    pub(super) gradient: DVector<f64>,
    pub(super) hessian: DMatrix<f64>,
    /// `dP_tip / dz`.
    pub(super) tip_jacobian: Matrix3xX<f64>,
}

/// One ring's sums over its springs at a point (`LoadedProblem::ring_sums`).
struct RingSums {
    /// `sum k W`, N mm.
    energy: f64,
    /// The least `f'` among the springs.
    least_slope: f64,
    /// `sum k f (e_x, e_y, 1)`.
    force: [f64; 3],
    /// The upper triangle of `sum k f' (e_x, e_y, 1)^T (e_x, e_y, 1)`, row by row.
    stiffness: [f64; 6],
}

/// One configuration's problem.
#[derive(Clone, Copy)]
pub struct LoadedProblem<'a> {
    pub(super) arm: &'a ArmGeometry,
    pub(super) stiffness: &'a [f64],
    pub(super) tendon_length: f64,
    pub(super) loads: Loads,
    pub(super) workspace: Collisions,
}

/// The loaded equilibrium.
pub struct LoadedEquilibrium {
    /// Per segment, base to tip.
    pub segments: Vec<SegmentPose>,
    /// The tendon's tension, N (0 when slack).
    pub tendon_force: f64,
    /// The springs' energy, N mm.
    pub energy: f64,
    /// The total potential (springs less the loads' work), N mm.
    pub potential: f64,
    pub(super) coordinates: Vec<Coordinates>,
    pub(super) tendon_taut: bool,
    /// Whether the reduced Hessian is singular (a neutral direction) though not indefinite.
    pub(super) neutral: bool,
    pub(super) evaluation: Evaluation,
}

/// What stops a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Blocking {
    /// The tendon becomes taut.
    Tendon,
    /// Segment `i` meets its plate limit.
    Cone(usize),
    /// Segment `i` closes.
    Close(usize),
    /// Segment `i`, on its limit, reaches `d = 2 R_o` where Eq. 3 lets it fold flat.
    FoldFlat(usize),
}

/// The first `t` in `[0, 1]` where `a t^2 + b t + c` (`c <= 0`: the start is inside) crosses
/// zero upwards (leaves the feasible side), if any.
pub(super) fn first_crossing(a: f64, b: f64, c: f64) -> Option<f64> {
    let c = c.min(0.0);
    // At most two roots, on the stack (this runs in every Newton step).
    let roots: [Option<f64>; 2] = if a.abs() < 1e-300 {
        [(b > 0.0).then(|| -c / b), None]
    } else {
        let discriminant = b * b - 4.0 * a * c;
        if discriminant < 0.0 {
            [None, None]
        } else {
            // The numerically stable pair.
            let q = -0.5 * (b + b.signum() * discriminant.sqrt());
            [Some(q / a), (q != 0.0).then(|| c / q)]
        }
    };
    roots
        .into_iter()
        .flatten()
        // Leaving: rising through zero, or from a double root at 0 (a step out of the apex of
        // a cone, `s = 0` at `d = 0`).
        .filter(|&t| {
            (0.0..=1.0).contains(&t) && (2.0 * a * t + b > 0.0 || (t == 0.0 && b == 0.0 && a > 0.0))
        })
        .fold(None, |best: Option<f64>, t| {
            Some(best.map_or(t, |b| b.min(t)))
        })
}

impl<'a> LoadedProblem<'a> {
    /// The problem of one configuration.
    pub fn new(
        arm: &'a ArmGeometry,
        stiffness: &'a [f64],
        tendon_length: f64,
        loads: Loads,
        workspace: Collisions,
    ) -> Self {
        LoadedProblem {
            arm,
            stiffness,
            tendon_length,
            loads,
            workspace,
        }
    }

    pub(super) fn ring(&self, i: usize) -> &[f64] {
        let m = self.arm.n_springs();
        &self.stiffness[i * m..(i + 1) * m]
    }

    /// `(s_x, s_y, d)` of segment `i` as jets in its coordinates.
    pub(super) fn bending_jets(&self, i: usize, coordinates: &Coordinates) -> (Jet, Jet, Jet) {
        let geometry = &self.arm.segments()[i];
        let [d0, v1, v2] = coordinates.values;
        match coordinates.mode {
            Mode::Free => (
                Jet::variable(v1, 1),
                Jet::variable(v2, 2),
                Jet::variable(d0, 0),
            ),
            Mode::Limit => {
                let d = Jet::variable(d0, 0);
                let angle = Jet::variable(v1, 1);
                let sigma =
                    if self.workspace == Collisions::Exact && d0 < 2.0 * geometry.plate_radius {
                        d.scale(0.5 / geometry.plate_radius)
                    } else {
                        Jet::constant(1.0)
                    };
                (sigma * angle.cos(), sigma * angle.sin(), d)
            }
            Mode::Closed => (Jet::constant(0.0), Jet::constant(0.0), Jet::constant(0.0)),
        }
    }

    /// `s` of segment `i`.
    pub(super) fn bending(&self, i: usize, c: &Coordinates) -> Vector2<f64> {
        match c.mode {
            Mode::Free => Vector2::new(c.values[1], c.values[2]),
            Mode::Limit => {
                let radius = cone_radius(&self.arm.segments()[i], self.workspace, c.length());
                Vector2::new(c.values[1].cos(), c.values[1].sin()) * radius
            }
            Mode::Closed => Vector2::zeros(),
        }
    }

    /// Segment `i`'s spring energy as a jet in its coordinates, from its bending jets, and the
    /// least law slope `f'` among its springs. Each compression (Eq. 35) is linear in
    /// `u = (s_x, s_y, d)`, `delta_v = l0 + w_v . u` with `w_v = (2R e_v, -1)`, so the ring's
    /// derivatives in `u` are two sums over its springs, `sum k f w` and `sum k f' w w^T`,
    /// carried to the coordinates once through `u`'s jets (the chain rule) rather than
    /// spring by spring.
    pub(super) fn spring_energy(&self, i: usize, (sx, sy, d): (Jet, Jet, Jet)) -> (Jet, f64) {
        let geometry = &self.arm.segments()[i];
        let twice = 2.0 * geometry.spring_radius;
        // Eq. 7's law inline (it is `SpringLaw::evaluate`'s value to the bit); others called.
        let sums = match self.arm.law(i) {
            SpringLaw::Linear => self.ring_sums(i, (sx.value, sy.value, d.value), |delta| {
                (delta, 1.0, 0.5 * delta * delta)
            }),
            law => self.ring_sums(i, (sx.value, sy.value, d.value), |delta| {
                law.evaluate(delta)
            }),
        };
        let RingSums {
            energy,
            least_slope,
            force: [fx, fy, f1],
            stiffness: [xx, xy, x1, yy, y1, one],
        } = sums;
        // In u: the gradient (2R fx, 2R fy, -f1) and the Hessian with w's factors.
        let first = [twice * fx, twice * fy, -f1];
        let square = twice * twice;
        let second = Matrix3::new(
            square * xx,
            square * xy,
            -twice * x1,
            square * xy,
            square * yy,
            -twice * y1,
            -twice * x1,
            -twice * y1,
            one,
        );
        let jacobian = Matrix3::from_rows(&[
            sx.gradient.transpose(),
            sy.gradient.transpose(),
            d.gradient.transpose(),
        ]);
        let hessian = jacobian.tr_mul(&(second * jacobian))
            + sx.hessian * first[0]
            + sy.hessian * first[1]
            + d.hessian * first[2];
        let jet = Jet {
            value: energy,
            gradient: jacobian.tr_mul(&Vector3::from(first)),
            // Symmetric to the bit, as the eigen-decompositions and the factor's triangle read it.
            hessian: (hessian + hessian.transpose()) * 0.5,
        };
        (jet, least_slope)
    }

    /// The sums over segment `i`'s springs at `(s_x, s_y, d)` that its energy's derivatives
    /// need, with the law `(f, f', W) = law(delta)`.
    fn ring_sums(
        &self,
        i: usize,
        (sx, sy, d): (f64, f64, f64),
        law: impl Fn(f64) -> (f64, f64, f64),
    ) -> RingSums {
        let geometry = &self.arm.segments()[i];
        let twice = 2.0 * geometry.spring_radius;
        let mut sums = RingSums {
            energy: 0.0,
            least_slope: f64::INFINITY,
            force: [0.0; 3],
            stiffness: [0.0; 6],
        };
        for (&k, &[ex, ey]) in self.ring(i).iter().zip(self.arm.directions(i)) {
            let delta = (sx * ex + sy * ey) * twice - d + geometry.rest_length;
            let (force, slope, work) = law(delta);
            sums.least_slope = sums.least_slope.min(slope);
            sums.energy += k * work;
            let (kf, ks) = (k * force, k * slope);
            sums.force[0] += kf * ex;
            sums.force[1] += kf * ey;
            sums.force[2] += kf;
            let (x_weight, y_weight) = (ks * ex, ks * ey);
            let stiffness = &mut sums.stiffness;
            stiffness[0] += x_weight * ex;
            stiffness[1] += x_weight * ey;
            stiffness[2] += x_weight;
            stiffness[3] += y_weight * ey;
            stiffness[4] += y_weight;
            stiffness[5] += ks;
        }
        sums
    }

    pub(super) fn segment_jets(&self, i: usize, coordinates: &Coordinates) -> SegmentJets {
        let geometry = &self.arm.segments()[i];
        let (sx, sy, d) = self.bending_jets(i, coordinates);
        let frame = FrameJets::new(sx, sy, d, geometry.plate_thickness);
        let c = frame.cosine;
        SegmentJets {
            frame,
            quaternion: [c, -sy, sx, Jet::constant(0.0)],
        }
    }

    /// The basis of the moves that keep a taut tendon's `sum d` (the last open segment's
    /// length eliminated), or the identity.
    pub(super) fn null_space(coordinates: &[Coordinates], taut: bool) -> DMatrix<f64> {
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        let lengths = length_rows(coordinates);
        let Some(&last) = lengths.last().filter(|_| taut) else {
            return DMatrix::identity(total, total);
        };
        let mut basis = DMatrix::zeros(total, total - 1);
        let mut column = 0;
        for row in 0..total {
            if row == last {
                continue;
            }
            basis[(row, column)] = 1.0;
            if lengths.contains(&row) {
                basis[(last, column)] = -1.0;
            }
            column += 1;
        }
        basis
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::{forward, forward_loaded, ArmPose};
    use crate::model::Configuration;
    use crate::model::{LengthModel, Model, SpringLaw};
    use crate::test_support::{loaded_arm, Rng};

    fn exact() -> Model {
        Model::new(LengthModel::Exact, Collisions::Exact).unwrap()
    }

    /// The potential's gradient and Hessian against central differences, free and limited
    /// coordinates, with a tip force and gravity on thick, heavy plates.
    #[test]
    fn derivatives_match_central_differences() {
        let mut rng = Rng(31);
        for trial in 0..40 {
            let n = 1 + trial % 3;
            let law = if trial % 2 == 0 {
                SpringLaw::Linear
            } else {
                SpringLaw::polynomial(&[0.03, 0.002]).unwrap()
            };
            let (arm, stiffness, tendon) = loaded_arm(&mut rng, n, law, true);
            let loads = Loads {
                tip_force: Vector3::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), -2.0),
                gravity: Vector3::new(rng.uniform(-9.0, 9.0), 0.0, -9.81),
            };
            let problem = LoadedProblem::new(&arm, &stiffness, tendon, loads, Collisions::Exact);
            let coordinates: Vec<Coordinates> = (0..n)
                .map(|i| {
                    let d = arm.segments()[i].rest_length * rng.uniform(0.5, 0.9);
                    if rng.uniform(0.0, 1.0) < 0.5 {
                        Coordinates::limited(d, rng.uniform(0.0, 6.0))
                    } else {
                        let r = arm.segments()[i].max_inclination_sine(d) * 0.8;
                        let s = Vector2::new(rng.uniform(-r, r), rng.uniform(-r, r)) * 0.7;
                        Coordinates::free(d, s)
                    }
                })
                .collect();
            let (_, here) = problem.evaluate(&coordinates);
            let total = here.gradient.len();
            let h = 1e-5;
            let shifted = |index: usize, step: f64| {
                let mut unit = DVector::zeros(total);
                unit[index] = 1.0;
                problem.moved(&coordinates, &unit, step)
            };
            let scale = here.hessian.abs().max().max(1.0);
            for index in 0..total {
                let (plus_potential, plus) = problem.evaluate(&shifted(index, h));
                let (minus_potential, minus) = problem.evaluate(&shifted(index, -h));
                let first = (plus_potential - minus_potential) / (2.0 * h);
                assert!(
                    (here.gradient[index] - first).abs() < 1e-6 * scale,
                    "{trial} {index}: {} vs {first}",
                    here.gradient[index]
                );
                let second = (&plus.gradient - &minus.gradient) / (2.0 * h);
                for j in 0..total {
                    assert!(
                        (here.hessian[(j, index)] - second[j]).abs() < 1e-6 * scale,
                        "{trial} H[{j},{index}]: {} vs {}",
                        here.hessian[(j, index)],
                        second[j]
                    );
                }
                let tip =
                    (plus.tip_jacobian.column(index) - minus.tip_jacobian.column(index)).norm();
                assert!(tip.is_finite());
            }
            assert!(
                (here.hessian.clone() - here.hessian.transpose())
                    .abs()
                    .max()
                    < 1e-9 * scale
            );
        }
    }

    /// With no load the solve stays at the unloaded exact equilibrium (linear and nonlinear,
    /// free and on the plate limit, taut and slack).
    #[test]
    fn no_load_is_the_unloaded_equilibrium() {
        let mut rng = Rng(32);
        let (mut limited, mut slack) = (0, 0);
        for trial in 0..60 {
            let n = 1 + trial % 4;
            let law = if trial % 3 == 0 {
                SpringLaw::polynomial(&[0.02, 0.001]).unwrap()
            } else {
                SpringLaw::Linear
            };
            let (arm, stiffness, mut tendon) = loaded_arm(&mut rng, n, law, true);
            if trial % 7 == 0 {
                tendon = arm.rest_length_total() * 1.1;
            } else if trial % 2 == 1 {
                // Short tendons bend the segments onto their plate limits.
                tendon = arm.rest_length_total() * rng.uniform(0.3, 0.5);
            }
            let mut pose = ArmPose::new(&arm);
            if let Err(e) = forward(
                &Configuration::new(&arm, &stiffness, tendon, exact()),
                &mut pose,
            ) {
                panic!("{trial} {:?} {stiffness:?} {tendon}: {e:?}", arm.segments());
            }
            let unloaded = pose.clone();
            if let Err(e) = forward_loaded(
                &Configuration::new(&arm, &stiffness, tendon, exact()),
                Loads::none(),
                &mut pose,
            ) {
                panic!(
                    "{trial} {n} {:?} {} {:?}: {e:?}",
                    unloaded.segments,
                    unloaded.tendon_force,
                    unloaded.lengths()
                );
            }
            limited += unloaded.segments.iter().filter(|s| s.at_limit).count();
            slack += usize::from(unloaded.tendon_force == 0.0);
            assert!(
                (pose.tip().origin - unloaded.tip().origin).norm() < 1e-9,
                "{trial}: {} vs {}",
                pose.tip().origin,
                unloaded.tip().origin
            );
            assert!((pose.tendon_force - unloaded.tendon_force).abs() < 1e-8);
            assert!((pose.energy - unloaded.energy).abs() < 1e-9 * (1.0 + unloaded.energy));
        }
        assert!(
            limited > 10 && slack > 3,
            "{limited} limited, {slack} slack"
        );
    }

    /// The compliance against central differences of the loaded solve in the tip force, with
    /// the tendon's length held; symmetric positive definite.
    #[test]
    fn compliance_matches_central_differences() {
        let mut rng = Rng(33);
        for trial in 0..20 {
            let n = 2 + trial % 2;
            let (arm, stiffness, tendon) = loaded_arm(&mut rng, n, SpringLaw::Linear, true);
            let base = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), -1.0);
            let loads = |force: Vector3<f64>| Loads {
                tip_force: force,
                gravity: Vector3::new(0.0, 0.0, -9.81),
            };
            let mut pose = ArmPose::new(&arm);
            let here = forward_loaded(
                &Configuration::new(&arm, &stiffness, tendon, exact()),
                loads(base),
                &mut pose,
            )
            .unwrap();
            let compliance = here.tip_compliance(TendonHold::Length).unwrap();
            let h = 1e-4;
            for axis in 0..3 {
                let mut at = |sign: f64| {
                    let mut force = base;
                    force[axis] += sign * h;
                    forward_loaded(
                        &Configuration::new(&arm, &stiffness, tendon, exact()),
                        loads(force),
                        &mut pose,
                    )
                    .unwrap();
                    pose.tip().origin
                };
                let column = (at(1.0) - at(-1.0)) / (2.0 * h);
                assert!(
                    (compliance.column(axis) - column).norm() < 1e-6 * compliance.norm(),
                    "{trial} {axis}: {} vs {column}",
                    compliance.column(axis)
                );
            }
            assert!(compliance.cholesky().is_some());
        }
    }
}
