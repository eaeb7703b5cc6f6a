//! The equilibrium under loads (issue 16): a tip force and gravity on the plates, under any
//! stiffening spring law. The pose minimises the total potential
//! `Phi = sum_i sum_v k_v W(delta_v) - F . P_tip - sum_i m_i g . c_i` (N mm; `c_i` the centre
//! of segment `i`'s top plate) over every segment's length and bending at once, under the
//! paper's constraints (no torsion, no shear: Sec. II-A), the plate limit (Eq. 3) and the
//! one-sided tendon `sum d <= l_t`. Loads couple the segments through the frames (Eq. 5), so
//! there is no per-segment reduction as without them.
//!
//! Method: a feasible active-set Newton method with exact first and second derivatives. Each
//! segment is either free, coordinates `(d, s_x, s_y)`, or held by its plate limit,
//! coordinates `(d, angle)` with `s = sigma(d) (cos, sin)`, which satisfies Eq. 3 identically;
//! a taut tendon is the linear equality `sum d = l_t`, handled by eliminating the last length.
//! Steps stop at the first constraint they meet (which becomes active); at a stationary point
//! a constraint whose multiplier has the wrong sign (a plate pushing, a tendon pushing) is
//! released. The Hessian is modified (shifted) only where it is not positive definite, so every
//! step descends; the answer must have a positive definite reduced Hessian (a stable
//! equilibrium), or it is an error. The segment frames and energies are written once in
//! second-order jets (`crate::jet`), and the chain of frames gives the loads' Hessian exactly.

use nalgebra::{Cholesky, DMatrix, DVector, Matrix3, Matrix3xX, Vector2, Vector3};

use crate::error::{Error, Result};
use crate::geometry::{ArmGeometry, SegmentGeometry};
use crate::jet::Jet;
use crate::segment::{SegmentPose, Workspace};

/// Newton iterations before giving up (a few active-set changes, each a handful of steps).
const MAX_ITERATIONS: usize = 300;

/// A step moving no point by more than this fraction of the arm's rest length is the last.
const STEP_TOLERANCE: f64 = 1e-12;

/// Relative size of a multiplier of the wrong sign that releases its constraint.
const MULTIPLIER_TOLERANCE: f64 = 1e-10;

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

impl std::str::FromStr for TendonHold {
    type Err = Error;
    fn from_str(text: &str) -> Result<Self> {
        match text {
            "length" => Ok(TendonHold::Length),
            "force" => Ok(TendonHold::Force),
            other => Err(Error::InvalidOption {
                argument: "hold",
                message: format!("got '{other}', allowed: 'length', 'force'"),
            }),
        }
    }
}

/// One segment's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coordinates {
    /// Free: `(d, s_x, s_y)`; limited: `(d, angle, unused)`.
    values: [f64; 3],
    limit: bool,
}

impl Coordinates {
    fn dim(&self) -> usize {
        if self.limit {
            2
        } else {
            3
        }
    }
}

/// The largest `|s|` at length `d`: the plate limit (Eq. 3) with the plates, else the folded-flat
/// `|s| = 1`, which is no pose.
fn cone_radius(geometry: &SegmentGeometry, workspace: Workspace, length: f64) -> f64 {
    match workspace {
        Workspace::Exact => geometry.max_inclination_sine(length),
        _ => 1.0,
    }
}

/// A segment's frame (Eq. 32-33 and its plate offset) and energy as jets in its coordinates.
struct SegmentJets {
    rotation: [[Jet; 3]; 3],
    translation: [Jet; 3],
    /// The top plate's orientation `[w, x, y, z] = [c, -s_y, s_x, 0]` (Eq. 11-12).
    quaternion: [Jet; 4],
    energy: Jet,
    /// The least law slope `f'` among its springs.
    least_slope: f64,
}

/// A configuration's potential with its derivatives in all coordinates.
struct Evaluation {
    potential: f64,
    energy: f64,
    gradient: DVector<f64>,
    hessian: DMatrix<f64>,
    /// `dP_tip / dz`.
    tip_jacobian: Matrix3xX<f64>,
    least_slope: f64,
}

/// One configuration's problem.
pub struct LoadedProblem<'a> {
    arm: &'a ArmGeometry,
    stiffness: &'a [f64],
    tendon_length: f64,
    loads: Loads,
    workspace: Workspace,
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
    coordinates: Vec<Coordinates>,
    tendon_taut: bool,
    evaluation: Evaluation,
}

/// What stops a step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Blocking {
    Tendon,
    Cone(usize),
}

/// The first `t` in `[0, 1]` where `a t^2 + b t + c` (`c <= 0`: the start is inside) crosses
/// zero upwards (leaves the feasible side), if any.
fn first_crossing(a: f64, b: f64, c: f64) -> Option<f64> {
    let c = c.min(0.0);
    let roots: Vec<f64> = if a.abs() < 1e-300 {
        if b > 0.0 {
            vec![-c / b]
        } else {
            vec![]
        }
    } else {
        let discriminant = b * b - 4.0 * a * c;
        if discriminant < 0.0 {
            vec![]
        } else {
            // The numerically stable pair.
            let q = -0.5 * (b + b.signum() * discriminant.sqrt());
            let mut roots = vec![q / a];
            if q != 0.0 {
                roots.push(c / q);
            }
            roots
        }
    };
    roots
        .into_iter()
        .filter(|&t| (0.0..=1.0).contains(&t) && 2.0 * a * t + b > 0.0)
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
        workspace: Workspace,
    ) -> Self {
        LoadedProblem {
            arm,
            stiffness,
            tendon_length,
            loads,
            workspace,
        }
    }

    fn ring(&self, i: usize) -> &[f64] {
        let m = self.arm.n_springs();
        &self.stiffness[i * m..(i + 1) * m]
    }

    /// `(s_x, s_y, d)` of segment `i` as jets in its coordinates.
    fn bending_jets(&self, i: usize, coordinates: &Coordinates) -> (Jet, Jet, Jet) {
        let geometry = &self.arm.segments()[i];
        let [d0, v1, v2] = coordinates.values;
        let d = Jet::variable(d0, 0);
        let (sx, sy) = if coordinates.limit {
            let angle = Jet::variable(v1, 1);
            let sigma = if self.workspace == Workspace::Exact && d0 < 2.0 * geometry.plate_radius {
                d.scale(0.5 / geometry.plate_radius)
            } else {
                Jet::constant(1.0)
            };
            (sigma * angle.cos(), sigma * angle.sin())
        } else {
            (Jet::variable(v1, 1), Jet::variable(v2, 2))
        };
        (sx, sy, d)
    }

    fn segment_jets(&self, i: usize, coordinates: &Coordinates) -> SegmentJets {
        let geometry = &self.arm.segments()[i];
        let (sx, sy, d) = self.bending_jets(i, coordinates);
        let one = Jet::constant(1.0);
        let c = (one - sx * sx - sy * sy).sqrt();
        let (xx, yy, xy) = (sx * sx, sy * sy, sx * sy);
        let rotation = [
            [one - xx.scale(2.0), -xy.scale(2.0), (sx * c).scale(2.0)],
            [-xy.scale(2.0), one - yy.scale(2.0), (sy * c).scale(2.0)],
            [
                -(sx * c).scale(2.0),
                -(sy * c).scale(2.0),
                one - (xx + yy).scale(2.0),
            ],
        ];
        // The chord d (s, c) (Eq. 11) then the plate's thickness along its normal.
        let h = geometry.plate_thickness;
        let translation = [
            d * sx + rotation[0][2].scale(h),
            d * sy + rotation[1][2].scale(h),
            d * c + rotation[2][2].scale(h),
        ];
        let law = self.arm.law(i);
        let mut energy = Jet::constant(0.0);
        let mut least_slope = f64::INFINITY;
        for (&k, &[ex, ey]) in self.ring(i).iter().zip(self.arm.directions(i)) {
            // delta_v = l0 - |l_v| = l0 - d + 2R e_v . s (Eq. 35).
            let delta = (sx.scale(ex) + sy.scale(ey)).scale(2.0 * geometry.spring_radius) - d
                + geometry.rest_length;
            let (force, slope, work) = law.evaluate(delta.value);
            least_slope = least_slope.min(slope);
            energy = energy + delta.compose(work, force, slope).scale(k);
        }
        SegmentJets {
            rotation,
            translation,
            quaternion: [c, -sy, sx, Jet::constant(0.0)],
            energy,
            least_slope,
        }
    }

    /// The potential, its gradient and Hessian in the coordinates, and the tip's Jacobian.
    fn evaluate(&self, coordinates: &[Coordinates]) -> Evaluation {
        let n = coordinates.len();
        let offsets: Vec<usize> = coordinates
            .iter()
            .scan(0, |start, c| {
                let here = *start;
                *start += c.dim();
                Some(here)
            })
            .collect();
        let total = offsets[n - 1] + coordinates[n - 1].dim();
        let jets: Vec<SegmentJets> = (0..n)
            .map(|i| self.segment_jets(i, &coordinates[i]))
            .collect();
        let value = |m: &[[Jet; 3]; 3]| Matrix3::from_fn(|r, c| m[r][c].value);
        // Frames: rotation[f], origin[f], f = 0 the base, f = i + 1 after segment i (Eq. 5).
        let mut rotations = vec![Matrix3::identity(); n + 1];
        let mut origins = vec![Vector3::zeros(); n + 1];
        for i in 0..n {
            let t = Vector3::from_fn(|r, _| jets[i].translation[r].value);
            origins[i + 1] = origins[i] + rotations[i] * t;
            rotations[i + 1] = rotations[i] * value(&jets[i].rotation);
        }
        let mut gradient = DVector::zeros(total);
        let mut hessian = DMatrix::zeros(total, total);
        let mut tip_jacobian = Matrix3xX::zeros(total);
        let mut energy = 0.0;
        for (i, jet) in jets.iter().enumerate() {
            let (o, k) = (offsets[i], coordinates[i].dim());
            energy += jet.energy.value;
            for a in 0..k {
                gradient[o + a] += jet.energy.gradient[a];
                for b in 0..k {
                    hessian[(o + a, o + b)] += jet.energy.hessian[(a, b)];
                }
            }
        }
        // The loaded points: each plate's centre (its mass) and the end effector.
        let gravity = self.loads.gravity;
        let mut points: Vec<(usize, Vector3<f64>, Vector3<f64>, bool)> = (0..n)
            .filter(|&i| self.arm.plate_mass(i) > 0.0 && gravity != Vector3::zeros())
            .map(|i| {
                let offset = Vector3::z() * (-0.5 * self.arm.segments()[i].plate_thickness);
                (i + 1, offset, gravity * self.arm.plate_mass(i), false)
            })
            .collect();
        points.push((n, Vector3::zeros(), self.loads.tip_force, true));
        let mut work = 0.0;
        // D[k][b] = sum over the points beyond segment k of dP/dz_kb x F (the cross terms).
        let mut moments = vec![[Vector3::zeros(); 3]; n];
        for &(frame, offset, force, is_tip) in &points {
            let point = origins[frame] + rotations[frame] * offset;
            work += force.dot(&point);
            for seg in 0..frame {
                let jet = &jets[seg];
                let local = rotations[seg + 1].transpose() * (point - origins[seg + 1]);
                let parent = &rotations[seg];
                let (o, k) = (offsets[seg], coordinates[seg].dim());
                for a in 0..k {
                    let first = Vector3::from_fn(|r, _| {
                        jet.translation[r].gradient[a]
                            + (0..3)
                                .map(|c| jet.rotation[r][c].gradient[a] * local[c])
                                .sum::<f64>()
                    });
                    let velocity = parent * first;
                    gradient[o + a] -= force.dot(&velocity);
                    moments[seg][a] += velocity.cross(&force);
                    if is_tip {
                        tip_jacobian.set_column(o + a, &velocity);
                    }
                    for b in 0..k {
                        let second = Vector3::from_fn(|r, _| {
                            jet.translation[r].hessian[(a, b)]
                                + (0..3)
                                    .map(|c| jet.rotation[r][c].hessian[(a, b)] * local[c])
                                    .sum::<f64>()
                        });
                        hessian[(o + a, o + b)] -= force.dot(&(parent * second));
                    }
                }
            }
        }
        // d2P / dz_ja dz_kb = omega_ja x dP/dz_kb for j < k, omega_ja the axial vector of
        // G_j-1 (dR_j/dz_ja R_j^T) G_j-1^T: the frame's angular velocity in that coordinate.
        for j in 0..n {
            let jet = &jets[j];
            let r = value(&jet.rotation);
            for a in 0..coordinates[j].dim() {
                let d_r = Matrix3::from_fn(|row, col| jet.rotation[row][col].gradient[a]);
                let spin = d_r * r.transpose();
                let omega = rotations[j] * Vector3::new(spin[(2, 1)], spin[(0, 2)], spin[(1, 0)]);
                for k in j + 1..n {
                    for b in 0..coordinates[k].dim() {
                        let entry = -omega.dot(&moments[k][b]);
                        hessian[(offsets[j] + a, offsets[k] + b)] += entry;
                        hessian[(offsets[k] + b, offsets[j] + a)] += entry;
                    }
                }
            }
        }
        Evaluation {
            potential: energy - work,
            energy,
            gradient,
            hessian,
            tip_jacobian,
            least_slope: jets
                .iter()
                .map(|j| j.least_slope)
                .fold(f64::INFINITY, f64::min),
        }
    }

    /// The basis of the moves that keep a taut tendon's `sum d` (the last length eliminated),
    /// or the identity.
    fn null_space(coordinates: &[Coordinates], taut: bool) -> DMatrix<f64> {
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        if !taut {
            return DMatrix::identity(total, total);
        }
        let last = total - coordinates[coordinates.len() - 1].dim();
        let mut basis = DMatrix::zeros(total, total - 1);
        let mut column = 0;
        let mut start = 0;
        let mut length_rows = vec![];
        for c in coordinates {
            length_rows.push(start);
            start += c.dim();
        }
        for row in 0..total {
            if row == last {
                continue;
            }
            basis[(row, column)] = 1.0;
            if length_rows.contains(&row) {
                basis[(last, column)] = -1.0;
            }
            column += 1;
        }
        basis
    }

    /// Solve from the unloaded equilibrium `start` (its segments and whether its tendon is
    /// taut).
    pub fn solve(&self, start: &[SegmentPose], taut: bool) -> Result<LoadedEquilibrium> {
        let n = self.arm.n_segments();
        let mut coordinates: Vec<Coordinates> = start
            .iter()
            .map(|segment| {
                if segment.at_limit {
                    Coordinates {
                        values: [segment.length, segment.s.y.atan2(segment.s.x), 0.0],
                        limit: true,
                    }
                } else {
                    Coordinates {
                        values: [segment.length, segment.s.x, segment.s.y],
                        limit: false,
                    }
                }
            })
            .collect();
        let mut taut = taut;
        if taut {
            // Exactly on the tendon: the last length takes the rounding.
            let others: f64 = coordinates[..n - 1].iter().map(|c| c.values[0]).sum();
            coordinates[n - 1].values[0] = self.tendon_length - others;
        }
        let scale_length = self.arm.rest_length_total();
        let scale_force = (0..n)
            .map(|i| {
                self.ring(i).iter().sum::<f64>() * self.arm.segments()[i].rest_length
                    + self.arm.plate_mass(i) * self.loads.gravity.norm()
            })
            .sum::<f64>()
            + self.loads.tip_force.norm();
        let mut releases = 0;
        for _ in 0..MAX_ITERATIONS {
            self.check_open(&coordinates)?;
            let here = self.evaluate(&coordinates);
            if !(here.potential.is_finite() && here.hessian.iter().all(|v| v.is_finite())) {
                return Err(Error::Solver(
                    "the loaded equilibrium left the poses of the model (a non-finite value \
                     appeared): the loads may fold a segment flat"
                        .into(),
                ));
            }
            let basis = Self::null_space(&coordinates, taut);
            let reduced_gradient = basis.transpose() * &here.gradient;
            let reduced_hessian = basis.transpose() * &here.hessian * &basis;
            let (direction, shifted) = descent_direction(&reduced_hessian, &reduced_gradient)?;
            let step = &basis * direction;
            let movement = self.movement(&coordinates, &step);
            let last = !shifted && movement <= STEP_TOLERANCE * scale_length;
            let (limit, blocking) = self.max_step(&coordinates, &step, taut);
            let mut t = limit.min(1.0);
            let slope = here.gradient.dot(&step);
            // Near the minimum the potential changes below its rounding: there Newton's full
            // step is taken on trust (quadratic convergence), elsewhere it must descend.
            let near = !shifted && movement <= 1e-7 * scale_length;
            loop {
                let next = self.moved(&coordinates, &step, t);
                if near || t == 0.0 || {
                    let there = self.evaluate(&next).potential;
                    there <= here.potential + 1e-4 * t * slope
                } {
                    coordinates = next;
                    break;
                }
                t *= 0.5;
                if t < 1e-12 {
                    // No descent along a descent direction: rounding; stop moving.
                    t = 0.0;
                }
            }
            if let (Some(blocking), true) = (blocking, t >= limit && limit <= 1.0) {
                self.activate(&mut coordinates, blocking, &mut taut)?;
                continue;
            }
            if last {
                if releases < 4 * n + 4 {
                    if let Some(release) =
                        self.release(&coordinates, taut, scale_force, &here.gradient)
                    {
                        releases += 1;
                        match release {
                            Blocking::Tendon => taut = false,
                            Blocking::Cone(i) => {
                                let c = coordinates[i];
                                let s = self.bending(i, &c);
                                coordinates[i] = Coordinates {
                                    values: [c.values[0], s.x, s.y],
                                    limit: false,
                                };
                            }
                        }
                        continue;
                    }
                }
                return self.finish(coordinates, taut);
            }
        }
        self.check_open(&coordinates)?;
        Err(Error::Solver(format!(
            "the loaded equilibrium did not converge in {MAX_ITERATIONS} Newton steps"
        )))
    }

    /// A segment the loads press shut (its length on the way to 0, where the plates would
    /// meet and the model has no pose) is an error, not a pose.
    fn check_open(&self, coordinates: &[Coordinates]) -> Result<()> {
        for (i, c) in coordinates.iter().enumerate() {
            if c.values[0] <= 1e-9 * self.arm.segments()[i].rest_length {
                return Err(Error::Solver(format!(
                    "the loads press segment {} shut (its length reaches 0, where its plates \
                     meet): no equilibrium of the model carries them; reduce the load or \
                     stiffen the springs",
                    i + 1
                )));
            }
        }
        Ok(())
    }

    /// `s` of segment `i`.
    fn bending(&self, i: usize, c: &Coordinates) -> Vector2<f64> {
        if c.limit {
            let radius = cone_radius(&self.arm.segments()[i], self.workspace, c.values[0]);
            Vector2::new(c.values[1].cos(), c.values[1].sin()) * radius
        } else {
            Vector2::new(c.values[1], c.values[2])
        }
    }

    /// The largest distance (mm) a step moves a segment's length or bending.
    fn movement(&self, coordinates: &[Coordinates], step: &DVector<f64>) -> f64 {
        let mut start = 0;
        let mut largest: f64 = 0.0;
        for c in coordinates {
            let d = c.values[0].abs();
            largest = largest.max(step[start].abs());
            for a in 1..c.dim() {
                largest = largest.max(step[start + a].abs() * d);
            }
            start += c.dim();
        }
        largest
    }

    fn moved(&self, coordinates: &[Coordinates], step: &DVector<f64>, t: f64) -> Vec<Coordinates> {
        let mut start = 0;
        coordinates
            .iter()
            .map(|c| {
                let mut next = *c;
                for a in 0..c.dim() {
                    next.values[a] += t * step[start + a];
                }
                start += c.dim();
                next
            })
            .collect()
    }

    /// The largest fraction of `step` that stays feasible (lengths kept above half their value
    /// as a guard), and the constraint met there.
    fn max_step(
        &self,
        coordinates: &[Coordinates],
        step: &DVector<f64>,
        taut: bool,
    ) -> (f64, Option<Blocking>) {
        let mut limit = f64::INFINITY;
        let mut blocking = None;
        let mut start = 0;
        let mut lengths = 0.0;
        let mut growth = 0.0;
        // A guard, not a constraint: a segment closing is an error found by the iteration.
        let mut guard = f64::INFINITY;
        for (i, c) in coordinates.iter().enumerate() {
            let (d, dd) = (c.values[0], step[start]);
            lengths += d;
            growth += dd;
            if dd < 0.0 {
                guard = guard.min(0.5 * d / -dd);
            }
            if !c.limit {
                let geometry = &self.arm.segments()[i];
                let (s, ds) = (
                    Vector2::new(c.values[1], c.values[2]),
                    Vector2::new(step[start + 1], step[start + 2]),
                );
                // |s + t ds|^2 <= 1 and, with the plates, <= ((d + t dd) / (2 R_o))^2.
                let mut crossing =
                    first_crossing(ds.norm_squared(), 2.0 * s.dot(&ds), s.norm_squared() - 1.0);
                if self.workspace == Workspace::Exact {
                    let w = 0.5 / geometry.plate_radius;
                    let plate = first_crossing(
                        ds.norm_squared() - (dd * w).powi(2),
                        2.0 * (s.dot(&ds) - d * dd * w * w),
                        s.norm_squared() - (d * w).powi(2),
                    );
                    crossing = match (crossing, plate) {
                        (Some(a), Some(b)) => Some(a.min(b)),
                        (a, b) => a.or(b),
                    };
                }
                if let Some(t) = crossing {
                    if t < limit {
                        limit = t;
                        blocking = Some(Blocking::Cone(i));
                    }
                }
            }
            start += c.dim();
        }
        if !taut && growth > 0.0 {
            let t = ((self.tendon_length - lengths) / growth).max(0.0);
            if t < limit && t <= 1.0 {
                limit = t;
                blocking = Some(Blocking::Tendon);
            }
        }
        if guard < limit {
            (guard, None)
        } else {
            (limit, blocking)
        }
    }

    fn activate(
        &self,
        coordinates: &mut [Coordinates],
        blocking: Blocking,
        taut: &mut bool,
    ) -> Result<()> {
        match blocking {
            Blocking::Tendon => {
                *taut = true;
                let n = coordinates.len();
                let others: f64 = coordinates[..n - 1].iter().map(|c| c.values[0]).sum();
                coordinates[n - 1].values[0] = self.tendon_length - others;
            }
            Blocking::Cone(i) => {
                let c = coordinates[i];
                let geometry = &self.arm.segments()[i];
                let (d, s) = (c.values[0], Vector2::new(c.values[1], c.values[2]));
                if cone_radius(geometry, self.workspace, d) >= 1.0 {
                    // |s| = 1: the segment folds flat, no pose (Eq. 3 is undefined there).
                    return Err(match self.workspace {
                        Workspace::Exact => Error::NotDifferentiable {
                            segment: i + 1,
                            reason: "the loads fold it flat (sin(inclination) = 1, beyond \
                                     Eq. 3's range d <= 2 R_o)"
                                .into(),
                        },
                        _ => Error::NoPose {
                            segment: i + 1,
                            inclination_sine: s.norm(),
                        },
                    });
                }
                coordinates[i] = Coordinates {
                    values: [d, s.y.atan2(s.x), 0.0],
                    limit: true,
                };
            }
        }
        Ok(())
    }

    /// At a stationary point of the current active set: the constraint to release, if a
    /// multiplier has the wrong sign (the most wrong, relative to its scale).
    fn release(
        &self,
        coordinates: &[Coordinates],
        taut: bool,
        scale_force: f64,
        gradient: &DVector<f64>,
    ) -> Option<Blocking> {
        let mut worst: Option<(f64, Blocking)> = None;
        let mut consider = |violation: f64, blocking: Blocking| {
            if violation > MULTIPLIER_TOLERANCE && worst.is_none_or(|(w, _)| violation > w) {
                worst = Some((violation, blocking));
            }
        };
        if taut {
            // grad Phi + T a = 0 along the lengths: T = -mean dPhi/dd; T < 0 pushes.
            let mut start = 0;
            let mut sum = 0.0;
            for c in coordinates {
                sum += gradient[start];
                start += c.dim();
            }
            let tension = -sum / coordinates.len() as f64;
            consider(-tension / scale_force, Blocking::Tendon);
        }
        for (i, c) in coordinates.iter().enumerate() {
            if !c.limit {
                continue;
            }
            // The radial derivative at fixed length with the segment freed: positive means
            // the plates pull it outwards (an adhesive contact), so it leaves the limit.
            let s = self.bending(i, c);
            let mut freed = coordinates.to_vec();
            freed[i] = Coordinates {
                values: [c.values[0], s.x, s.y],
                limit: false,
            };
            let at = self.evaluate(&freed);
            let start: usize = freed[..i].iter().map(|c| c.dim()).sum();
            let radial =
                Vector2::new(at.gradient[start + 1], at.gradient[start + 2]).dot(&s.normalize());
            let scale = 2.0 * self.arm.segments()[i].spring_radius * scale_force;
            consider(radial / scale, Blocking::Cone(i));
        }
        worst.map(|(_, blocking)| blocking)
    }

    fn finish(&self, coordinates: Vec<Coordinates>, taut: bool) -> Result<LoadedEquilibrium> {
        let here = self.evaluate(&coordinates);
        let basis = Self::null_space(&coordinates, taut);
        let reduced = basis.transpose() * &here.hessian * &basis;
        if Cholesky::new(reduced).is_none() {
            return Err(Error::Solver(
                "the loads leave no stable equilibrium near the unloaded pose (the potential's \
                 Hessian is not positive definite there): the arm buckles under them"
                    .into(),
            ));
        }
        if here.least_slope <= 0.0 {
            return Err(Error::InvalidOption {
                argument: "spring_law",
                message: format!(
                    "under these loads a spring reaches a compression where its law softens \
                     (f' = {} <= 0); the equilibrium is not unique there",
                    crate::error::show(here.least_slope)
                ),
            });
        }
        self.check_open(&coordinates)?;
        let mut segments = Vec::with_capacity(coordinates.len());
        for (i, c) in coordinates.iter().enumerate() {
            let d = c.values[0];
            segments.push(SegmentPose {
                length: d,
                s: self.bending(i, c),
                at_limit: c.limit && self.workspace == Workspace::Exact,
            });
        }
        let tendon_force = if taut {
            let mut start = 0;
            let mut sum = 0.0;
            for c in &coordinates {
                sum += here.gradient[start];
                start += c.dim();
            }
            (-sum / coordinates.len() as f64).max(0.0)
        } else {
            0.0
        };
        Ok(LoadedEquilibrium {
            segments,
            tendon_force,
            energy: here.energy,
            potential: here.potential,
            coordinates,
            tendon_taut: taut,
            evaluation: here,
        })
    }
}

/// The equilibrium's derivatives (implicit differentiation of its stationarity with the
/// active set kept): row-major blocks as `crate::gradients::JacobianOut` lays them out.
pub struct LoadedDerivatives {
    /// `dP/dk`, `3 x n_stiffness`, mm per N/mm.
    pub position_by_stiffness: Vec<f64>,
    /// `dP/dl_t`, dimensionless.
    pub position_by_tendon: Vector3<f64>,
    /// `dq/dk`, `4 x n_stiffness`, per N/mm.
    pub quaternion_by_stiffness: Vec<f64>,
    /// `dq/dl_t`, per mm.
    pub quaternion_by_tendon: [f64; 4],
    /// `dF/dk` of the tendon force, N per N/mm.
    pub force_by_stiffness: Vec<f64>,
    /// `dF/dl_t`, N/mm.
    pub force_by_tendon: f64,
}

impl LoadedProblem<'_> {
    /// `dq_tip/dz` (4 x coordinates): the product of the segments' quaternions (Eq. 5),
    /// differentiated factor by factor.
    fn quaternion_jacobian(&self, coordinates: &[Coordinates]) -> nalgebra::Matrix4xX<f64> {
        use nalgebra::Quaternion;
        let n = coordinates.len();
        let jets: Vec<SegmentJets> = (0..n)
            .map(|i| self.segment_jets(i, &coordinates[i]))
            .collect();
        let value = |q: &[Jet; 4]| Quaternion::new(q[0].value, q[1].value, q[2].value, q[3].value);
        let mut prefix = vec![Quaternion::identity(); n + 1];
        for i in 0..n {
            prefix[i + 1] = prefix[i] * value(&jets[i].quaternion);
        }
        let mut suffix = vec![Quaternion::identity(); n + 1];
        for i in (0..n).rev() {
            suffix[i] = value(&jets[i].quaternion) * suffix[i + 1];
        }
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        let mut jacobian = nalgebra::Matrix4xX::zeros(total);
        let mut start = 0;
        for (i, jet) in jets.iter().enumerate() {
            for a in 0..coordinates[i].dim() {
                let q = &jet.quaternion;
                let derivative = Quaternion::new(
                    q[0].gradient[a],
                    q[1].gradient[a],
                    q[2].gradient[a],
                    q[3].gradient[a],
                );
                let d = prefix[i] * derivative * suffix[i + 1];
                jacobian.set_column(start + a, &nalgebra::Vector4::new(d.w, d.i, d.j, d.k));
            }
            start += coordinates[i].dim();
        }
        jacobian
    }

    /// The derivatives of the tip pose and the tendon force at `equilibrium` (this problem's
    /// solution) in every stiffness and the tendon length: `dz = -Z (Z^T H Z)^-1 Z^T dg`
    /// with `dg` the stationarity's partial derivative (`f(delta_v) ddelta_v/dz` for `k_v`;
    /// a taut tendon's length moves the eliminated length).
    pub fn derivatives(&self, equilibrium: &LoadedEquilibrium) -> LoadedDerivatives {
        let coordinates = &equilibrium.coordinates;
        let here = &equilibrium.evaluation;
        let taut = equilibrium.tendon_taut;
        let basis = Self::null_space(coordinates, taut);
        let reduced = basis.transpose() * &here.hessian * &basis;
        let factor = Cholesky::new(reduced).expect("a stable equilibrium");
        let total = here.gradient.len();
        let m = self.arm.n_springs();
        let n_stiffness = self.arm.n_stiffness();
        // Columns: every stiffness, then the tendon length.
        let mut partial = DMatrix::zeros(total, n_stiffness + 1);
        let mut start = 0;
        for (i, c) in coordinates.iter().enumerate() {
            let geometry = &self.arm.segments()[i];
            let (sx, sy, d) = self.bending_jets(i, c);
            for (v, &[ex, ey]) in self.arm.directions(i).iter().enumerate() {
                let delta = (sx.scale(ex) + sy.scale(ey)).scale(2.0 * geometry.spring_radius) - d
                    + geometry.rest_length;
                let force = self.arm.law(i).evaluate(delta.value).0;
                for a in 0..c.dim() {
                    partial[(start + a, i * m + v)] = force * delta.gradient[a];
                }
            }
            start += c.dim();
        }
        let mut step = -&basis * factor.solve(&(basis.transpose() * &partial));
        let lengths: Vec<usize> = coordinates
            .iter()
            .scan(0, |start, c| {
                let here = *start;
                *start += c.dim();
                Some(here)
            })
            .collect();
        if taut {
            // z = z_p + Z w with the last length taking l_t: dz/dl_t = e_last - Z (..) Z^T H e_last.
            let last = *lengths.last().expect("an arm has a segment");
            let mut particular = DVector::zeros(total);
            particular[last] = 1.0;
            let correction =
                &basis * factor.solve(&(basis.transpose() * (&here.hessian * &particular)));
            step.set_column(n_stiffness, &(particular - correction));
        }
        let position = &here.tip_jacobian * &step;
        let orientation = self.quaternion_jacobian(coordinates) * &step;
        // T = -mean over lengths of dPhi/dd: differentiate the stationarity's length rows.
        let mut force = vec![0.0; n_stiffness + 1];
        if taut {
            let change = &here.hessian * &step + &partial;
            for (column, slot) in force.iter_mut().enumerate() {
                *slot = -lengths
                    .iter()
                    .map(|&row| change[(row, column)])
                    .sum::<f64>()
                    / lengths.len() as f64;
            }
        }
        let row_major = |matrix: &DMatrix<f64>, rows: usize| -> Vec<f64> {
            (0..rows)
                .flat_map(|r| (0..n_stiffness).map(move |k| (r, k)))
                .map(|(r, k)| matrix[(r, k)])
                .collect()
        };
        let position = DMatrix::from_fn(3, n_stiffness + 1, |r, k| position[(r, k)]);
        let orientation = DMatrix::from_fn(4, n_stiffness + 1, |r, k| orientation[(r, k)]);
        LoadedDerivatives {
            position_by_stiffness: row_major(&position, 3),
            position_by_tendon: Vector3::from_fn(|r, _| position[(r, n_stiffness)]),
            quaternion_by_stiffness: row_major(&orientation, 4),
            quaternion_by_tendon: [0, 1, 2, 3].map(|r| orientation[(r, n_stiffness)]),
            force_by_stiffness: force[..n_stiffness].to_vec(),
            force_by_tendon: force[n_stiffness],
        }
    }
}

/// Newton's direction `-(H + tau I)^-1 g`, with the smallest shift `tau >= 0` (from 0, then
/// growing tenfold) that makes the matrix positive definite; whether it was shifted.
fn descent_direction(
    hessian: &DMatrix<f64>,
    gradient: &DVector<f64>,
) -> Result<(DVector<f64>, bool)> {
    let size = hessian.nrows();
    let diagonal = (0..size)
        .map(|i| hessian[(i, i)].abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut shift = 0.0;
    for _ in 0..40 {
        let shifted = hessian + DMatrix::<f64>::identity(size, size) * shift;
        if let Some(factor) = Cholesky::new(shifted) {
            return Ok((-factor.solve(gradient), shift > 0.0));
        }
        shift = if shift == 0.0 {
            1e-8 * diagonal
        } else {
            shift * 10.0
        };
    }
    Err(Error::Solver(
        "the loaded equilibrium's Newton system is not finite".into(),
    ))
}

impl LoadedEquilibrium {
    /// `dP_tip / dF` (mm/N, 3x3, symmetric positive semi-definite): the tip's compliance to a
    /// small extra tip force at this equilibrium, by the implicit function theorem on the
    /// stationarity conditions with the active constraints kept (a limited segment stays on
    /// its limit). With `TendonHold::Length` a taut tendon keeps its length.
    pub fn tip_compliance(&self, hold: TendonHold) -> Matrix3<f64> {
        let basis = LoadedProblem::null_space(
            &self.coordinates,
            self.tendon_taut && hold == TendonHold::Length,
        );
        let reduced = basis.transpose() * &self.evaluation.hessian * &basis;
        let jacobian = &self.evaluation.tip_jacobian * &basis;
        // Positive definite: checked when the equilibrium was accepted.
        let factor = Cholesky::new(reduced).expect("a stable equilibrium");
        let solved = factor.solve(&jacobian.transpose());
        let compliance = &jacobian * solved;
        let c = Matrix3::from_fn(|r, k| compliance[(r, k)]);
        (c + c.transpose()) * 0.5
    }

    /// `K_tip = C^-1` (N/mm, 3x3, symmetric positive definite): the stiffness the end effector
    /// presents to a small extra tip force. An error where `C` is singular: the tip is then
    /// rigid along a direction (a taut one-segment arm with its tendon length held is rigid
    /// along its axis; segments held by their plate limits take motions away).
    pub fn tip_stiffness(&self, hold: TendonHold) -> Result<Matrix3<f64>> {
        let compliance = self.tip_compliance(hold);
        let eigen = compliance.symmetric_eigenvalues();
        let (least, most) = (eigen.min(), eigen.max());
        if least.is_nan() || least <= 1e-10 * most {
            return Err(Error::NotDifferentiable {
                segment: self.segments.len(),
                reason: format!(
                    "carries the end effector, which is rigid along a direction here (its \
                     compliance's eigenvalues span \
                     {} to {} mm/N): it has fewer than three free motions with {}; \
                     tip_compliance is defined",
                    crate::error::show(least),
                    crate::error::show(most),
                    match hold {
                        TendonHold::Length => "the tendon's length held (try hold='force')",
                        TendonHold::Force => "its segments on their plate limits",
                    }
                ),
            });
        }
        let stiffness = compliance
            .cholesky()
            .map(|c| c.inverse())
            .ok_or_else(|| Error::Solver("the tip compliance is not invertible".into()))?;
        Ok((stiffness + stiffness.transpose()) * 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ForwardOptions;
    use crate::law::SpringLaw;
    use crate::lengths::LengthModel;
    use crate::test_support::Rng;

    fn random_arm(rng: &mut Rng, n: usize, law: SpringLaw) -> (ArmGeometry, Vec<f64>, f64) {
        let rest: Vec<f64> = (0..n).map(|_| rng.uniform(20.0, 35.0)).collect();
        let radius: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 25.0)).collect();
        let plates: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 2.5)).collect();
        let thickness: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 4.0)).collect();
        let masses: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 0.1)).collect();
        let arm = ArmGeometry::new(6, &rest, &radius, &plates)
            .unwrap()
            .with_plate_thickness(&thickness)
            .unwrap()
            .with_plate_masses(&masses)
            .unwrap()
            .with_spring_laws(&[law])
            .unwrap();
        let stiffness: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.3, 3.0)).collect();
        let tendon = arm.rest_length_total() * rng.uniform(0.5, 0.95);
        (arm, stiffness, tendon)
    }

    fn exact() -> ForwardOptions {
        ForwardOptions::new(LengthModel::Exact, Workspace::Exact).unwrap()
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
            let (arm, stiffness, tendon) = random_arm(&mut rng, n, law);
            let loads = Loads {
                tip_force: Vector3::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), -2.0),
                gravity: Vector3::new(rng.uniform(-9.0, 9.0), 0.0, -9.81),
            };
            let problem = LoadedProblem::new(&arm, &stiffness, tendon, loads, Workspace::Exact);
            let coordinates: Vec<Coordinates> = (0..n)
                .map(|i| {
                    let d = arm.segments()[i].rest_length * rng.uniform(0.5, 0.9);
                    if rng.uniform(0.0, 1.0) < 0.5 {
                        Coordinates {
                            values: [d, rng.uniform(0.0, 6.0), 0.0],
                            limit: true,
                        }
                    } else {
                        let r = arm.segments()[i].max_inclination_sine(d) * 0.8;
                        Coordinates {
                            values: [d, rng.uniform(-r, r) * 0.7, rng.uniform(-r, r) * 0.7],
                            limit: false,
                        }
                    }
                })
                .collect();
            let here = problem.evaluate(&coordinates);
            let total = here.gradient.len();
            let h = 1e-5;
            let shifted = |index: usize, step: f64| {
                let mut unit = DVector::zeros(total);
                unit[index] = 1.0;
                problem.moved(&coordinates, &unit, step)
            };
            let scale = here.hessian.abs().max().max(1.0);
            for index in 0..total {
                let plus = problem.evaluate(&shifted(index, h));
                let minus = problem.evaluate(&shifted(index, -h));
                let first = (plus.potential - minus.potential) / (2.0 * h);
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
            let (arm, stiffness, mut tendon) = random_arm(&mut rng, n, law);
            if trial % 7 == 0 {
                tendon = arm.rest_length_total() * 1.1;
            } else if trial % 2 == 1 {
                // Short tendons bend the segments onto their plate limits.
                tendon = arm.rest_length_total() * rng.uniform(0.3, 0.5);
            }
            let mut pose = arm.new_pose();
            if let Err(e) = arm.forward(&stiffness, tendon, exact(), &mut pose) {
                panic!("{trial} {:?} {stiffness:?} {tendon}: {e:?}", arm.segments());
            }
            let unloaded = pose.clone();
            if let Err(e) =
                arm.forward_loaded(&stiffness, tendon, exact(), Loads::none(), &mut pose)
            {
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
            let (arm, stiffness, tendon) = random_arm(&mut rng, n, SpringLaw::Linear);
            let base = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), -1.0);
            let loads = |force: Vector3<f64>| Loads {
                tip_force: force,
                gravity: Vector3::new(0.0, 0.0, -9.81),
            };
            let mut pose = arm.new_pose();
            let here = arm
                .forward_loaded(&stiffness, tendon, exact(), loads(base), &mut pose)
                .unwrap();
            let compliance = here.tip_compliance(TendonHold::Length);
            let h = 1e-4;
            for axis in 0..3 {
                let mut at = |sign: f64| {
                    let mut force = base;
                    force[axis] += sign * h;
                    arm.forward_loaded(&stiffness, tendon, exact(), loads(force), &mut pose)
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

#[cfg(test)]
mod derivative_tests {
    use super::*;
    use crate::arm::ForwardOptions;
    use crate::gradients::JacobianOut;
    use crate::lengths::LengthModel;
    use crate::test_support::Rng;

    /// Linear springs, no load: the implicit derivatives are the closed-form Jacobian of the
    /// exact mode (free and on the plate limits, taut).
    #[test]
    fn without_loads_they_are_the_exact_modes_jacobian() {
        let mut rng = Rng(41);
        let options = ForwardOptions::new(LengthModel::Exact, Workspace::Exact).unwrap();
        let mut limited = 0;
        for trial in 0..30 {
            let n = 1 + trial % 3;
            let plate = if trial % 2 == 0 { 1.05 } else { 2.5 };
            let arm = ArmGeometry::new(6, &vec![25.0; n], &vec![10.0; n], &vec![10.0 * plate; n])
                .unwrap()
                .with_plate_thickness(&vec![1.5; n])
                .unwrap();
            let stiffness: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.1, 3.0)).collect();
            let tendon = 25.0 * n as f64 * rng.uniform(0.4, 0.9);
            let mut pose = arm.new_pose();
            let mut scratch = arm.new_jacobian_scratch();
            let k = arm.n_stiffness();
            let (mut pk, mut pt, mut qk, mut qt, mut fk, mut ft) = (
                vec![0.0; 3 * k],
                vec![0.0; 3],
                vec![0.0; 4 * k],
                vec![0.0; 4],
                vec![0.0; k],
                vec![0.0; 1],
            );
            arm.jacobian(
                &stiffness,
                tendon,
                options,
                &mut pose,
                &mut scratch,
                JacobianOut {
                    position_by_stiffness: &mut pk,
                    position_by_tendon: &mut pt,
                    quaternion_by_stiffness: &mut qk,
                    quaternion_by_tendon: &mut qt,
                    force_by_stiffness: &mut fk,
                    force_by_tendon: &mut ft,
                },
            )
            .unwrap();
            limited += pose.segments.iter().filter(|s| s.at_limit).count();
            let equilibrium = arm
                .forward_loaded(&stiffness, tendon, options, Loads::none(), &mut pose)
                .unwrap();
            let problem =
                LoadedProblem::new(&arm, &stiffness, tendon, Loads::none(), Workspace::Exact);
            let ours = problem.derivatives(&equilibrium);
            let close = |a: &[f64], b: &[f64], what: &str| {
                let scale = b.iter().fold(1e-12_f64, |m, v| m.max(v.abs()));
                for (x, y) in a.iter().zip(b) {
                    assert!((x - y).abs() < 1e-7 * scale, "{trial} {what}: {x} vs {y}");
                }
            };
            close(&ours.position_by_stiffness, &pk, "dP/dk");
            close(ours.position_by_tendon.as_slice(), &pt, "dP/dl");
            close(&ours.quaternion_by_stiffness, &qk, "dq/dk");
            close(&ours.quaternion_by_tendon, &qt, "dq/dl");
            close(&ours.force_by_stiffness, &fk, "dF/dk");
            close(&[ours.force_by_tendon], &ft, "dF/dl");
        }
        assert!(limited > 5, "{limited}");
    }
}
