//! The one validation module of the core: every input's allowed range, checked once, with a
//! message naming the argument, where in a configuration, and what is allowed.

use crate::error::{Error, Result};

/// Stiffness values the library accepts, N/mm: positive, and far enough from the ends of the
/// floating-point range that products of two of them (as in `det A`) neither underflow nor
/// overflow. Real springs sit many orders of magnitude inside.
pub const STIFFNESS_RANGE: (f64, f64) = (1e-100, 1e100);

/// The most springs per ring and segments per arm (far beyond any hardware; the bounds keep
/// absurd requests from exhausting memory).
pub const MAX_SPRINGS: usize = 4096;
/// The most segments per arm.
pub const MAX_SEGMENTS: usize = 4096;

/// The allowed range of a stiffness, in words.
pub const STIFFNESS_ALLOWED: &str = "finite, within [1e-100, 1e100] N/mm";

/// Check one stiffness value (N/mm) against [`STIFFNESS_RANGE`].
pub fn check_stiffness(argument: &'static str, location: String, value: f64) -> Result<()> {
    if value.is_finite() && value >= STIFFNESS_RANGE.0 && value <= STIFFNESS_RANGE.1 {
        Ok(())
    } else {
        Err(Error::invalid(argument, location, value, STIFFNESS_ALLOWED))
    }
}

/// The smallest angular separation (rad) two springs of one ring may have: closer, they are one
/// spring counted twice.
const MIN_SPRING_SEPARATION: f64 = 1e-9;

/// The largest condition number of a ring's unit-stiffness `sum e e^T`: stiffness can only make
/// `A` worse, and the forward solve refuses `cond(A) > 1e13`.
const MAX_RING_CONDITION: f64 = 1e10;

pub(crate) fn check_positive(argument: &'static str, segment: usize, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(
            argument,
            format!("segment {}", segment + 1),
            value,
            "finite and > 0 mm",
        ))
    }
}

pub(crate) fn count_error(argument: &'static str, got: usize, expected: &str) -> Error {
    Error::InvalidArgument {
        argument,
        message: format!("got {got} values, expected {expected}"),
    }
}

/// A value that must be finite and `>= 0` (a plate's thickness or mass, a rate), or the error
/// naming `argument` at `location` with what is `allowed`.
pub(crate) fn check_finite_non_negative(
    argument: &'static str,
    location: impl Into<String>,
    value: f64,
    allowed: &str,
) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(argument, location, value, allowed))
    }
}

/// `values` given as `one` for every segment or one per segment, as `n_segments` values (the
/// error names `argument` and both counts).
pub(crate) fn one_or_each<T: Clone>(
    argument: &'static str,
    values: &[T],
    n_segments: usize,
    one: &str,
) -> Result<Vec<T>> {
    match values.len() {
        1 => Ok(vec![values[0].clone(); n_segments]),
        count if count == n_segments => Ok(values.to_vec()),
        count => Err(count_error(
            argument,
            count,
            &format!("{one}, or one per segment ({n_segments})"),
        )),
    }
}

/// Every segment's value of `argument` finite and `>= 0` (in `unit`).
pub(crate) fn check_each_non_negative(
    argument: &'static str,
    values: &[f64],
    unit: &str,
) -> Result<()> {
    for (i, &value) in values.iter().enumerate() {
        check_finite_non_negative(
            argument,
            format!("segment {}", i + 1),
            value,
            &format!("finite and >= 0 {unit}"),
        )?;
    }
    Ok(())
}

/// The choice named `text` (as Python spells it) among `choices`, or the error naming
/// `argument` and every name allowed, in the order given.
pub(crate) fn parse_choice<T: Copy>(
    argument: &'static str,
    text: &str,
    choices: &[T],
    name: impl Fn(T) -> &'static str,
) -> Result<T> {
    choices
        .iter()
        .copied()
        .find(|&choice| name(choice) == text)
        .ok_or_else(|| {
            let allowed: Vec<String> = choices
                .iter()
                .map(|&choice| format!("'{}'", name(choice)))
                .collect();
            Error::InvalidOption {
                argument,
                message: format!("got '{text}', allowed: {}", allowed.join(", ")),
            }
        })
}

/// An option's names as Python spells them, written once: `name()` and `FromStr` for the enum
/// `$option`, refusing any other text with an error that names `$argument` and lists the
/// names in the order given.
macro_rules! named_options {
    ($option:ident, $argument:literal, { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $option {
            /// The name Python uses.
            pub fn name(self) -> &'static str {
                match self {
                    $($option::$variant => $name),+
                }
            }
        }

        impl std::str::FromStr for $option {
            type Err = $crate::error::Error;
            fn from_str(text: &str) -> $crate::error::Result<Self> {
                $crate::model::validate::parse_choice(
                    $argument,
                    text,
                    &[$($option::$variant),+],
                    $option::name,
                )
            }
        }
    };
}
pub(crate) use named_options;

pub(crate) fn check_finite_positive(
    argument: &'static str,
    value: f64,
    allowed: &str,
) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(Error::invalid(argument, "", value, allowed))
    }
}

/// Spring label for messages.
pub(crate) fn spring_label(index: usize, n_springs: usize) -> String {
    format!(
        "segment {}, spring {}",
        index / n_springs + 1,
        index % n_springs + 1
    )
}

/// Validate one ring's angles (rad). `shared`: the same row serves every segment (messages then
/// name no segment).
pub(crate) fn check_ring(ring: &[f64], segment: usize, shared: bool) -> Result<()> {
    let place = |v: usize| {
        if shared {
            format!("spring {}", v + 1)
        } else {
            format!("segment {}, spring {}", segment + 1, v + 1)
        }
    };
    for (v, &angle) in ring.iter().enumerate() {
        if !angle.is_finite() {
            return Err(Error::invalid(
                "spring_angles",
                place(v),
                angle,
                "finite (rad)",
            ));
        }
    }
    let mut wrapped: Vec<(f64, usize)> = ring
        .iter()
        .enumerate()
        .map(|(v, a)| (a.rem_euclid(std::f64::consts::TAU), v))
        .collect();
    wrapped.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (index, &(angle, v)) in wrapped.iter().enumerate() {
        let (next, w) = wrapped[(index + 1) % wrapped.len()];
        let gap = (next - angle).rem_euclid(std::f64::consts::TAU);
        if gap < MIN_SPRING_SEPARATION {
            return Err(Error::InvalidArgument {
                argument: "spring_angles",
                message: format!(
                    "at {}: springs {} and {} sit at the same angle modulo 2 pi ({} rad); \
                     allowed: distinct angles",
                    place(v.min(w)),
                    v.min(w) + 1,
                    v.max(w) + 1,
                    angle
                ),
            });
        }
    }
    // Distinct angles on >= 3 springs cannot all lie on one line through the centre, but they
    // can come close: then A (Eq. 15) is near-singular for every stiffness. Measured on the
    // unit-stiffness ring, sum e e^T.
    let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
    for &angle in ring {
        let (s, c) = angle.sin_cos();
        xx += c * c;
        xy += c * s;
        yy += s * s;
    }
    let trace = xx + yy;
    let gap = ((xx - yy) * (xx - yy) + 4.0 * xy * xy).sqrt();
    let condition = (trace + gap) / (trace - gap).max(f64::MIN_POSITIVE);
    if condition > MAX_RING_CONDITION {
        return Err(Error::InvalidArgument {
            argument: "spring_angles",
            message: format!(
                "{}the springs lie (nearly) on one line through the centre (sum e e^T has \
                 condition number {condition:.3e}), which leaves the plate almost no stiffness \
                 against bending across that line; allowed: condition number <= 1e10",
                if shared {
                    String::new()
                } else {
                    format!("at segment {}: ", segment + 1)
                }
            ),
        });
    }
    Ok(())
}

/// The widest stiffness box the solvers take, `k_max / k_min` over all springs: the
/// interior-point QPs of the controller and the inverse problems resolve about eight orders of
/// magnitude in double precision.
pub const MAX_BOUND_RATIO: f64 = 1e8;

/// Per-spring stiffness bounds (N/mm), one value each per spring of the arm, segment-major:
/// every bound within the accepted stiffness range, `k_min <= k_max`, and all of them within
/// [`MAX_BOUND_RATIO`] of each other.
pub fn check_bounds(n_springs: usize, lower: &[f64], upper: &[f64]) -> Result<()> {
    for (i, (&lo, &hi)) in lower.iter().zip(upper).enumerate() {
        check_stiffness("k_min", spring_label(i, n_springs), lo)?;
        check_stiffness("k_max", spring_label(i, n_springs), hi)?;
        if hi < lo {
            return Err(Error::invalid(
                "k_max",
                spring_label(i, n_springs),
                hi,
                format!("finite and >= k_min ({lo} N/mm)"),
            ));
        }
    }
    let smallest = lower.iter().copied().fold(f64::INFINITY, f64::min);
    // The first of the largest upper bounds, to name it.
    let first_largest = upper
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)));
    if let Some((i, &largest)) = first_largest {
        if largest > MAX_BOUND_RATIO * smallest {
            return Err(Error::invalid(
                "k_max",
                spring_label(i, n_springs),
                largest,
                format!(
                    "at most {MAX_BOUND_RATIO:e} times the smallest k_min ({smallest:e} N/mm): \
                     the solvers resolve eight orders of magnitude of stiffness"
                ),
            ));
        }
    }
    Ok(())
}

/// The number of segments of an arm: `1..=MAX_SEGMENTS`.
pub fn check_segment_count(n_segments: i64) -> Result<usize> {
    usize::try_from(n_segments)
        .ok()
        .filter(|n| (1..=MAX_SEGMENTS).contains(n))
        .ok_or_else(|| Error::InvalidArgument {
            argument: "n_segments",
            message: format!("got {n_segments}, allowed: an integer from 1 to {MAX_SEGMENTS}"),
        })
}

/// A per-segment value given as one value for every segment or one per segment, as `n_segments`
/// values.
pub fn per_segment(argument: &'static str, values: &[f64], n_segments: usize) -> Result<Vec<f64>> {
    match values.len() {
        1 => Ok(vec![values[0]; n_segments]),
        n if n == n_segments => Ok(values.to_vec()),
        n => Err(Error::InvalidArgument {
            argument,
            message: format!(
                "expected a scalar or one value per segment (shape ({n_segments},)), got {n} \
                 values"
            ),
        }),
    }
}
