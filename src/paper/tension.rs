//! The tendon force as the tension of the reported pose (the docs' physics page, "Tendon force"): in every
//! mode `F = -dE/dl_t` along that mode's own equilibrium path.
//!
//! Per segment at length `d` with bending `s(d, k)` as the workspace mode gives it, the segment
//! pulls back with `f = -dE/dd` (total, along `s(d)`), N. With `u = l0 - d`,
//! `r_v = u + 2R e_v.s` (spring `v`'s compression, Eq. 35) and Eq. 13's derivatives
//! `E_d = -sum k r`, `E_s = 2R sum k r e = H s + g` (`H = 4 R^2 A`):
//!
//! - `f = sum_v k_v r_v - E_s . s_d`; the last term vanishes where `s` is the free minimum
//!   (`E_s = 0`), and on the limit it is `sigma' E_s . n` (`n = s / |s|`) for both the paper's
//!   projection and the exact disc minimum.
//! - `kappa = -df/dd = K - 4R b.s_d + s_d.H s_d + E_s.s_dd`, with `E_s.s_dd = -mu (sigma'^2 -
//!   |s_d|^2)` on the exact disc's boundary and 0 otherwise (`s_dd = 0` for the free minimum
//!   and the projection `sigma(d) n(k)`).
//! - `df/dk_v = r_v + 2R b.s_kv - 2R r_v e_v.s_d - s_kv.H s_d - E_s.s_dkv`, with
//!   `E_s.s_dkv = (sigma'/sigma) E_s.s_kv` for the projection, `mu s_kv.s_d` on the disc.
//!
//! Paper lengths (Eq. 18) share the tendon's shortening by `dd_i/dl_t = w_i = 1/(K_i C)`, so
//! `F = sum_i w_i f_i`; exact lengths balance every segment, `f_i = F`.

use nalgebra::Vector2;

use super::real::{dot, squared, Real};
use super::ring::RingSums;
use super::segment::{bending_shortening, SegmentPose};
use crate::model::{Collisions, SegmentGeometry};

/// Spring compressions `r_v = l0 - |l_v|` (mm) are summed as `(sum k r, E_s)`.
fn compression_sums(
    geometry: &SegmentGeometry,
    ring: &[f64],
    directions: &[[f64; 2]],
    pose: &SegmentPose,
) -> (f64, Vector2<f64>) {
    let (s, shortening) = ([pose.s.x, pose.s.y], geometry.rest_length - pose.length);
    let mut sums = CompressionSums::new();
    for (&k, &e) in ring.iter().zip(directions) {
        sums.add(
            geometry,
            k,
            e,
            shortening + bending_shortening(geometry, e, s),
        );
    }
    let [gx, gy] = sums.gradient;
    (sums.pull, Vector2::new(gx, gy))
}

/// A segment's spring compressions summed as its pull `sum_v k_v r_v` (N) and Eq. 13's
/// gradient in `s`, `E_s = 2R sum_v k_v r_v e_v` (N mm).
pub(crate) struct CompressionSums<T> {
    pub pull: T,
    pub gradient: [T; 2],
}

impl<T: Real> CompressionSums<T> {
    /// No spring yet.
    #[inline(always)]
    pub(crate) fn new() -> Self {
        let zero = T::splat(0.0);
        CompressionSums {
            pull: zero,
            gradient: [zero; 2],
        }
    }

    /// A spring of stiffness `k` (N/mm) and direction `e`, compressed by `r` (`(l0 - d) + 2R e.s`, Eq. 35).
    #[inline(always)]
    pub(crate) fn add(&mut self, geometry: &SegmentGeometry, k: T, [ex, ey]: [f64; 2], r: T) {
        self.pull = self.pull + k * r;
        let weight = k * r * (2.0 * geometry.spring_radius);
        self.gradient = [
            self.gradient[0] + weight * ex,
            self.gradient[1] + weight * ey,
        ];
    }

    /// The pull of a segment held on the plate limit (Eq. 3) at bending `s` with `|s| = sigma
    /// > 0`: `f = sum k r - sigma' E_s . s / sigma`, `slope` the limit's `sigma'(d)`.
    #[inline(always)]
    pub(crate) fn on_limit(&self, slope: T, s: [T; 2], sigma: T) -> T {
        self.pull - slope * dot(self.gradient, s) / sigma
    }
}

/// The pull of a segment at its free minimum: `K_eff (l0 - d)` (N) from the ring's relaxed
/// axial stiffness and the segment's shortening -- written so, without the cancellation of
/// `sum k r` for a ring with a dominant spring.
#[inline(always)]
pub(crate) fn free_pull<T: Real>(relaxed: T, shortening: T) -> T {
    relaxed * shortening
}

/// A segment's share of the tendon force under the paper's lengths, `f_i dd_i/dl_t =
/// f_i / (K_i C)` (Eq. 18; `pull` is `f_i`, `compliance` is `C`).
#[inline(always)]
pub(crate) fn tension_share<T: Real>(pull: T, axial_stiffness: T, compliance: T) -> T {
    pull / (axial_stiffness * compliance)
}

/// `f = -dE/dd` (N) of one segment along its mode's path, at the pose `forward` solved.
pub fn axial_force(
    sums: &RingSums,
    geometry: &SegmentGeometry,
    ring: &[f64],
    directions: &[[f64; 2]],
    pose: &SegmentPose,
) -> f64 {
    let s = [pose.s.x, pose.s.y];
    let sigma = squared(s).sqrt();
    let shortening = geometry.rest_length - pose.length;
    if pose.at_limit && sigma > 0.0 {
        let mut compressions = CompressionSums::new();
        for (&k, &e) in ring.iter().zip(directions) {
            compressions.add(
                geometry,
                k,
                e,
                shortening + bending_shortening(geometry, e, s),
            );
        }
        compressions.on_limit(geometry.max_inclination_slope(pose.length), s, sigma)
    } else {
        free_pull(sums.effective_axial_stiffness(), shortening)
    }
}

/// One segment at its equilibrium, as the axial response needs it.
pub struct SegmentState<'a> {
    /// The ring's sums.
    pub sums: &'a RingSums,
    /// The segment's geometry.
    pub geometry: &'a SegmentGeometry,
    /// The ring's stiffness, N/mm, and its spring directions.
    pub ring: &'a [f64],
    /// Its spring directions.
    pub directions: &'a [[f64; 2]],
    /// Its equilibrium.
    pub pose: &'a SegmentPose,
    /// The collision model that produced the pose.
    pub workspace: Collisions,
}

/// One segment's axial behaviour for the Jacobian: `f` (N), `kappa = -df/dd` (N/mm), and
/// `df/dk_v` at fixed length written into `force_by_stiffness` (N per N/mm). `bending_by_stiffness`
/// (`s_kv`) and `bending_by_length` (`s_d`) are the mode's bending derivatives.
pub fn axial_response(
    state: &SegmentState<'_>,
    bending_by_stiffness: &[Vector2<f64>],
    bending_by_length: Vector2<f64>,
    force_by_stiffness: &mut [f64],
) -> (f64, f64) {
    let SegmentState {
        sums,
        geometry,
        ring,
        directions,
        pose,
        workspace,
    } = *state;
    let two_r = 2.0 * geometry.spring_radius;
    let u = geometry.rest_length - pose.length;
    let (pull, gradient) = compression_sums(geometry, ring, directions, pose);
    let s_d = bending_by_length;
    let h = sums.a * (two_r * two_r);
    let h_s_d = h * s_d;
    let sigma = pose.s.norm();
    let limited = pose.at_limit && sigma > 0.0 && workspace != Collisions::None;
    let slope = geometry.max_inclination_slope(pose.length);
    // The disc multiplier from E_s = -mu s (0 off the exact disc's boundary).
    let mu = if limited && workspace == Collisions::Exact {
        (-gradient.dot(&pose.s) / (sigma * sigma)).max(0.0)
    } else {
        0.0
    };
    let force = if limited {
        pull - gradient.dot(&s_d)
    } else {
        free_pull(sums.effective_axial_stiffness(), u) // as in `axial_force`
    };
    let curvature_term = if mu > 0.0 {
        -mu * (slope * slope - s_d.norm_squared())
    } else {
        0.0
    };
    let stiffness = sums.total - 2.0 * two_r * sums.b.dot(&s_d) + s_d.dot(&h_s_d) + curvature_term;
    for ((slot, s_k), &[ex, ey]) in force_by_stiffness
        .iter_mut()
        .zip(bending_by_stiffness)
        .zip(directions)
    {
        let r = u + bending_shortening(geometry, [ex, ey], [pose.s.x, pose.s.y]);
        let mixed = match (limited, workspace) {
            (true, Collisions::Project) => slope / sigma * gradient.dot(s_k),
            (true, Collisions::Exact) => mu * s_k.dot(&s_d),
            _ => 0.0,
        };
        *slot = r + two_r * sums.b.dot(s_k)
            - two_r * r * (ex * s_d.x + ey * s_d.y)
            - s_k.dot(&h_s_d)
            - mixed;
    }
    (force, stiffness)
}
