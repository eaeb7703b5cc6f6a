//! The one error type of the core. The binding layer maps it to Python exceptions in one place.

use std::fmt;

/// Everything that can go wrong in the core. Messages name the argument and the allowed range.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A value outside its allowed range (NaN and infinity included).
    InvalidValue {
        /// Argument name as the user spells it (`stiffness`, `tendon_length`, ...).
        argument: &'static str,
        /// Where inside one configuration, e.g. `segment 2, spring 4`; empty for a scalar.
        location: String,
        /// The value given.
        value: f64,
        /// The allowed range in words, with units.
        allowed: String,
    },
    /// A malformed argument that is not a single bad value (shape, count).
    InvalidArgument {
        /// The argument.
        argument: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// An unknown model option, or options that do not combine.
    InvalidOption {
        /// The option.
        argument: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The tendon is shorter than the springs-in-series lengths (Eq. 18) admit.
    TendonTooShort {
        /// The tendon length given, mm.
        tendon_length: f64,
        /// Every segment length stays positive only for tendons longer than this, mm.
        minimum: f64,
    },
    /// With `workspace="none"` the closed-form equilibrium (Eq. 14) of a segment needs
    /// `|xi| >= d`, which no pose has.
    NoPose {
        /// 1-based segment number.
        segment: usize,
        /// `|xi| / d` of the closed-form solution (must be < 1 for a pose to exist).
        inclination_sine: f64,
    },
    /// With `workspace="none"` a spring of the equilibrium would be shorter than zero.
    SpringThroughPlate {
        /// 1-based segment number.
        segment: usize,
        /// 1-based spring number.
        spring: usize,
        /// The spring's length there, mm.
        length: f64,
    },
    /// The pose has no derivative here (e.g. a segment folded flat).
    NotDifferentiable {
        /// 1-based segment number.
        segment: usize,
        /// Why, in words.
        reason: String,
    },
    /// A numerical solver failed (not an infeasible problem: that has its own variant).
    Solver(String),
    /// No stiffness within the bounds puts the tip at the target.
    Unreachable(String),
    /// The caller asked a long computation to stop (Ctrl-C in Python).
    Interrupted,
    /// An allocation of this many bytes failed (or its size overflowed).
    OutOfMemory {
        /// The bytes asked for.
        bytes: usize,
    },
    /// The error of one configuration of a batch; `index` is the flat (row-major) batch index.
    AtBatchIndex {
        /// The flat (row-major) batch index.
        index: usize,
        /// The configuration's own error.
        source: Box<Error>,
    },
}

/// A value as people read it: plain for ordinary magnitudes, scientific for tiny or huge ones
/// (Rust's `{}` would print 1e-300 with 300 zeros).
pub(crate) fn show(value: f64) -> String {
    if value != 0.0 && value.is_finite() && !(1e-4..1e15).contains(&value.abs()) {
        format!("{value:e}")
    } else {
        format!("{value}")
    }
}

impl Error {
    pub(crate) fn invalid(
        argument: &'static str,
        location: impl Into<String>,
        value: f64,
        allowed: impl Into<String>,
    ) -> Self {
        Error::InvalidValue {
            argument,
            location: location.into(),
            value,
            allowed: allowed.into(),
        }
    }

    /// The error with the batch position rendered by the caller (`"(2, 0)"`), or none.
    pub fn describe(&self, batch_index: Option<&str>) -> String {
        let at = |extra: &str| -> String {
            let mut parts: Vec<String> = Vec::new();
            if let Some(index) = batch_index {
                parts.push(format!("batch index {index}"));
            }
            if !extra.is_empty() {
                parts.push(extra.to_string());
            }
            if parts.is_empty() {
                String::new()
            } else {
                format!(" at {}", parts.join(", "))
            }
        };
        match self {
            Error::InvalidValue {
                argument,
                location,
                value,
                allowed,
            } => format!(
                "{argument}{}: got {}, allowed: {allowed}",
                at(location),
                show(*value)
            ),
            Error::InvalidArgument { argument, message }
            | Error::InvalidOption { argument, message } => {
                format!("{argument}{}: {message}", at(""))
            }
            Error::TendonTooShort {
                tendon_length,
                minimum,
            } => format!(
                "tendon_length{}: got {} mm, but the springs-in-series segment lengths (Eq. \
                 18) stay positive only for tendon_length > {} mm with this stiffness",
                at(""),
                show(*tendon_length),
                show(*minimum)
            ),
            Error::NoPose {
                segment,
                inclination_sine,
            } if inclination_sine.is_infinite() => format!(
                "workspace='none'{}: the energy minimum closes segment {segment} to zero \
                 length, which has no pose without the plates; use workspace='exact'",
                at("")
            ),
            Error::NoPose {
                segment,
                inclination_sine,
            } => format!(
                "workspace='none'{}: the closed-form equilibrium (Eq. 14) of segment {segment} \
                 has |xi|/d = {inclination_sine:.6}, but a pose needs |xi|/d < 1; use \
                 workspace='project' to apply the plate-collision limit (Eq. 3)",
                at("")
            ),
            Error::SpringThroughPlate {
                segment,
                spring,
                length,
            } => format!(
                "workspace='none'{}: the equilibrium of segment {segment} needs spring {spring} \
                 at length {} mm (< 0: through its plate), which no pose has; use \
                 workspace='exact' or 'project' to apply the plate-collision limit (Eq. 3)",
                at(""),
                show(*length)
            ),
            Error::NotDifferentiable { segment, reason } => {
                format!("not differentiable{}: segment {segment} {reason}", at(""))
            }
            Error::Solver(what) => format!("solver failure{}: {what}", at("")),
            Error::Unreachable(what) => format!("unreachable target{}: {what}", at("")),
            Error::Interrupted => "interrupted".to_string(),
            Error::OutOfMemory { bytes } => format!(
                "out of memory{}: could not allocate {} bytes for the results or the working memory \
                 (a smaller batch, or fewer segments, may fit)",
                at(""),
                if *bytes == usize::MAX {
                    "more than usize::MAX".to_string()
                } else {
                    show(*bytes as f64)
                }
            ),
            Error::AtBatchIndex { source, .. } => source.describe(batch_index),
        }
    }

    /// Attach the flat batch index of the configuration that failed.
    pub(crate) fn at_batch_index(self, index: usize) -> Self {
        match self {
            already @ Error::AtBatchIndex { .. } => already,
            other => Error::AtBatchIndex {
                index,
                source: Box::new(other),
            },
        }
    }

    /// The argument the error is about, where one is to blame.
    pub fn argument(&self) -> Option<&'static str> {
        match self.root() {
            Error::InvalidValue { argument, .. }
            | Error::InvalidArgument { argument, .. }
            | Error::InvalidOption { argument, .. } => Some(argument),
            Error::TendonTooShort { .. } => Some("tendon_length"),
            Error::NoPose { .. } | Error::SpringThroughPlate { .. } => Some("model"),
            Error::Unreachable(_) => Some("target"),
            _ => None,
        }
    }

    /// The flat batch index of the configuration that failed, if the error is tied to one.
    pub fn batch_index(&self) -> Option<usize> {
        match self {
            Error::AtBatchIndex { index, .. } => Some(*index),
            _ => None,
        }
    }

    /// The underlying error, without the batch position.
    pub fn root(&self) -> &Error {
        match self {
            Error::AtBatchIndex { source, .. } => source.root(),
            other => other,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::AtBatchIndex { index, source } => {
                f.write_str(&source.describe(Some(&format!("{index}"))))
            }
            other => f.write_str(&other.describe(None)),
        }
    }
}

impl std::error::Error for Error {}

/// The core's result type.
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_argument_index_and_range() {
        let err = Error::invalid(
            "stiffness",
            "segment 2, spring 4",
            -0.5,
            "finite and > 0 N/mm",
        )
        .at_batch_index(7);
        let text = err.describe(Some("(1, 3)"));
        assert!(text.starts_with("stiffness at batch index (1, 3), segment 2, spring 4"));
        assert!(text.contains("-0.5") && text.contains("> 0 N/mm"));
        assert!(format!("{err}").contains("batch index 7"));
        assert!(matches!(err.root(), Error::InvalidValue { .. }));
    }
}
