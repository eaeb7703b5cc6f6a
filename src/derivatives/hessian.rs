//! Second derivatives of the end-effector position: its Hessian in every spring
//! stiffness and the tendon length, in the paper's model (Eq. 14 and 18, the radial projection
//! onto the plate limit of Sec. III-A, or no limit).
//!
//! The position is `P(z)` over every segment's coordinates `z_i = (d_i, s_i)` (length and
//! bending), composed through the frames (Eq. 5, 11, 32), and `z(theta)` over
//! `theta = (k_11, ..., k_nm, l_t)`. Then
//! `d2P = dz^T (d2P/dz2) dz + (dP/dz) d2z`: `dP/dz` and `d2P/dz2` from second-order jets of each
//! segment's frame, `d2z` from closed forms: Eq. 18's lengths `d_i = l0_i - F / K_i`
//! (`F = (sum l0 - l_t) / C`, `C = sum 1/K_j`), the free bending `s* = -beta(d) A^-1 b`
//! (Eq. 14, `beta = (l0 - d) / (2R)`), and on the limit `s = sigma(d) s*/|s*|`.

use crate::model::Configuration;
use nalgebra::{DMatrix, Matrix2, Vector2, Vector3};

use super::segment::inverse;
use crate::error::{Error, Result};
use crate::jet::{FrameJets, Jet};
use crate::kinematics::{forward, forward_loaded, ArmPose};
use crate::loaded::{HessianOut, LoadedProblem, Loads};
use crate::memory::{try_filled, try_matrix};
use crate::model::{ArmGeometry, Collisions, LengthModel, Quantity};
use crate::paper::{springs_in_series_derivatives, RingSums};

/// Working memory of [`position_hessian`], allocated once per batch chunk and
/// smaller than one configuration's output (0.63 of it for 200 segments of 6 springs,
/// `O(n^2 m)` against the output's `(n m)^2`): the second derivatives of the
/// coordinates are never stored (`d2P = dz^T d2P/dz2 dz + sum_a dP/dz_a d2z_a` is accumulated
/// one component of `P` at a time, and Eq. 18's lengths depend on the stiffnesses only through
/// the segments' `K_j`, so their second derivatives live in `(K_1..K_n, l_t)`).
#[derive(Debug, Clone)]
pub struct HessianScratch {
    /// `dz/dtheta`: `3 n x (N + 1)`, rows `(d_i, sx_i, sy_i)` segment by segment.
    by_theta: DMatrix<f64>,
    /// Eq. 18's `dd_i/d(K_1..K_n, l_t)`: `n x (n + 1)`, and the same as
    /// [`springs_in_series_derivatives`] writes it (`n x n` row-major, then `n`).
    lengths_first: DMatrix<f64>,
    series: (Vec<f64>, Vec<f64>),
    /// One segment's `d2d_i/d(K, l_t)2`: `(n + 1) x (n + 1)`.
    length_second: DMatrix<f64>,
    /// For each component `r` of `P`, the part of its Hessian that lives in `(K, l_t)`.
    reduced: [DMatrix<f64>; 3],
    /// `dP/dz`: `3 x 3n`.
    position_by_z: DMatrix<f64>,
    /// `d2P_r/dz2` for `r = x, y, z`, each `3n x 3n`.
    position_second_by_z: [DMatrix<f64>; 3],
    /// `dz^T d2P_r/dz2`: `(N + 1) x 3n`.
    product: DMatrix<f64>,
}

impl HessianScratch {
    /// Working memory for [`position_hessian`], or [`Error::OutOfMemory`]
    /// (never an abort) when the arm is too long for this machine.
    pub fn new(arm: &ArmGeometry) -> Result<HessianScratch> {
        let (n, theta) = (arm.n_segments(), arm.n_stiffness() + 1);
        let z = 3 * n;
        Ok(HessianScratch {
            by_theta: try_matrix(z, theta)?,
            lengths_first: try_matrix(n, n + 1)?,
            series: (try_filled(n * n, 0.0)?, try_filled(n, 0.0)?),
            length_second: try_matrix(n + 1, n + 1)?,
            reduced: [
                try_matrix(n + 1, n + 1)?,
                try_matrix(n + 1, n + 1)?,
                try_matrix(n + 1, n + 1)?,
            ],
            position_by_z: try_matrix(3, z)?,
            position_second_by_z: [try_matrix(z, z)?, try_matrix(z, z)?, try_matrix(z, z)?],
            product: try_matrix(theta, z)?,
        })
    }
}

/// One segment's bending `s(k_1..k_m, d)` at fixed other rings: its gradient (`2 x (m + 1)`,
/// the length last) and the Hessian of each component.
struct LocalBending {
    gradient: [Vec<f64>; 2],
    hessian: [DMatrix<f64>; 2],
}

/// The end-effector position, its gradient and its Hessian in every stiffness and the
/// tendon length, analytically: in the paper's model (`lengths="paper"`, `collisions`
/// `"project"` or `"none"`) through Eq. 14 and 18 differentiated twice, and in the exact
/// one (`lengths="exact"`) by implicit differentiation of the energy minimum
/// (`LoadedProblem::position_hessian`). `lengths="paper"` with `collisions="exact"` (the
/// disc's minimum at Eq. 18's lengths) is not built ([`crate::model::Model::supports`]). The pose is
/// left in `pose`.
///
/// ```
/// use stiffarm::derivatives::{position_hessian, HessianOut, HessianScratch, Sensitivity};
/// use stiffarm::kinematics::ArmPose;
/// use stiffarm::{ArmGeometry, Configuration, Model};
///
/// let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
/// let n = arm.n_stiffness();
/// // dP/dk and d2P/dk2 (3 x n x n, row-major) at a stiffness.
/// let derivatives = |stiffness: &[f64]| {
///     let (mut by_k, mut by_k_k) = (vec![0.0; 3 * n], vec![0.0; 3 * n * n]);
///     let (mut by_tendon, mut by_k_tendon, mut by_tendon_tendon) =
///         ([0.0; 3], vec![0.0; 3 * n], [0.0; 3]);
///     position_hessian(
///         &Configuration::new(&arm, stiffness, 50.0, Model::paper()),
///         &mut ArmPose::new(&arm),
///         &mut HessianScratch::new(&arm).unwrap(),
///         HessianOut {
///             gradient: Sensitivity::new(&mut by_k, &mut by_tendon),
///             by_stiffness_stiffness: &mut by_k_k,
///             by_stiffness_tendon: &mut by_k_tendon,
///             by_tendon_tendon: &mut by_tendon_tendon,
///         },
///     )
///     .unwrap();
///     (by_k, by_k_k)
/// };
/// let stiffness = [1.0, 0.8, 0.6, 0.5, 0.6, 0.8, 1.2, 1.1, 1.0, 1.0, 1.1, 1.2];
/// let (_, hessian) = derivatives(&stiffness);
/// // Its column for spring 1 is the change of the gradient with k_1 (central differences).
/// let h = 1e-6;
/// let (mut up, mut down) = (stiffness, stiffness);
/// up[0] += h;
/// down[0] -= h;
/// let (plus, minus) = (derivatives(&up).0, derivatives(&down).0);
/// for r in 0..3 {
///     for a in 0..n {
///         let difference = (plus[r * n + a] - minus[r * n + a]) / (2.0 * h);
///         assert!((hessian[(r * n + a) * n] - difference).abs() < 1e-5, "{r} {a}");
///         // And it is symmetric.
///         assert!((hessian[(r * n + a) * n] - hessian[r * n * n + a]).abs() < 1e-9);
///     }
/// }
/// ```
pub fn position_hessian(
    configuration: &Configuration<'_>,
    pose: &mut ArmPose,
    scratch: &mut HessianScratch,
    out: HessianOut<'_>,
) -> Result<()> {
    let &Configuration { arm, model, .. } = configuration;
    configuration.supports(Quantity::Hessian, false)?;
    if model.lengths() == LengthModel::Exact {
        let equilibrium = forward_loaded(configuration, Loads::none(), pose)?;
        return LoadedProblem::new(
            arm,
            configuration.stiffness,
            configuration.tendon_length,
            Loads::none(),
            model.collisions(),
        )
        .position_hessian(&equilibrium, out);
    }
    forward(configuration, pose)?;
    position_by_coordinates(arm, pose, scratch)?;
    let bending: Vec<LocalBending> = (0..arm.n_segments())
        .map(|i| local_bending(arm, pose, i, model.collisions()))
        .collect();
    coordinate_derivatives(arm, pose, &bending, scratch)?;
    write_hessian(arm, &bending, scratch, out)
}

/// `dz/dtheta` of every segment's `(d, s)`, and the parts of `sum_a dP_r/dz_a d2z_a` that
/// live in `(K, l_t)`: Eq. 18's `d2d_i` (in the length and, through `ds/dd`, the bending)
/// and the bending's own curvature in the length, `d2s/dd2 dd dd^T`.
fn coordinate_derivatives(
    arm: &ArmGeometry,
    pose: &ArmPose,
    bending: &[LocalBending],
    scratch: &mut HessianScratch,
) -> Result<()> {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    series_length_first(pose, &mut scratch.series, &mut scratch.lengths_first);
    for reduced in scratch.reduced.iter_mut() {
        reduced.fill(0.0);
    }
    for (i, bending) in bending.iter().enumerate() {
        crate::interrupt::poll()?;
        let ring = i * m..(i + 1) * m;
        let length = scratch.lengths_first.row(i).transpose();
        // d_i depends on the stiffnesses through K_j (Eq. 17): one value per ring.
        let expanded = |column: usize| length[(column / m).min(n)];
        for column in 0..=n * m {
            scratch.by_theta[(3 * i, column)] = expanded(column);
        }
        series_length_second(pose, i, &mut scratch.length_second);
        for r in 0..3 {
            let along = |c: usize| scratch.position_by_z[(r, 3 * i + 1 + c)];
            let by_lengths_second = scratch.position_by_z[(r, 3 * i)]
                + (0..2)
                    .map(|c| along(c) * bending.gradient[c][m])
                    .sum::<f64>();
            let by_length_curvature: f64 =
                (0..2).map(|c| along(c) * bending.hessian[c][(m, m)]).sum();
            let reduced = &mut scratch.reduced[r];
            *reduced += &scratch.length_second * by_lengths_second;
            reduced.ger(by_length_curvature, &length, &length, 1.0);
        }
        for c in 0..2 {
            let by_length = bending.gradient[c][m];
            for column in 0..=n * m {
                scratch.by_theta[(3 * i + 1 + c, column)] = by_length * expanded(column);
            }
            for (v, column) in ring.clone().enumerate() {
                scratch.by_theta[(3 * i + 1 + c, column)] += bending.gradient[c][v];
            }
        }
    }
    Ok(())
}

/// Segment `i`'s bending as a function of its own ring and length, with its first and
/// second derivatives (free, or projected onto the limit where the pose is held there).
fn local_bending(
    arm: &ArmGeometry,
    pose: &ArmPose,
    i: usize,
    workspace: Collisions,
) -> LocalBending {
    let m = arm.n_springs();
    let geometry = &arm.segments()[i];
    let segment = &pose.segments[i];
    let sums: &RingSums = &pose.sums[i];
    let a_inv = inverse(&sums.a);
    let g = a_inv * sums.b;
    let two_r = 2.0 * geometry.spring_radius;
    let beta = (geometry.rest_length - segment.length) / two_r;
    let directions: Vec<Vector2<f64>> = arm
        .directions(i)
        .iter()
        .map(|&[x, y]| Vector2::new(x, y))
        .collect();
    // dg/dk_v = A^-1 e_v (1 - e_v . g); the free tip's derivatives in (k_1..k_m, d).
    let dg: Vec<Vector2<f64>> = directions
        .iter()
        .map(|e| a_inv * e * (1.0 - e.dot(&g)))
        .collect();
    let mut du = vec![Vector2::zeros(); m + 1];
    let mut d2u = vec![vec![Vector2::zeros(); m + 1]; m + 1];
    for v in 0..m {
        du[v] = -beta * dg[v];
        for w in 0..m {
            // d2g/dk_v dk_w = -A^-1 e_w (e_w . dg_v) - A^-1 e_v (e_v . dg_w).
            let d2g = -(a_inv * directions[w]) * directions[w].dot(&dg[v])
                - (a_inv * directions[v]) * directions[v].dot(&dg[w]);
            d2u[v][w] = -beta * d2g;
        }
        d2u[v][m] = dg[v] / two_r;
        d2u[m][v] = d2u[v][m];
    }
    du[m] = g / two_r;
    let (first, second) = if segment.at_limit && workspace == Collisions::Project {
        project(
            -beta * g,
            segment.s.norm(),
            geometry.max_inclination_slope(segment.length),
            &du,
            &d2u,
        )
    } else {
        (du, d2u)
    };
    LocalBending {
        gradient: std::array::from_fn(|c| first.iter().map(|x| x[c]).collect()),
        hessian: std::array::from_fn(|c| DMatrix::from_fn(m + 1, m + 1, |a, b| second[a][b][c])),
    }
}

/// `dP/dz` and `d2P/dz2` through the frames (Eq. 5): within a segment from its frame's jets,
/// across segments `j < k` as `omega_ja x dP/dz_kb` (the frame's angular velocity in that
/// coordinate moves everything beyond it rigidly).
fn position_by_coordinates(
    arm: &ArmGeometry,
    pose: &ArmPose,
    scratch: &mut HessianScratch,
) -> Result<()> {
    let n = arm.n_segments();
    for (i, segment) in pose.segments.iter().enumerate() {
        // 1 - |s|^2 carries rounding of ~1e-16 (and may round below 0 on a fold, where the
        // jets' square root would be NaN): below ~1e-7 the fold is flat to rounding.
        if segment.cos_inclination() <= 1e-7 {
            return Err(Error::NotDifferentiable {
                segment: i + 1,
                reason: "is folded flat (inclination 90 degrees): the pose has no \
                         derivative there"
                    .into(),
            });
        }
    }
    let jets: Vec<FrameJets> = (0..n)
        .map(|i| {
            let segment = &pose.segments[i];
            FrameJets::new(
                Jet::variable(segment.s.x, 1),
                Jet::variable(segment.s.y, 2),
                Jet::variable(segment.length, 0),
                arm.segments()[i].plate_thickness,
            )
        })
        .collect();
    let (rotations, origins) = FrameJets::compose(&jets);
    let tip = origins[n];
    for second in scratch.position_second_by_z.iter_mut() {
        second.fill(0.0);
    }
    for (j, jet) in jets.iter().enumerate() {
        let local = rotations[j + 1].transpose() * (tip - origins[j + 1]);
        let parent = &rotations[j];
        let moved = |a: usize, b: Option<usize>| {
            let pick = |x: &Jet| b.map_or(x.gradient[a], |b| x.hessian[(a, b)]);
            parent
                * Vector3::from_fn(|r, _| {
                    pick(&jet.translation[r])
                        + (0..3)
                            .map(|c| pick(&jet.rotation[r][c]) * local[c])
                            .sum::<f64>()
                })
        };
        for a in 0..3 {
            scratch.position_by_z.set_column(3 * j + a, &moved(a, None));
            for b in 0..3 {
                let second = moved(a, Some(b));
                for r in 0..3 {
                    scratch.position_second_by_z[r][(3 * j + a, 3 * j + b)] = second[r];
                }
            }
        }
    }
    for j in 0..n {
        for a in 0..3 {
            let omega = jets[j].angular_velocity(&rotations[j], a);
            for k in j + 1..n {
                for b in 0..3 {
                    let column = scratch.position_by_z.column(3 * k + b);
                    let velocity = Vector3::new(column[0], column[1], column[2]);
                    let second = omega.cross(&velocity);
                    for row in 0..3 {
                        scratch.position_second_by_z[row][(3 * j + a, 3 * k + b)] = second[row];
                        scratch.position_second_by_z[row][(3 * k + b, 3 * j + a)] = second[row];
                    }
                }
            }
        }
    }
    Ok(())
}

/// `dP/dtheta = dP/dz dz` and `d2P = dz^T d2P/dz2 dz + sum_a dP/dz_a d2z_a`, into `out`,
/// one component of `P` at a time, accumulated in place.
fn write_hessian(
    arm: &ArmGeometry,
    bending: &[LocalBending],
    scratch: &mut HessianScratch,
    mut out: HessianOut<'_>,
) -> Result<()> {
    let (n, m) = (arm.n_segments(), arm.n_springs());
    let total = arm.n_stiffness();
    let HessianScratch {
        by_theta,
        lengths_first,
        reduced,
        position_by_z,
        position_second_by_z,
        product,
        ..
    } = scratch;
    let gradient = &*position_by_z * &*by_theta;
    for r in 0..3 {
        crate::interrupt::poll()?;
        for column in 0..total {
            out.gradient.by_stiffness[r * total + column] = gradient[(r, column)];
        }
        out.gradient.by_tendon[r] = gradient[(r, total)];
        product.gemm_tr(1.0, by_theta, &position_second_by_z[r], 0.0);
        let mut hessian = out.component(r);
        hessian.set_product(product, by_theta);
        // Eq. 18's part, expanded from (K, l_t) to every spring.
        let expanded = |column: usize| (column / m).min(n);
        for b in 0..=total {
            for a in 0..=total {
                hessian.add(a, b, reduced[r][(expanded(a), expanded(b))]);
            }
        }
        // Each bending's own ring, and its cross terms with the length.
        for (i, bending) in bending.iter().enumerate() {
            for c in 0..2 {
                let along = position_by_z[(r, 3 * i + 1 + c)];
                let local = &bending.hessian[c];
                for v in 0..m {
                    let a = i * m + v;
                    for w in 0..m {
                        hessian.add(a, i * m + w, along * local[(v, w)]);
                    }
                    let by_length = along * local[(v, m)];
                    for b in 0..=total {
                        let cross = by_length * lengths_first[(i, expanded(b))];
                        hessian.add(a, b, cross);
                        hessian.add(b, a, cross);
                    }
                }
            }
        }
        hessian.symmetrise();
    }
    Ok(())
}

/// The bending `s = sigma(d) u/|u|` on the plate limit from the free tip `u` with its first and
/// second derivatives (the last variable is the length, the only one `sigma` depends on,
/// `sigma' = slope`, `sigma'' = 0`). With `P = I - N N^T`, `N = u/|u|`:
/// `dN = P du / |u|` and
/// `d2N[a, b] = P d2u[a, b] / |u| - ((N.du_a) P du_b + (N.du_b) P du_a + (du_a . P du_b) N) / |u|^2`.
#[allow(clippy::type_complexity)]
fn project(
    free: Vector2<f64>,
    sigma: f64,
    slope: f64,
    du: &[Vector2<f64>],
    d2u: &[Vec<Vector2<f64>>],
) -> (Vec<Vector2<f64>>, Vec<Vec<Vector2<f64>>>) {
    let count = du.len();
    let length = count - 1;
    let norm = free.norm();
    let unit = free / norm;
    let across = Matrix2::identity() - unit * unit.transpose();
    let dn: Vec<Vector2<f64>> = du.iter().map(|d| across * d / norm).collect();
    let sigma_by = |a: usize| if a == length { slope } else { 0.0 };
    let first = (0..count)
        .map(|a| unit * sigma_by(a) + dn[a] * sigma)
        .collect();
    let second = (0..count)
        .map(|a| {
            (0..count)
                .map(|b| {
                    let d2n = across * d2u[a][b] / norm
                        - (across * du[b] * unit.dot(&du[a])
                            + across * du[a] * unit.dot(&du[b])
                            + unit * du[a].dot(&(across * du[b])))
                            / (norm * norm);
                    dn[b] * sigma_by(a) + dn[a] * sigma_by(b) + d2n * sigma
                })
                .collect()
        })
        .collect();
    (first, second)
}

/// Eq. 18's lengths `d_i = l0_i - F / K_i` differentiated in the segments' axial stiffnesses
/// `K_j = sum_v k_jv` (Eq. 17; every spring of ring `j` has the same derivative) and the tendon,
/// into `first` (`n x (n + 1)`, the tendon last): `dd_i/dK_j = delta_ij F / K_i^2 - F_j / K_i`
/// with `F_j = dF/dK_j = F / (C K_j^2)`, `F = (sum l0 - l_t) / C`, `C = sum 1/K_j`, and
/// `dd_i/dl_t = 1/(C K_i)`. A slack tendon (`F <= 0`) leaves every length at rest: all zero.
fn series_length_first(
    pose: &ArmPose,
    (by_axial, by_tendon): &mut (Vec<f64>, Vec<f64>),
    first: &mut DMatrix<f64>,
) {
    let n = first.nrows();
    springs_in_series_derivatives(
        pose.axial_stiffness(),
        pose.series_force,
        by_axial,
        by_tendon,
    );
    for i in 0..n {
        for j in 0..n {
            first[(i, j)] = by_axial[i * n + j];
        }
        first[(i, n)] = by_tendon[i];
    }
}

/// Segment `i`'s Eq. 18 length differentiated twice in `(K_1..K_n, l_t)`, into `second`: with
/// `F_jl = 2F / (C^2 K_j^2 K_l^2) - 2 delta_jl F / (C K_j^3)`,
/// `d2d_i/dK_j dK_l = delta_ij (F_l / K_i^2 - 2 delta_il F / K_i^3) - F_jl / K_i + delta_il F_j / K_i^2`,
/// `d2d_i/dl_t dK_j = 1/(K_i C^2 K_j^2) - delta_ij/(C K_i^2)`, `d2d_i/dl_t2 = 0`.
fn series_length_second(pose: &ArmPose, i: usize, second: &mut DMatrix<f64>) {
    let n = second.nrows() - 1;
    let (force, axial) = (pose.series_force, pose.axial_stiffness());
    second.fill(0.0);
    if force <= 0.0 {
        return;
    }
    let compliance: f64 = axial.iter().map(|k| 1.0 / k).sum();
    let delta = |a: usize, b: usize| f64::from(u8::from(a == b));
    let force_by = |j: usize| force / (compliance * axial[j] * axial[j]);
    let force_by_by = |j: usize, l: usize| {
        2.0 * force / (compliance * compliance * axial[j] * axial[j] * axial[l] * axial[l])
            - 2.0 * delta(j, l) * force / (compliance * axial[j].powi(3))
    };
    let ki = axial[i];
    for j in 0..n {
        let tendon_by_axial = 1.0 / (ki * compliance * compliance * axial[j] * axial[j])
            - delta(i, j) / (compliance * ki * ki);
        second[(j, n)] = tendon_by_axial;
        second[(n, j)] = tendon_by_axial;
        for l in 0..n {
            second[(j, l)] = delta(i, j)
                * (force_by(l) / (ki * ki) - 2.0 * delta(i, l) * force / ki.powi(3))
                - force_by_by(j, l) / ki
                + delta(i, l) * force_by(j) / (ki * ki);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::jacobian::{position_jacobian, PositionJacobian};
    use super::*;
    use crate::loaded::Sensitivity;
    use crate::model::Model;
    use crate::test_support::{assert_free_and_limited, Rng};

    /// `dP/dtheta` (`3 x (N + 1)`, the tendon last) from the analytic Jacobian.
    fn jacobian(arm: &ArmGeometry, k: &[f64], l: f64, options: Model) -> DMatrix<f64> {
        position_jacobian(
            &Configuration::new(arm, k, l, options),
            &mut ArmPose::new(arm),
            &mut PositionJacobian::new(arm),
            true,
        )
        .unwrap()
    }

    fn random_arm(rng: &mut Rng, trial: usize) -> (ArmGeometry, Vec<f64>, f64) {
        let n = 1 + trial % 3;
        let m = [3, 4, 6, 8][trial % 4];
        let rest: Vec<f64> = (0..n).map(|_| rng.uniform(10.0, 40.0)).collect();
        let radius: Vec<f64> = (0..n).map(|_| rng.uniform(3.0, 20.0)).collect();
        let plate: Vec<f64> = radius.iter().map(|r| r * rng.uniform(1.0, 6.0)).collect();
        let mut arm = ArmGeometry::new(m, &rest, &radius, &plate).unwrap();
        if trial % 2 == 1 {
            let angles: Vec<f64> = (0..n * m)
                .map(|j| {
                    std::f64::consts::TAU * ((j % m) as f64 + rng.uniform(-0.3, 0.3)) / m as f64
                })
                .collect();
            let offsets: Vec<f64> = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let thickness: Vec<f64> = (0..n).map(|_| rng.uniform(0.0, 6.0)).collect();
            arm = arm
                .with_spring_angles(&angles, &offsets)
                .unwrap()
                .with_plate_thickness(&thickness)
                .unwrap();
        }
        let k: Vec<f64> = (0..n * m).map(|_| rng.uniform(0.3, 2.0)).collect();
        let tendon = rest.iter().sum::<f64>() * rng.uniform(0.3, 0.95);
        (arm, k, tendon)
    }

    /// The Hessian against central differences of the analytic Jacobian, in every stiffness and
    /// the tendon, free and on the plate limit, in the paper's model and the exact one; its
    /// gradient is the Jacobian.
    #[test]
    fn position_hessian_matches_central_differences_of_the_jacobian() {
        for (lengths, workspace) in [
            (LengthModel::Paper, Collisions::Project),
            (LengthModel::Paper, Collisions::None),
            (LengthModel::Exact, Collisions::Exact),
            (LengthModel::Exact, Collisions::None),
        ] {
            let options = Model::new(lengths, workspace).unwrap();
            let mut rng = Rng(31);
            let (mut free, mut limited) = (0, 0);
            for trial in 0..120 {
                let (arm, k, tendon) = random_arm(&mut rng, trial);
                let total = k.len() + 1;
                let mut pose = ArmPose::new(&arm);
                let mut scratch = HessianScratch::new(&arm).unwrap();
                let (mut pk, mut pl) = (vec![0.0; 3 * (total - 1)], [0.0; 3]);
                let (mut hkk, mut hkl, mut hll) = (
                    vec![0.0; 3 * (total - 1) * (total - 1)],
                    vec![0.0; 3 * (total - 1)],
                    [0.0; 3],
                );
                let out = HessianOut {
                    gradient: Sensitivity::new(&mut pk, &mut pl),
                    by_stiffness_stiffness: &mut hkk,
                    by_stiffness_tendon: &mut hkl,
                    by_tendon_tendon: &mut hll,
                };
                if position_hessian(
                    &Configuration::new(&arm, &k, tendon, options),
                    &mut pose,
                    &mut scratch,
                    out,
                )
                .is_err()
                    || pose.segments.iter().any(|s| s.s.norm() > 0.95)
                {
                    continue;
                }
                // Off the kinks where a limit switches on or off: FD would straddle them.
                let near_kink = pose.segments.iter().zip(arm.segments()).any(|(s, g)| {
                    let limit = g.max_inclination_sine(s.length);
                    !s.at_limit && s.s.norm() > limit * 0.999
                });
                let free_ratio_near_one = pose.segments.iter().enumerate().any(|(i, s)| {
                    let g = arm.segments()[i];
                    let free = (g.rest_length - s.length) / (2.0 * g.spring_radius)
                        * (inverse(&pose.sums[i].a) * pose.sums[i].b).norm();
                    s.at_limit && free < g.max_inclination_sine(s.length) * 1.001
                });
                if near_kink || free_ratio_near_one {
                    continue;
                }
                let n = total - 1;
                let base = jacobian(&arm, &k, tendon, options);
                for r in 0..3 {
                    for c in 0..n {
                        assert!(
                            (pk[r * n + c] - base[(r, c)]).abs()
                                <= 1e-12 * (1.0 + base[(r, c)].abs())
                        );
                    }
                    assert!((pl[r] - base[(r, n)]).abs() <= 1e-12 * (1.0 + base[(r, n)].abs()));
                }
                for column in 0..total {
                    let (up, down, h) = if column < n {
                        let h = 1e-6 * k[column];
                        let (mut up, mut down) = (k.clone(), k.clone());
                        up[column] += h;
                        down[column] -= h;
                        (
                            jacobian(&arm, &up, tendon, options),
                            jacobian(&arm, &down, tendon, options),
                            h,
                        )
                    } else {
                        let h = 1e-6 * tendon;
                        (
                            jacobian(&arm, &k, tendon + h, options),
                            jacobian(&arm, &k, tendon - h, options),
                            h,
                        )
                    };
                    let numeric = (up - down) / (2.0 * h);
                    let scale = numeric.amax().max(1e-9);
                    for r in 0..3 {
                        for row in 0..total {
                            let analytic = match (row < n, column < n) {
                                (true, true) => hkk[(r * n + row) * n + column],
                                (true, false) => hkl[r * n + row],
                                (false, true) => hkl[r * n + column],
                                (false, false) => hll[r],
                            };
                            assert!(
                                (analytic - numeric[(r, row)]).abs() <= 2e-6 * scale,
                                "{lengths:?} {workspace:?} trial {trial}: P_{r} by {row} and {column}: \
                                 {analytic} vs {}",
                                numeric[(r, row)]
                            );
                        }
                    }
                }
                if pose.segments.iter().any(|s| s.at_limit) {
                    limited += 1;
                } else {
                    free += 1;
                }
            }
            let mode = format!("{lengths:?} {workspace:?}");
            assert_free_and_limited(&mode, workspace, free, limited);
        }
    }

    /// A segment folded flat (plates smaller than half its length let it reach `|s| = 1`) has
    /// no second derivative: an error, never NaN (rounding made `1 - |s|^2` negative there).
    #[test]
    fn a_segment_folded_flat_is_an_error() {
        let arm = ArmGeometry::new(6, &[40.0], &[2.0], &[2.0]).unwrap();
        let k = [5.0, 0.1, 0.1, 0.1, 0.1, 0.1];
        let (mut pk, mut pl, mut hkk, mut hkl, mut hll) = (
            vec![0.0; 18],
            [0.0; 3],
            vec![0.0; 108],
            vec![0.0; 18],
            [0.0; 3],
        );
        let result = position_hessian(
            &Configuration::new(&arm, &k, 35.0, Model::paper()),
            &mut ArmPose::new(&arm),
            &mut HessianScratch::new(&arm).unwrap(),
            HessianOut {
                gradient: Sensitivity::new(&mut pk, &mut pl),
                by_stiffness_stiffness: &mut hkk,
                by_stiffness_tendon: &mut hkl,
                by_tendon_tendon: &mut hll,
            },
        );
        assert!(matches!(
            result,
            Err(Error::NotDifferentiable { segment: 1, .. })
        ));
    }
}
