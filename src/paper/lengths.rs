//! Segment lengths under the tendon: the paper's springs in series (Eq. 17-18).

use super::real::Real;
use crate::error::{Error, Result};

/// Springs in series (Eq. 18) under a tendon of length `l_t` (mm): writes each segment's length
/// `d_i = l0_i - F / K_i` into `lengths` and returns the tendon force
/// `F = (sum l0_i - l_t) / sum 1/K_i` (N). A tendon at least as long as the relaxed arm is slack:
/// every `d_i = l0_i` and `F = 0` (a tendon pulls, never pushes).
///
/// `axial_stiffness[i]` is `K_i` (N/mm, positive). A tendon too short for every `d_i > 0` is
/// [`Error::TendonTooShort`], naming the shortest admissible length.
#[inline]
// The arithmetic is the generic `series_*` below, which the four-lane forward shares.
pub fn springs_in_series(
    rest_lengths: impl Iterator<Item = f64> + Clone,
    axial_stiffness: &[f64],
    tendon_length: f64,
    lengths: &mut [f64],
) -> Result<f64> {
    if !tendon_admissible(tendon_length) {
        return Err(Error::invalid(
            "tendon_length",
            "",
            tendon_length,
            "finite and > 0 mm",
        ));
    }
    let rest_total: f64 = rest_lengths.clone().sum();
    let compliance = series_compliance(axial_stiffness.iter().copied());
    let force = series_force(rest_total, compliance, tendon_length);
    let mut shortest_ok = true;
    for ((length, rest), &k) in lengths
        .iter_mut()
        .zip(rest_lengths.clone())
        .zip(axial_stiffness)
    {
        *length = series_length(rest, force, k);
        shortest_ok &= *length > 0.0;
    }
    if !shortest_ok {
        return Err(Error::TendonTooShort {
            tendon_length,
            minimum: shortest_tendon(rest_lengths, axial_stiffness),
        });
    }
    Ok(force)
}

/// Whether Eq. 18 takes this tendon length (mm): finite and positive.
#[inline(always)]
pub(crate) fn tendon_admissible<T: Real>(tendon_length: T) -> T::Mask {
    tendon_length.is_finite() & tendon_length.gt(T::splat(0.0))
}

/// Whether an axial stiffness (N/mm) can be put in series: positive and finite (a ring's
/// `K_eff` can round to zero or below, or overflow, for extreme stiffness ratios).
#[inline(always)]
pub(crate) fn axial_admissible<T: Real>(stiffness: T) -> T::Mask {
    stiffness.gt(T::splat(0.0)) & stiffness.is_finite()
}

/// The series compliance `C = sum_i 1/K_i` (Eq. 18), mm/N.
#[inline(always)]
pub(crate) fn series_compliance<T: Real>(axial_stiffness: impl Iterator<Item = T>) -> T {
    T::sum(axial_stiffness.map(|k| T::splat(1.0) / k))
}

/// The springs-in-series force `F = (sum l0 - l_t) / C` (Eq. 18), N, zero for a slack tendon
/// (a tendon pulls, never pushes). `rest_total` is `sum l0` (mm).
#[inline(always)]
pub(crate) fn series_force<T: Real>(rest_total: f64, compliance: T, tendon_length: T) -> T {
    ((T::splat(rest_total) - tendon_length) / compliance).max(T::splat(0.0))
}

/// A segment's length under the series force: `d_i = l0_i - F / K_i` (Eq. 18), mm.
#[inline(always)]
pub(crate) fn series_length<T: Real>(rest_length: f64, force: T, axial_stiffness: T) -> T {
    T::splat(rest_length) - force / axial_stiffness
}

/// The tendon length (mm) at which Eq. 18 first drives a segment length to zero:
/// `d_i > 0` for all `i` iff `F < min_i l0_i K_i`, i.e. `l_t > sum l0 - min_i(l0_i K_i) sum 1/K`.
pub fn shortest_tendon(
    rest_lengths: impl Iterator<Item = f64> + Clone,
    axial_stiffness: &[f64],
) -> f64 {
    let rest_total: f64 = rest_lengths.clone().sum();
    let compliance: f64 = axial_stiffness.iter().map(|k| 1.0 / k).sum();
    let max_force = rest_lengths
        .zip(axial_stiffness)
        .map(|(rest, k)| rest * k)
        .fold(f64::INFINITY, f64::min);
    // Below a few rounding units of the rest length, d = l0 - F/K cannot resolve a length.
    (rest_total - max_force * compliance).max(4.0 * f64::EPSILON * rest_total)
}

/// Derivatives of the springs-in-series lengths (Eq. 18) at tendon force `force` (N):
/// `lengths_by_stiffness[i * n + j] = d d_i / d K_j` (mm per N/mm) and
/// `lengths_by_tendon[i] = d d_i / d l_t` (dimensionless). A slack tendon (`force == 0`) gives
/// zeros: the lengths sit at their rest values whatever the stiffness or tendon.
///
/// From `d_i = l0_i - F / K_i`, `F = (sum l0 - l_t) / C`, `C = sum_j 1/K_j`:
/// `dF/dK_j = F / (C K_j^2)`, `dF/dl_t = -1/C`.
pub fn springs_in_series_derivatives(
    axial_stiffness: &[f64],
    force: f64,
    lengths_by_stiffness: &mut [f64],
    lengths_by_tendon: &mut [f64],
) {
    let n = axial_stiffness.len();
    if force <= 0.0 {
        lengths_by_stiffness.fill(0.0);
        lengths_by_tendon.fill(0.0);
        return;
    }
    let compliance: f64 = axial_stiffness.iter().map(|k| 1.0 / k).sum();
    for (i, &ki) in axial_stiffness.iter().enumerate() {
        lengths_by_tendon[i] = 1.0 / (compliance * ki);
        for (j, &kj) in axial_stiffness.iter().enumerate() {
            let direct = if i == j { force / (ki * ki) } else { 0.0 };
            lengths_by_stiffness[i * n + j] = direct - force / (compliance * ki * kj * kj);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq18_lengths_sum_to_the_tendon_and_share_one_force() {
        let rest = [31.0, 31.0, 31.0];
        let k = [6.44, 12.25, 7.9];
        let mut d = [0.0; 3];
        let force = springs_in_series(rest.iter().copied(), &k, 40.0, &mut d).unwrap();
        assert!((d.iter().sum::<f64>() - 40.0).abs() < 1e-12);
        for i in 0..3 {
            assert!((k[i] * (rest[i] - d[i]) - force).abs() < 1e-10);
        }
        // Eq. 18 as the paper writes it.
        let inv_sum: f64 = k.iter().map(|v| 1.0 / v).sum();
        for i in 0..3 {
            let paper = 31.0 - ((3.0 * 31.0 - 40.0) / k[i]) / inv_sum;
            assert!((paper - d[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn eq18_derivatives_match_finite_differences() {
        let rest = [31.0, 25.0, 28.0];
        let k = [6.44, 12.25, 7.9];
        let tendon = 45.0;
        let mut d = [0.0; 3];
        let force = springs_in_series(rest.iter().copied(), &k, tendon, &mut d).unwrap();
        let (mut by_k, mut by_l) = ([0.0; 9], [0.0; 3]);
        springs_in_series_derivatives(&k, force, &mut by_k, &mut by_l);
        let lengths_at = |k: &[f64], l: f64| {
            let mut out = [0.0; 3];
            springs_in_series(rest.iter().copied(), k, l, &mut out).unwrap();
            out
        };
        let h = 1e-6;
        for j in 0..3 {
            let (mut up, mut down) = (k, k);
            up[j] += h;
            down[j] -= h;
            let (a, b) = (lengths_at(&up, tendon), lengths_at(&down, tendon));
            for i in 0..3 {
                assert!(((a[i] - b[i]) / (2.0 * h) - by_k[i * 3 + j]).abs() < 1e-7);
            }
        }
        let (a, b) = (lengths_at(&k, tendon + h), lengths_at(&k, tendon - h));
        for i in 0..3 {
            assert!(((a[i] - b[i]) / (2.0 * h) - by_l[i]).abs() < 1e-8);
        }
        // Lengths always sum to the tendon: the tendon derivatives sum to 1, the others to 0.
        assert!((by_l.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn slack_tendon_rests_straight() {
        let mut d = [0.0; 2];
        let force = springs_in_series([10.0, 12.0].into_iter(), &[1.0, 2.0], 30.0, &mut d).unwrap();
        assert_eq!(force, 0.0);
        assert_eq!(d, [10.0, 12.0]);
    }

    #[test]
    fn too_short_names_the_minimum() {
        let rest = [31.0, 31.0];
        let k = [1.0, 3.0];
        let minimum = shortest_tendon(rest.iter().copied(), &k);
        // At the minimum the softer segment is at zero length.
        let mut d = [0.0; 2];
        springs_in_series(rest.iter().copied(), &k, minimum * 1.0001, &mut d).unwrap();
        assert!(d[0] > 0.0 && d[0] < 0.01);
        let err = springs_in_series(rest.iter().copied(), &k, minimum * 0.99, &mut d).unwrap_err();
        assert!(
            matches!(err, Error::TendonTooShort { minimum: m, .. } if (m - minimum).abs() < 1e-12)
        );
        assert!(springs_in_series(rest.iter().copied(), &k, 0.0, &mut d).is_err());
        assert!(springs_in_series(rest.iter().copied(), &k, f64::NAN, &mut d).is_err());
    }
}
