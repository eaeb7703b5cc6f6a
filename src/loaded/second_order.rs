//! What needs the potential's third derivatives, analytically, without loads: the
//! tip stiffness's derivative in every spring and, in the exact model, the tip position's
//! Hessian (`position_hessian`).
//!
//! `C = J Z S^-1 Z^T J^T` with `S = Z^T H Z` (`LoadedEquilibrium::tip_compliance`). A spring
//! `k_w` moves the equilibrium by `dz = -Z_e S_e^-1 Z_e^T dg/dk_w` (the tendon's length held),
//! and with it the tip Jacobian, `dJ = d2P/dz2 [dz]`, and the potential's Hessian,
//! `dH = d2E_w/dz2 + d3E/dz3 [dz]` (`E_w` spring `w`'s energy per unit stiffness). Then
//! `dC = dJ G J^T + J G dJ^T - J G dH G J^T` (`G = Z S^-1 Z^T`) and `dK = -K dC K`. Without
//! loads the potential is a sum over segments, so its third derivatives are each segment's,
//! in closed form: a spring's compression (Eq. 35) is linear in a free segment's
//! coordinates and, on the plate limit, `l0 - d + 2R sigma(d) e_v . (cos, sin)(angle)`.

use nalgebra::{DMatrix, DMatrixViewMut, DVector, Matrix3, Vector3};

use super::problem::{
    compression, length_rows, offsets, Coordinates, LoadedEquilibrium, LoadedProblem, Loads, Mode,
    TendonHold,
};
use crate::error::Result;
use crate::jet::{FrameJets, Jet};
use crate::memory::try_matrix;
use crate::model::{Collisions, Model, Quantity};

impl LoadedProblem<'_> {
    /// `d2P_tip/dz2`, one `total x total` matrix per tip coordinate: within a segment from its
    /// frame's second-order jets, across segments `d2P/dz_ja dz_kb = omega_ja x dP/dz_kb`
    /// (`j < k`, `FrameJets::angular_velocity`).
    fn tip_second_derivatives(
        &self,
        coordinates: &[Coordinates],
        equilibrium: &LoadedEquilibrium,
    ) -> [DMatrix<f64>; 3] {
        let n = coordinates.len();
        let starts = offsets(coordinates);
        let total: usize = coordinates.iter().map(|c| c.dim()).sum();
        let jacobian = &equilibrium.evaluation.tip_jacobian;
        let frames: Vec<FrameJets> = (0..n)
            .map(|i| self.segment_jets(i, &coordinates[i]).frame)
            .collect();
        let (rotations, origins) = FrameJets::compose(&frames);
        let tip = origins[n];
        let mut second = [0, 1, 2].map(|_| DMatrix::zeros(total, total));
        for (j, frame) in frames.iter().enumerate() {
            let local = rotations[j + 1].transpose() * (tip - origins[j + 1]);
            for a in 0..coordinates[j].dim() {
                let row = starts[j] + a;
                for b in 0..coordinates[j].dim() {
                    let value = rotations[j] * frame.point_acceleration(&local, a, b);
                    for (c, matrix) in second.iter_mut().enumerate() {
                        matrix[(row, starts[j] + b)] = value[c];
                    }
                }
                let omega = frame.angular_velocity(&rotations[j], a);
                for column in starts[j] + coordinates[j].dim()..total {
                    let value = omega.cross(&jacobian.column(column).into_owned());
                    for (c, matrix) in second.iter_mut().enumerate() {
                        matrix[(row, column)] = value[c];
                        matrix[(column, row)] = value[c];
                    }
                }
            }
        }
        second
    }

    /// Spring `v` of segment `i`: its compression's gradient and Hessian in the segment's
    /// coordinates and the Hessian's derivative along `u` (the third derivative contracted
    /// once), with `(f, f', f'')` of the law there.
    fn compression_derivatives(
        &self,
        i: usize,
        coordinates: &Coordinates,
        v: usize,
        u: &[f64],
    ) -> (Jet, Matrix3<f64>, [f64; 3]) {
        let geometry = &self.arm.segments()[i];
        let [ex, ey] = self.arm.directions(i)[v];
        let (sx, sy, d) = self.bending_jets(i, coordinates);
        let delta = compression(geometry, [ex, ey], sx, sy, d);
        let mut third = Matrix3::zeros();
        if coordinates.mode == Mode::Limit {
            // s = sigma(d) (cos, sin)(angle), sigma linear in d below 2 R_o (Eq. 3), else 1:
            // the Hessian's entries are 2R sigma' A' (d, angle) and -2R sigma A (angle, angle)
            // with A = e_v . (cos, sin), A' = dA/dangle, A'' = -A.
            let [length, angle, _] = coordinates.values;
            let slope =
                if self.workspace == Collisions::Exact && length < 2.0 * geometry.plate_radius {
                    0.5 / geometry.plate_radius
                } else {
                    0.0
                };
            let sigma = if slope > 0.0 { length * slope } else { 1.0 };
            let (sin, cos) = angle.sin_cos();
            let (along, across) = (ex * cos + ey * sin, -ex * sin + ey * cos);
            let twice = 2.0 * geometry.spring_radius;
            third[(0, 1)] = -twice * slope * along * u[1];
            third[(1, 0)] = third[(0, 1)];
            third[(1, 1)] = -twice * (slope * along * u[0] + sigma * across * u[1]);
        }
        let law = self.arm.law(i);
        let (force, slope, _) = law.evaluate(delta.value);
        (delta, third, [force, slope, law.curvature(delta.value)])
    }

    /// Segment `i`'s block of `sum k_v d2W(delta_v)/dz2` over `springs` (`(v, k_v)`), or with
    /// `third_order` of `sum k_v d3W(delta_v)/dz3 [u]`, the Hessian's change along `u`.
    fn energy_derivative_block(
        &self,
        i: usize,
        coordinates: &Coordinates,
        springs: &[(usize, f64)],
        u: &[f64],
        third_order: bool,
    ) -> Matrix3<f64> {
        let mut block = Matrix3::zeros();
        for &(v, k) in springs {
            let (delta, third, [force, slope, curvature]) =
                self.compression_derivatives(i, coordinates, v, u);
            let (g, h) = (delta.gradient, delta.hessian);
            if third_order {
                let gu: f64 = u.iter().enumerate().map(|(a, x)| g[a] * x).sum();
                let mut hu = Vector3::zeros();
                for (a, &x) in u.iter().enumerate() {
                    hu += h.column(a) * x;
                }
                block += (g * g.transpose() * (curvature * gu)
                    + (h * gu + hu * g.transpose() + g * hu.transpose()) * slope
                    + third * force)
                    * k;
            } else {
                block += (g * g.transpose() * slope + h * force) * k;
            }
        }
        block
    }

    /// How the equilibrium moves, `dz/dtheta` for `theta` = every stiffness then the tendon
    /// length (total x (N + 1)), and `-Z S^-1 Z^T`, by the implicit function theorem on the
    /// stationarity with the active constraints kept: `dz/dk = -Z S^-1 Z^T dg/dk`, and a taut
    /// tendon's length moves the last open length, `dz/dl_t = e - Z S^-1 Z^T H e` (zero when
    /// slack).
    fn equilibrium_motion(
        &self,
        equilibrium: &LoadedEquilibrium,
    ) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let coordinates = &equilibrium.coordinates;
        let here = &equilibrium.evaluation;
        let total = here.gradient.len();
        let n_stiffness = self.arm.n_stiffness();
        let basis = Self::null_space(coordinates, equilibrium.tendon_taut);
        let factor = equilibrium.definite(basis.transpose() * &here.hessian * &basis)?;
        let projector = -&basis * factor.solve(&basis.transpose());
        let mut partial = DMatrix::zeros(total, n_stiffness + 1);
        self.stiffness_partials(coordinates, &mut partial);
        let mut motion = &projector * partial;
        if equilibrium.tendon_taut {
            let last = *length_rows(coordinates)
                .last()
                .expect("a taut tendon has an open segment");
            let mut particular = DVector::zeros(total);
            particular[last] = 1.0;
            let column = &particular + &projector * (&here.hessian * &particular);
            motion.set_column(n_stiffness, &column);
        }
        Ok((motion, projector))
    }

    /// `dK_tip/dk` at `equilibrium` (this unloaded problem's solution) into `out`,
    /// `3 x 3 x n_stiffness` row-major (N/mm per N/mm, dimensionless), with `K_tip` as
    /// [`LoadedEquilibrium::tip_stiffness`] gives it for `hold` (returned), and `dP/dk`
    /// (`3 x n_stiffness` row-major) into `position_by_stiffness` where given: the
    /// equilibrium's motion is computed for the derivative anyway.
    pub fn tip_stiffness_jacobian(
        &self,
        equilibrium: &LoadedEquilibrium,
        hold: TendonHold,
        out: &mut [f64],
        position_by_stiffness: Option<&mut [f64]>,
    ) -> Result<Matrix3<f64>> {
        // The loaded problem is the exact model's.
        Model::exact().supports(
            Quantity::TipStiffnessJacobian,
            self.arm.is_linear(),
            self.loads != Loads::none(),
        )?;
        let stiffness = equilibrium.tip_stiffness(hold)?;
        let coordinates = &equilibrium.coordinates;
        let here = &equilibrium.evaluation;
        let total = here.gradient.len();
        let n_stiffness = self.arm.n_stiffness();
        let m = self.arm.n_springs();
        let starts = offsets(coordinates);
        // How each spring moves the equilibrium, the tendon's length held.
        let steps = self.equilibrium_motion(equilibrium)?.0;
        if let Some(slot) = position_by_stiffness {
            let moved = &here.tip_jacobian * &steps;
            for r in 0..3 {
                for w in 0..n_stiffness {
                    slot[r * n_stiffness + w] = moved[(r, w)];
                }
            }
        }
        // G = Z S^-1 Z^T of the compliance, for `hold`.
        let held = equilibrium.tendon_taut && hold == TendonHold::Length;
        let basis = Self::null_space(coordinates, held);
        let factor = equilibrium.definite(basis.transpose() * &here.hessian * &basis)?;
        let weighted = &here.tip_jacobian * &basis * factor.solve(&basis.transpose());
        let second = self.tip_second_derivatives(coordinates, equilibrium);
        let all_springs: Vec<Vec<(usize, f64)>> = (0..coordinates.len())
            .map(|i| (0..m).map(|v| (v, self.stiffness[i * m + v])).collect())
            .collect();
        // Reused for every spring: each entry the loops touch is written afresh.
        let (mut d_jacobian, mut d_hessian) =
            (DMatrix::zeros(3, total), DMatrix::zeros(total, total));
        for w in 0..n_stiffness {
            let step = steps.column(w);
            for (c, matrix) in second.iter().enumerate() {
                d_jacobian.set_row(c, &(matrix * step).transpose());
            }
            for (i, c) in coordinates.iter().enumerate() {
                let (o, dim) = (starts[i], c.dim());
                if dim == 0 {
                    continue;
                }
                let u: Vec<f64> = (0..dim).map(|a| step[o + a]).collect();
                let mut block = self.energy_derivative_block(i, c, &all_springs[i], &u, true);
                if w / m == i {
                    block += self.energy_derivative_block(i, c, &[(w % m, 1.0)], &u, false);
                }
                for a in 0..dim {
                    for b in 0..dim {
                        d_hessian[(o + a, o + b)] = block[(a, b)];
                    }
                }
            }
            let cross = &d_jacobian * weighted.transpose();
            let d_compliance =
                &cross + cross.transpose() - &weighted * &d_hessian * weighted.transpose();
            let d_compliance = Matrix3::from_fn(|r, c| d_compliance[(r, c)]);
            let d_stiffness = -stiffness * d_compliance * stiffness;
            for r in 0..3 {
                for c in 0..3 {
                    out[(r * 3 + c) * n_stiffness + w] =
                        0.5 * (d_stiffness[(r, c)] + d_stiffness[(c, r)]);
                }
            }
        }
        Ok(stiffness)
    }
}

/// Where one quantity's first derivatives are written, row-major: in every stiffness
/// (`rows x N`, `N = n_segments * n_springs`, segment-major) and in the tendon length
/// (`rows`); the units are the quantity's per N/mm and per mm.
pub struct Sensitivity<'a> {
    /// `d/dk`: `rows x N`.
    pub by_stiffness: &'a mut [f64],
    /// `d/dl_t`: `rows`.
    pub by_tendon: &'a mut [f64],
}

impl<'a> Sensitivity<'a> {
    /// The derivatives in every stiffness, then in the tendon length.
    pub fn new(by_stiffness: &'a mut [f64], by_tendon: &'a mut [f64]) -> Self {
        Self {
            by_stiffness,
            by_tendon,
        }
    }
}

/// Where a position Hessian is written, row-major (the exact model's
/// [`LoadedProblem::position_hessian`] and the paper model's closed form alike);
/// `N = n_segments * n_springs`, the stiffnesses segment-major.
pub struct HessianOut<'a> {
    /// `dP/dk` (`3 x N`, mm per N/mm) and `dP/dl_t` (3).
    pub gradient: Sensitivity<'a>,
    /// `d2P/dk dk'`: `3 x N x N`, mm per (N/mm)^2.
    pub by_stiffness_stiffness: &'a mut [f64],
    /// `d2P/dk dl_t`: `3 x N`, per N/mm.
    pub by_stiffness_tendon: &'a mut [f64],
    /// `d2P/dl_t2`: 3, per mm.
    pub by_tendon_tendon: &'a mut [f64],
}

impl HessianOut<'_> {
    /// Component `r`'s Hessian in `theta = (k, l_t)`, written straight into its slots.
    pub(crate) fn component(&mut self, r: usize) -> HessianComponent<'_> {
        let n = self.by_stiffness_tendon.len() / 3;
        HessianComponent {
            stiffness: DMatrixViewMut::from_slice(
                &mut self.by_stiffness_stiffness[r * n * n..(r + 1) * n * n],
                n,
                n,
            ),
            tendon: &mut self.by_stiffness_tendon[r * n..(r + 1) * n],
            tendon_tendon: &mut self.by_tendon_tendon[r],
        }
    }
}

/// One component's `(N + 1) x (N + 1)` Hessian (the tendon last) accumulated in its output
/// slots: `(k, k')` in place (the row-major slots read as a column-major view, the transpose,
/// which [`HessianComponent::symmetrise`] makes irrelevant), `(k, l_t)` in its own slots,
/// `(l_t, k)` dropped (its symmetric twin is the one kept).
pub(crate) struct HessianComponent<'a> {
    stiffness: DMatrixViewMut<'a, f64>,
    tendon: &'a mut [f64],
    tendon_tendon: &'a mut f64,
}

impl HessianComponent<'_> {
    pub(crate) fn add(&mut self, a: usize, b: usize, value: f64) {
        let n = self.tendon.len();
        match (a < n, b < n) {
            (true, true) => self.stiffness[(a, b)] += value,
            (true, false) => self.tendon[a] += value,
            (false, true) => {}
            (false, false) => *self.tendon_tendon += value,
        }
    }

    /// Set to `left right`, `left` `(N + 1) x p`, `right` `p x (N + 1)`.
    pub(crate) fn set_product(&mut self, left: &DMatrix<f64>, right: &DMatrix<f64>) {
        let n = self.tendon.len();
        let (left_k, right_k) = (left.rows(0, n), right.columns(0, n));
        self.stiffness.gemm(1.0, &left_k, &right_k, 0.0);
        let by_tendon = left_k * right.column(n);
        self.tendon.copy_from_slice(by_tendon.as_slice());
        *self.tendon_tendon = left.row(n).dot(&right.column(n).transpose());
    }

    /// Set to `left^T right`, `left` `p x (N + 1)`, `right` `p x (N + 1)`.
    pub(crate) fn set_transposed_product(&mut self, left: &DMatrix<f64>, right: &DMatrix<f64>) {
        let n = self.tendon.len();
        let (left_k, right_k) = (left.columns(0, n), right.columns(0, n));
        self.stiffness.gemm_tr(1.0, &left_k, &right_k, 0.0);
        let by_tendon = left_k.tr_mul(&right.column(n));
        self.tendon.copy_from_slice(by_tendon.as_slice());
        *self.tendon_tendon = left.column(n).dot(&right.column(n));
    }

    /// `(k, k')` made exactly symmetric: the accumulations are only to rounding.
    pub(crate) fn symmetrise(&mut self) {
        let n = self.tendon.len();
        for a in 0..n {
            for b in a + 1..n {
                let mean = 0.5 * (self.stiffness[(a, b)] + self.stiffness[(b, a)]);
                self.stiffness[(a, b)] = mean;
                self.stiffness[(b, a)] = mean;
            }
        }
    }
}

impl LoadedProblem<'_> {
    /// The tip position's first and second derivatives in every stiffness and the tendon
    /// length at `equilibrium` (this unloaded problem's solution), the exact model's
    /// [`crate::derivatives::position_hessian`]. With `theta = (k, l_t)`, the stationarity
    /// `Z^T grad Phi = 0` differentiated twice gives
    /// `d2z/dtheta dtheta' = -Z S^-1 Z^T (D3Phi[z_theta, z_theta'] + H_theta z_theta' +
    /// H_theta' z_theta)` (`H_k` spring `k`'s energy Hessian per unit stiffness, `H_l = 0`;
    /// the taut tendon's particular solution is linear in `l_t`), and
    /// `d2P = d2P/dz2 [z_theta, z_theta'] + J d2z`.
    pub fn position_hessian(
        &self,
        equilibrium: &LoadedEquilibrium,
        mut out: HessianOut<'_>,
    ) -> Result<()> {
        Model::exact().supports(
            Quantity::Hessian,
            self.arm.is_linear(),
            self.loads != Loads::none(),
        )?;
        let coordinates = &equilibrium.coordinates;
        let here = &equilibrium.evaluation;
        let n_stiffness = self.arm.n_stiffness();
        let m = self.arm.n_springs();
        let parameters = n_stiffness + 1;
        let starts = offsets(coordinates);
        // z_theta: every stiffness, then the tendon length.
        let (first, projector) = self.equilibrium_motion(equilibrium)?;
        let position_first = &here.tip_jacobian * &first;
        for r in 0..3 {
            for w in 0..n_stiffness {
                out.gradient.by_stiffness[r * n_stiffness + w] = position_first[(r, w)];
            }
            out.gradient.by_tendon[r] = position_first[(r, n_stiffness)];
        }
        let all_springs: Vec<Vec<(usize, f64)>> = (0..coordinates.len())
            .map(|i| (0..m).map(|v| (v, self.stiffness[i * m + v])).collect())
            .collect();
        let mut second_tip = self.tip_second_derivatives(coordinates, equilibrium);
        // J_r d2z = w_r . (D3Phi[z_a, z_b] + H_a z_b + H_b z_a) with w_r = -Z S^-1 Z^T J_r^T
        // (the projector is symmetric); D3Phi is symmetric and block diagonal, so
        // w_r . D3Phi[z_a, z_b] = z_a^T D3Phi[w_r] z_b: d2P_r = z^T (d2P_r/dz2 + D3Phi[w_r]) z
        // plus the springs' own terms. Nothing of size parameters x parameters x total.
        let mut product = try_matrix(first.nrows(), parameters)?;
        for (r, curvature) in second_tip.iter_mut().enumerate() {
            crate::interrupt::poll()?;
            let weights = &projector * here.tip_jacobian.row(r).transpose();
            // h_w = H_w^T w_r for spring w, in its segment's coordinates.
            let mut by_spring = vec![Vector3::<f64>::zeros(); n_stiffness];
            for (i, c) in coordinates.iter().enumerate() {
                let (o, dim) = (starts[i], c.dim());
                if dim == 0 {
                    continue;
                }
                let local: Vec<f64> = (0..dim).map(|a| weights[o + a]).collect();
                let block = self.energy_derivative_block(i, c, &all_springs[i], &local, true);
                for a in 0..dim {
                    for b in 0..dim {
                        curvature[(o + a, o + b)] += block[(a, b)];
                    }
                }
                for v in 0..m {
                    let spring = self.energy_derivative_block(i, c, &[(v, 1.0)], &[0.0; 3], false);
                    for a in 0..dim {
                        by_spring[i * m + v][a] =
                            (0..dim).map(|b| spring[(b, a)] * local[b]).sum::<f64>();
                    }
                }
            }
            product.gemm(1.0, curvature, &first, 0.0);
            let mut hessian = out.component(r);
            hessian.set_transposed_product(&first, &product);
            for (w, spring) in by_spring.iter().enumerate() {
                let (o, dim) = (starts[w / m], coordinates[w / m].dim());
                for b in 0..parameters {
                    let value: f64 = (0..dim).map(|a| spring[a] * first[(o + a, b)]).sum();
                    hessian.add(w, b, value);
                    hessian.add(b, w, value);
                }
            }
            hessian.symmetrise();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::{LoadedProblem, Loads, TendonHold};
    use crate::kinematics::{forward_loaded, ArmPose};
    use crate::model::Configuration;
    use crate::model::{ArmGeometry, Collisions, LengthModel, Model, SpringLaw};
    use crate::test_support::Rng;

    /// `dK_tip/dk` against central differences of `tip_stiffness` re-solved at `k +- h e_w`,
    /// on random arms of 1-3 segments (thick plates, linear and stiffening springs), free and
    /// on the plate limits, both holds; a mutation that drops the law's curvature or the
    /// limit's third derivatives fails it.
    #[test]
    fn tip_stiffness_jacobian_matches_central_differences() {
        let mut rng = Rng(51);
        let options = Model::new(LengthModel::Exact, Collisions::Exact).unwrap();
        let (mut limited, mut checked) = (0, 0);
        for trial in 0..48 {
            let n = 1 + trial % 3;
            let law = if trial % 2 == 0 {
                SpringLaw::Linear
            } else {
                SpringLaw::polynomial(&[0.05, 0.004]).unwrap()
            };
            let rest: Vec<f64> = (0..n).map(|_| rng.uniform(20.0, 35.0)).collect();
            let radius: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 25.0)).collect();
            let plates: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 2.0)).collect();
            let thickness: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 4.0)).collect();
            let arm = ArmGeometry::new(6, &rest, &radius, &plates)
                .unwrap()
                .with_plate_thickness(&thickness)
                .unwrap()
                .with_spring_laws(&[law])
                .unwrap();
            let stiffness: Vec<f64> = (0..6 * n).map(|_| rng.uniform(0.3, 3.0)).collect();
            let fraction = if trial % 4 < 2 { 0.85 } else { 0.45 };
            let tendon = arm.rest_length_total() * fraction * rng.uniform(0.9, 1.05);
            let hold = if n == 1 || trial % 5 == 0 {
                TendonHold::Force
            } else {
                TendonHold::Length
            };
            let mut pose = ArmPose::new(&arm);
            let solve = |k: &[f64], pose: &mut crate::kinematics::ArmPose| {
                forward_loaded(
                    &Configuration::new(&arm, k, tendon, options),
                    Loads::none(),
                    pose,
                )
                .unwrap()
            };
            let here = solve(&stiffness, &mut pose);
            let Ok(value) = here.tip_stiffness(hold) else {
                continue;
            };
            limited += pose.segments.iter().filter(|s| s.at_limit).count();
            let total = arm.n_stiffness();
            let mut ours = vec![0.0; 9 * total];
            LoadedProblem::new(&arm, &stiffness, tendon, Loads::none(), Collisions::Exact)
                .tip_stiffness_jacobian(&here, hold, &mut ours, None)
                .unwrap();
            let scale = value.norm() / stiffness.iter().fold(0.0_f64, |a, &b| a.max(b));
            for w in 0..total {
                let h = 1e-5 * stiffness[w];
                let mut at = |sign: f64| {
                    let mut k = stiffness.clone();
                    k[w] += sign * h;
                    solve(&k, &mut pose).tip_stiffness(hold).unwrap()
                };
                let central = (at(1.0) - at(-1.0)) / (2.0 * h);
                for entry in 0..9 {
                    let (r, c) = (entry / 3, entry % 3);
                    let analytic = ours[entry * total + w];
                    assert!(
                        (analytic - central[(r, c)]).abs() < 1e-6 * scale.max(central.norm()),
                        "trial {trial} ({n} segments, {hold:?}) spring {w} [{r},{c}]: \
                         {analytic} vs {}",
                        central[(r, c)]
                    );
                }
            }
            checked += 1;
        }
        assert!(
            checked > 30 && limited > 8,
            "{checked} checked, {limited} limited"
        );
    }
}
