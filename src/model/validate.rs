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

/// Every one of `values` finite, or the error naming `argument` at the first that is not,
/// as `location(index)` says where (built only for the error), with what is `allowed`.
pub(crate) fn check_finite<'v>(
    argument: &'static str,
    values: impl IntoIterator<Item = &'v f64>,
    location: impl Fn(usize) -> String,
    allowed: &str,
) -> Result<()> {
    match values
        .into_iter()
        .enumerate()
        .find(|(_, value)| !value.is_finite())
    {
        Some((index, &value)) => Err(Error::invalid(argument, location(index), value, allowed)),
        None => Ok(()),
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
///
/// ```
/// use stiffarm::model::validate::check_bounds;
/// // Two rings of three springs; a spring's bounds may coincide (it is held fixed).
/// assert!(check_bounds(3, &[0.1; 6], &[2.0, 2.0, 0.1, 2.0, 2.0, 2.0]).is_ok());
/// let error = check_bounds(3, &[0.1; 6], &[2.0, 2.0, 2.0, 0.05, 2.0, 2.0]).unwrap_err();
/// assert_eq!(
///     error.to_string(),
///     "k_max at segment 2, spring 1: got 0.05, allowed: finite and >= k_min (0.1 N/mm)"
/// );
/// ```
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ArmGeometry;

    /// The argument an error blames and, for a single bad value, where and what is allowed.
    fn blamed(result: Result<()>) -> (&'static str, String, String) {
        match result.expect_err("refused") {
            Error::InvalidValue {
                argument,
                location,
                allowed,
                ..
            } => (argument, location, allowed),
            Error::InvalidArgument { argument, message }
            | Error::InvalidOption { argument, message } => (argument, String::new(), message),
            other => panic!("not an argument's error: {other:?}"),
        }
    }

    /// The awkward values every numeric check must refuse, whatever its range.
    const NOT_FINITE: [f64; 3] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];

    /// `[1e-100, 1e100]` is closed: both ends pass, their floating-point neighbours outside do
    /// not, nor do zero, negatives and non-finite values; the error names the argument, the
    /// location it was given and the range in words.
    #[test]
    fn stiffness_range_is_closed_at_both_ends() {
        let (lo, hi) = STIFFNESS_RANGE;
        for value in [lo, hi, 1.0] {
            assert!(
                check_stiffness("stiffness", String::new(), value).is_ok(),
                "{value}"
            );
        }
        let below = f64::from_bits(lo.to_bits() - 1);
        let above = f64::from_bits(hi.to_bits() + 1);
        assert!(below < lo && above > hi);
        for value in [below, above, 0.0, -0.0, -1.0, -lo]
            .into_iter()
            .chain(NOT_FINITE)
        {
            let (argument, location, allowed) = blamed(check_stiffness(
                "k_min",
                "segment 2, spring 5".into(),
                value,
            ));
            assert_eq!(argument, "k_min", "{value}");
            assert_eq!(location, "segment 2, spring 5");
            assert_eq!(allowed, STIFFNESS_ALLOWED);
        }
        // The message a user reads: the argument, where, the value and the range.
        let text = check_stiffness("k_max", "segment 1, spring 3".into(), f64::NAN)
            .unwrap_err()
            .to_string();
        assert_eq!(
            text,
            "k_max at segment 1, spring 3: got NaN, allowed: finite, within [1e-100, 1e100] N/mm"
        );
    }

    /// `> 0` is open at 0 and `>= 0` closed there; both refuse what is not finite and name the
    /// segment (1-based) of a per-segment value.
    #[test]
    fn positive_is_open_and_non_negative_closed_at_zero() {
        for value in [f64::MIN_POSITIVE, 1e-300, 1.0, f64::MAX] {
            assert!(check_positive("rest_length", 0, value).is_ok(), "{value}");
            assert!(
                check_finite_positive("gain", value, "> 0").is_ok(),
                "{value}"
            );
        }
        for value in [0.0, -0.0, -f64::MIN_POSITIVE, -1.0]
            .into_iter()
            .chain(NOT_FINITE)
        {
            let (argument, location, allowed) = blamed(check_positive("plate_radius", 2, value));
            assert_eq!((argument, location.as_str()), ("plate_radius", "segment 3"));
            assert_eq!(allowed, "finite and > 0 mm");
            let (argument, location, allowed) =
                blamed(check_finite_positive("gain", value, "finite and > 0"));
            assert_eq!((argument, location.as_str()), ("gain", ""));
            assert_eq!(allowed, "finite and > 0");
        }
        for value in [0.0, -0.0, f64::MIN_POSITIVE, 5.0] {
            assert!(check_finite_non_negative("plate_mass", "", value, ">= 0").is_ok());
        }
        for value in [-f64::MIN_POSITIVE, -1.0].into_iter().chain(NOT_FINITE) {
            let (argument, location, allowed) = blamed(check_finite_non_negative(
                "uniformity",
                "here",
                value,
                "finite and >= 0 (1/s)",
            ));
            assert_eq!((argument, location.as_str()), ("uniformity", "here"));
            assert_eq!(allowed, "finite and >= 0 (1/s)");
        }
        // Per segment: the first bad one is named, with the unit.
        let (argument, location, allowed) = blamed(check_each_non_negative(
            "plate_thickness",
            &[1.0, 0.0, -2.0, f64::NAN],
            "mm",
        ));
        assert_eq!(
            (argument, location.as_str()),
            ("plate_thickness", "segment 3")
        );
        assert_eq!(allowed, "finite and >= 0 mm");
    }

    /// Bounds: `k_min <= k_max` with equality allowed, each within the stiffness range, and the
    /// widest ratio `MAX_BOUND_RATIO` itself allowed, not beyond it; the spring is named
    /// segment by segment.
    #[test]
    fn bounds_are_ordered_in_range_and_within_the_ratio() {
        assert!(check_bounds(3, &[1.0, 1.0, 2.0], &[1.0, 3.0, 2.0]).is_ok());
        assert!(check_bounds(2, &[1.0, 1.0], &[MAX_BOUND_RATIO, 1.0]).is_ok());
        let widest = f64::from_bits(MAX_BOUND_RATIO.to_bits() + 1);
        let (argument, location, allowed) = blamed(check_bounds(2, &[1.0, 1.0], &[1.0, widest]));
        assert_eq!(
            (argument, location.as_str()),
            ("k_max", "segment 1, spring 2")
        );
        assert!(allowed.contains("at most 1e8 times"), "{allowed}");
        // k_max below k_min, at the fourth spring of three per ring: segment 2, spring 1.
        let (argument, location, allowed) =
            blamed(check_bounds(3, &[1.0; 4], &[2.0, 2.0, 2.0, 0.5]));
        assert_eq!(
            (argument, location.as_str()),
            ("k_max", "segment 2, spring 1")
        );
        assert!(allowed.contains(">= k_min (1 N/mm)"), "{allowed}");
        for bad in [0.0, -1.0, 1e-101].into_iter().chain(NOT_FINITE) {
            let (argument, location, _) = blamed(check_bounds(2, &[1.0, bad], &[2.0, 2.0]));
            assert_eq!(
                (argument, location.as_str()),
                ("k_min", "segment 1, spring 2")
            );
            let (argument, _, _) = blamed(check_bounds(2, &[1.0, 1.0], &[bad, 2.0]));
            assert_eq!(argument, "k_max", "{bad}");
        }
        assert_eq!(spring_label(7, 6), "segment 2, spring 2");
        assert_eq!(spring_label(0, 3), "segment 1, spring 1");
    }

    /// Counts: `1..=MAX_SEGMENTS` segments and `3..=MAX_SPRINGS` springs per ring, both ends
    /// included, one beyond refused with the argument and the allowed range named.
    #[test]
    fn counts_beyond_the_limits_are_refused() {
        for n in [1, 2, MAX_SEGMENTS as i64] {
            assert_eq!(check_segment_count(n).unwrap(), n as usize);
        }
        for n in [0, -1, MAX_SEGMENTS as i64 + 1, i64::MAX, i64::MIN] {
            let (argument, _, message) = blamed(check_segment_count(n).map(|_| ()));
            assert_eq!(argument, "n_segments", "{n}");
            assert!(message.contains(&format!("got {n}")), "{message}");
            assert!(message.contains("from 1 to 4096"), "{message}");
        }
        let arm = |springs: usize, segments: usize| {
            ArmGeometry::new(
                springs,
                &vec![30.0; segments],
                &vec![10.0; segments],
                &vec![20.0; segments],
            )
            .map(|_| ())
        };
        assert!(arm(3, 1).is_ok());
        assert!(arm(MAX_SPRINGS, 1).is_ok());
        assert!(arm(6, MAX_SEGMENTS).is_ok());
        for springs in [0, 2, MAX_SPRINGS + 1] {
            let (argument, _, message) = blamed(arm(springs, 1));
            assert_eq!(argument, "n_springs");
            assert!(
                message.contains("from 3") && message.contains("4096"),
                "{message}"
            );
        }
        for segments in [0, MAX_SEGMENTS + 1] {
            assert_eq!(blamed(arm(6, segments)).0, "n_segments", "{segments}");
        }
    }

    /// One value broadcasts, one per segment passes through, any other count is refused with
    /// the argument, the count given and the counts allowed.
    #[test]
    fn per_segment_values_are_one_or_one_each() {
        assert_eq!(
            per_segment("plate_radius", &[2.0], 3).unwrap(),
            vec![2.0; 3]
        );
        assert_eq!(
            per_segment("plate_radius", &[1.0, 2.0], 2).unwrap(),
            vec![1.0, 2.0]
        );
        let (argument, _, message) = blamed(per_segment("plate_radius", &[1.0; 2], 3).map(|_| ()));
        assert_eq!(argument, "plate_radius");
        assert!(
            message.contains("got 2 values") && message.contains("(3,)"),
            "{message}"
        );
        assert_eq!(
            one_or_each("spring_law", &[7], 4, "one law").unwrap(),
            vec![7; 4]
        );
        let (argument, _, message) =
            blamed(one_or_each("spring_law", &[1, 2], 3, "one law").map(|_| ()));
        assert_eq!(argument, "spring_law");
        assert_eq!(
            message,
            "got 2 values, expected one law, or one per segment (3)"
        );
        assert!(one_or_each::<u8>("plate_mass", &[], 2, "one value").is_err());
    }

    /// An option's text is one of its names; otherwise the error names the argument and every
    /// name allowed, in order.
    #[test]
    fn choices_are_named_in_order() {
        let names = |choice: u8| ["qp", "pinv", "lyapunov"][choice as usize];
        assert_eq!(
            parse_choice("method", "pinv", &[0, 1, 2], names).unwrap(),
            1
        );
        let (argument, _, message) =
            blamed(parse_choice("method", "QP", &[0, 1, 2], names).map(|_| ()));
        assert_eq!(argument, "method");
        assert_eq!(message, "got 'QP', allowed: 'qp', 'pinv', 'lyapunov'");
    }

    /// A ring's angles: finite, at least `MIN_SPRING_SEPARATION` apart modulo `2 pi` (closer
    /// is refused, that far is not), and not (nearly) on one line through the centre.
    #[test]
    fn rings_are_finite_distinct_and_spread() {
        let third = std::f64::consts::TAU / 3.0;
        assert!(check_ring(&[0.0, third, 2.0 * third], 0, true).is_ok());
        let (argument, location, allowed) = blamed(check_ring(&[0.0, f64::NAN, 1.0], 1, false));
        assert_eq!(argument, "spring_angles");
        assert_eq!(location, "segment 2, spring 2");
        assert_eq!(allowed, "finite (rad)");
        assert_eq!(
            blamed(check_ring(&[0.0, 1.0, f64::INFINITY], 0, true)).1,
            "spring 3"
        );
        // Separation: 2e-9 rad apart is two springs, 0.5e-9 one spring counted twice, and
        // 2 pi apart is the same angle.
        let spread = |gap: f64| check_ring(&[0.0, gap, third, 2.0 * third], 0, true);
        assert!(spread(2.0 * MIN_SPRING_SEPARATION).is_ok());
        let (_, _, message) = blamed(spread(0.5 * MIN_SPRING_SEPARATION));
        assert!(
            message.contains("springs 1 and 2 sit at the same angle"),
            "{message}"
        );
        let (_, _, message) = blamed(check_ring(&[third, 0.0, std::f64::consts::TAU], 4, false));
        assert!(
            message.contains("segment 5, spring 2: springs 2 and 3"),
            "{message}"
        );
        // Nearly on the x axis: sum e e^T has condition ~3 / eps^2.
        let line = |eps: f64| check_ring(&[0.0, std::f64::consts::PI, eps], 0, true);
        assert!(line(1e-3).is_ok());
        let (argument, _, message) = blamed(line(1e-6));
        assert_eq!(argument, "spring_angles");
        assert!(message.contains("condition number <= 1e10"), "{message}");
    }
}
