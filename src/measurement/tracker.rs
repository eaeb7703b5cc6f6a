//! How a tracker sees the tip plate: the registration of the arm's base frame in the tracker's
//! frame, the tracked marker's point and axes on the top plate, and the tendon encoder's zero;
//! the predictions in the tracker's frame and their chain rule from the plate's pose and its
//! derivatives.
//!
//! With the tip plate at `(p, q)` in the base frame and the tendon force `T`:
//!
//! - position `y = R (p + R(q) m) + t`, the marker `m` (top plate's frame, mm) in the
//!   tracker's frame, `R = R(q_reg)`, `q_reg = exp(omega) q_reg0`;
//! - orientation `q_reg * q * q_m`, `q_m = exp(omega_m) q_m0` the tracked body's axes in the
//!   top plate's frame;
//! - the tendon force `T` (N).
//!
//! The tendon is the encoder's reading plus `tendon_offset` (mm), and a known tip force `F`
//! (N) is given in the tracker's frame: the arm feels `R^T F`, which turns with `omega`.

use nalgebra::{DMatrix, Matrix3, Vector3};

use super::frames::{self, Quaternion};

/// Predictions of one sample: position (3, mm), orientation quaternion (4) and tendon force
/// (1, N), in this order.
pub const PREDICTIONS: usize = 8;

/// The rows of the predictions.
pub(crate) const POSITION: usize = 0;
pub(crate) const QUATERNION: usize = 3;
pub(crate) const FORCE: usize = 7;

/// The tracker: registration, marker and encoder zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracker {
    /// `q_reg0`, the reference rotation the registration turns from (unit quaternion).
    pub registration_reference: Quaternion,
    /// `omega`, rad: `q_reg = exp(omega) q_reg0`, the base frame's orientation in the
    /// tracker's frame.
    pub registration_rotation: Vector3<f64>,
    /// `t`, mm: the base frame's origin in the tracker's frame.
    pub translation: Vector3<f64>,
    /// `m`, mm: the tracked point in the top plate's frame.
    pub marker_offset: Vector3<f64>,
    /// `q_m0`, the reference rotation the marker's axes turn from (unit quaternion).
    pub marker_reference: Quaternion,
    /// `omega_m`, rad: `q_m = exp(omega_m) q_m0`, the tracked body's axes in the top plate's
    /// frame.
    pub marker_rotation: Vector3<f64>,
    /// The encoder's zero, mm: the tendon's length is the reading plus this.
    pub tendon_offset: f64,
}

/// The columns of a sample's Jacobian, in the calibration's parameter order: every stiffness
/// (segment-major, N/mm), the registration (`omega` rad, then `t` mm), the marker offset (mm),
/// the marker axes' rotation (rad), the tendon offset (mm), then the differenced geometry
/// columns in the order given.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Columns {
    /// `n_segments * n_springs`.
    pub n_stiffness: usize,
    /// The geometry and law columns.
    pub n_geometry: usize,
}

impl Columns {
    /// The first registration column.
    pub fn registration(&self) -> usize {
        self.n_stiffness
    }

    /// The first marker-offset column.
    pub fn marker_offset(&self) -> usize {
        self.n_stiffness + 6
    }

    /// The first marker-rotation column.
    pub fn marker_rotation(&self) -> usize {
        self.n_stiffness + 9
    }

    /// The tendon-offset column.
    pub fn tendon_offset(&self) -> usize {
        self.n_stiffness + 12
    }

    /// The first geometry column.
    pub fn geometry(&self) -> usize {
        self.n_stiffness + 13
    }

    /// Every column.
    pub fn count(&self) -> usize {
        self.geometry() + self.n_geometry
    }
}

/// The tip plate as the arm's equilibrium gives it, in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlatePose {
    /// The end effector's position, mm.
    pub position: Vector3<f64>,
    /// The top plate's orientation.
    pub quaternion: Quaternion,
    /// The tendon force, N.
    pub tendon_force: f64,
}

/// The plate pose's derivatives: rows position (3), quaternion (4), tendon force (1), each
/// by every stiffness (`8 x n_stiffness`), by the tendon's length (8) and, under a tip
/// force, by that force in the base frame (`8 x 3`).
#[derive(Debug, Clone, PartialEq)]
pub struct PlateDerivatives {
    /// `d/dk`, per N/mm.
    pub by_stiffness: DMatrix<f64>,
    /// `d/dl_t`, per mm.
    pub by_tendon: [f64; PREDICTIONS],
    /// `d/dF_base`, per N (the tendon's length held); `None` without a tip force.
    pub by_tip_force: Option<nalgebra::SMatrix<f64, PREDICTIONS, 3>>,
}

/// The rotations a [`Tracker`] implies, computed once per call.
#[derive(Debug, Clone)]
pub struct TrackerFrames {
    tracker: Tracker,
    /// `q_reg`.
    registration: Quaternion,
    /// `R(q_reg)`.
    rotation: Matrix3<f64>,
    /// `J_l(omega)`.
    registration_jacobian: Matrix3<f64>,
    /// `q_m`.
    marker_axes: Quaternion,
    /// `R(q_m) HALF J_l(omega_m)`: a turn of the marker's axes, before `q_reg * q` on the left.
    marker_turn: nalgebra::Matrix4x3<f64>,
}

impl TrackerFrames {
    /// The rotations of `tracker`.
    pub fn new(tracker: Tracker) -> Self {
        let registration = frames::multiply(
            &frames::from_rotation_vector(&tracker.registration_rotation),
            &tracker.registration_reference,
        );
        let marker_axes = frames::multiply(
            &frames::from_rotation_vector(&tracker.marker_rotation),
            &tracker.marker_reference,
        );
        TrackerFrames {
            rotation: frames::rotation_matrix(&registration),
            registration_jacobian: frames::left_jacobian(&tracker.registration_rotation),
            marker_turn: frames::right(&marker_axes)
                * frames::half()
                * frames::left_jacobian(&tracker.marker_rotation),
            registration,
            marker_axes,
            tracker,
        }
    }

    /// The tracker these frames are of.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The tendon's length at an encoder reading, mm.
    pub fn tendon_length(&self, reading: f64) -> f64 {
        reading + self.tracker.tendon_offset
    }

    /// A tip force given in the tracker's frame, in the base frame: `R^T F` (N).
    pub fn base_force(&self, tip_force: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.transpose() * tip_force
    }

    /// What the tracker sees of `plate`: position, quaternion, tendon force.
    pub fn seen(&self, plate: &PlatePose) -> [f64; PREDICTIONS] {
        let point = plate.position + frames::rotate(&plate.quaternion, &self.tracker.marker_offset);
        let position = self.rotation * point + self.tracker.translation;
        let body = frames::multiply(&plate.quaternion, &self.marker_axes);
        let quaternion = frames::multiply(&self.registration, &body);
        let mut out = [0.0; PREDICTIONS];
        out[POSITION..POSITION + 3].copy_from_slice(position.as_slice());
        out[QUATERNION..QUATERNION + 4].copy_from_slice(quaternion.as_slice());
        out[FORCE] = plate.tendon_force;
        out
    }

    /// The analytic columns of the Jacobian of [`TrackerFrames::seen`] into `jacobian`
    /// (`PREDICTIONS x columns.count()`, row-major; the geometry columns are left as they
    /// are): the stiffness and tendon through the plate's derivatives, the registration (its
    /// turn moving the seen point, the seen orientation and, under a tip force `F` in the
    /// tracker's frame, the force the arm feels, `dF_base/domega = R^T [F]x J_l`), the
    /// marker's point and axes.
    pub fn chain(
        &self,
        plate: &PlatePose,
        derivatives: &PlateDerivatives,
        tip_force: Option<&Vector3<f64>>,
        columns: Columns,
        jacobian: &mut [f64],
    ) {
        let width = columns.count();
        let q = &plate.quaternion;
        let marker = &self.tracker.marker_offset;
        let rotation = &self.rotation;
        // Position rows: R (dp + d(R(q) m)/dq dq); quaternion rows: L(q_reg) R(q_m) dq.
        let by_q = frames::rotate_by_quaternion(q, marker);
        let quaternion_map = frames::left(&self.registration) * frames::right(&self.marker_axes);
        // What a change of the plate's (p, q, T) does to the predictions: 8 x 8.
        let mut plate_map = nalgebra::SMatrix::<f64, PREDICTIONS, PREDICTIONS>::zeros();
        plate_map
            .fixed_view_mut::<3, 3>(POSITION, 0)
            .copy_from(rotation);
        plate_map
            .fixed_view_mut::<3, 4>(POSITION, 3)
            .copy_from(&(rotation * by_q));
        plate_map
            .fixed_view_mut::<4, 4>(QUATERNION, 3)
            .copy_from(&quaternion_map);
        plate_map[(FORCE, 7)] = 1.0;

        let mut set =
            |row: usize, column: usize, value: f64| jacobian[row * width + column] = value;
        let by_stiffness = plate_map * &derivatives.by_stiffness;
        let by_tendon =
            plate_map * nalgebra::SVector::<f64, PREDICTIONS>::from(derivatives.by_tendon);
        for row in 0..PREDICTIONS {
            for k in 0..columns.n_stiffness {
                set(row, k, by_stiffness[(row, k)]);
            }
            set(row, columns.tendon_offset(), by_tendon[row]);
        }

        // The registration's turn: the seen point -[R point]x J_l, the seen orientation
        // R(q_reg q q_m) HALF J_l, and the force the arm feels.
        let point = plate.position + frames::rotate(q, marker);
        let body = frames::multiply(q, &self.marker_axes);
        let jl = &self.registration_jacobian;
        let mut by_turn = nalgebra::SMatrix::<f64, PREDICTIONS, 3>::zeros();
        by_turn
            .fixed_view_mut::<3, 3>(POSITION, 0)
            .copy_from(&(-frames::skew(&(rotation * point)) * jl));
        by_turn.fixed_view_mut::<4, 3>(QUATERNION, 0).copy_from(
            &(frames::right(&frames::multiply(&self.registration, &body)) * frames::half() * jl),
        );
        if let (Some(force), Some(by_force)) = (tip_force, &derivatives.by_tip_force) {
            let turn = rotation.transpose() * frames::skew(force) * jl;
            by_turn += plate_map * by_force * turn;
        }
        let registration = columns.registration();
        for row in 0..PREDICTIONS {
            for a in 0..3 {
                set(row, registration + a, by_turn[(row, a)]);
                // The translation moves the seen point only.
                let moved = if row < 3 && row == a { 1.0 } else { 0.0 };
                set(row, registration + 3 + a, moved);
            }
        }

        // The marker: its point moves the seen position by R R(q); its axes turn the seen
        // orientation by L(q_reg q) R(q_m) HALF J_l(omega_m).
        let plate_rotation = rotation * frames::rotation_matrix(q);
        let axes = frames::left(&frames::multiply(&self.registration, q)) * self.marker_turn;
        for row in 0..PREDICTIONS {
            for a in 0..3 {
                let offset = if row < 3 {
                    plate_rotation[(row, a)]
                } else {
                    0.0
                };
                set(row, columns.marker_offset() + a, offset);
                let turn = if (QUATERNION..FORCE).contains(&row) {
                    axes[(row - QUATERNION, a)]
                } else {
                    0.0
                };
                set(row, columns.marker_rotation() + a, turn);
            }
        }
    }
}
