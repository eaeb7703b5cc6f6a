//! Arm geometry: segment count, springs per ring, and per-segment rest length and radii.

use crate::error::{Error, Result};

/// Stiffness values the library accepts, N/mm: positive, and far enough from the ends of the
/// floating-point range that products of two of them (as in `det A`) neither underflow nor
/// overflow. Real springs sit many orders of magnitude inside.
pub const STIFFNESS_RANGE: (f64, f64) = (1e-100, 1e100);

/// The most springs per ring and segments per arm (far beyond any hardware; the bounds keep
/// absurd requests from exhausting memory).
pub const MAX_SPRINGS: usize = 4096;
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

/// The geometry of one segment (paper Sec. II-A), all in mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentGeometry {
    /// Natural spring length `l0`, which is also the segment's relaxed length.
    pub rest_length: f64,
    /// Radius `R` of the circle the springs sit on.
    pub spring_radius: f64,
    /// Outer plate radius `R_o` of the collision limit (Eq. 3); `>= spring_radius`.
    pub plate_radius: f64,
}

impl SegmentGeometry {
    /// Largest admissible `|s| = sin(inclination)` at length `d` (Eq. 3: `sin(alpha) <= d/(2 R_o)`).
    /// Capped at 1, where the plate has turned by 180 degrees and `z = 0`.
    #[inline]
    pub fn max_inclination_sine(&self, length: f64) -> f64 {
        (length / (2.0 * self.plate_radius)).min(1.0)
    }
}

/// A whole arm: `n_segments` segments stacked base to tip, each with the same `n_springs` ring.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmGeometry {
    n_springs: usize,
    segments: Vec<SegmentGeometry>,
    /// Unit spring directions `e_v = (cos theta_v, sin theta_v)`, `theta_v = 2 pi v / N_v`,
    /// `v = 1..=N_v` stored at index `v - 1` (so the last spring lies on +x).
    directions: Vec<[f64; 2]>,
}

fn check_positive(argument: &'static str, segment: usize, value: f64) -> Result<()> {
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

impl ArmGeometry {
    /// Build and validate an arm. Each per-segment slice has one value per segment.
    pub fn new(
        n_springs: usize,
        rest_length: &[f64],
        spring_radius: &[f64],
        plate_radius: &[f64],
    ) -> Result<Self> {
        let n_segments = rest_length.len();
        if n_segments == 0 {
            return Err(Error::InvalidArgument {
                argument: "n_segments",
                message: "got 0, allowed: an integer >= 1".into(),
            });
        }
        if !(3..=MAX_SPRINGS).contains(&n_springs) {
            return Err(Error::InvalidArgument {
                argument: "n_springs",
                message: format!(
                    "got {n_springs}, allowed: an integer from 3 (fewer springs cannot hold a \
                     plate against bending in every direction) to {MAX_SPRINGS}"
                ),
            });
        }
        if n_segments > MAX_SEGMENTS {
            return Err(Error::InvalidArgument {
                argument: "n_segments",
                message: format!("got {n_segments}, allowed: 1 to {MAX_SEGMENTS}"),
            });
        }
        for (argument, values) in [
            ("spring_radius", spring_radius),
            ("plate_radius", plate_radius),
        ] {
            if values.len() != n_segments {
                return Err(Error::InvalidArgument {
                    argument,
                    message: format!(
                        "got {} values, expected one per segment ({n_segments})",
                        values.len()
                    ),
                });
            }
        }
        let mut segments = Vec::with_capacity(n_segments);
        for i in 0..n_segments {
            check_positive("rest_length", i, rest_length[i])?;
            check_positive("spring_radius", i, spring_radius[i])?;
            check_positive("plate_radius", i, plate_radius[i])?;
            // Plates smaller than the spring circle would leave the springs' ends in the air, and
            // R_o >= R is what keeps every spring length positive inside the limit of Eq. 3.
            if plate_radius[i] < spring_radius[i] {
                return Err(Error::invalid(
                    "plate_radius",
                    format!("segment {}", i + 1),
                    plate_radius[i],
                    format!(">= spring_radius ({} mm)", spring_radius[i]),
                ));
            }
            segments.push(SegmentGeometry {
                rest_length: rest_length[i],
                spring_radius: spring_radius[i],
                plate_radius: plate_radius[i],
            });
        }
        let directions = (1..=n_springs)
            .map(|v| {
                let theta = 2.0 * std::f64::consts::PI * v as f64 / n_springs as f64;
                [theta.cos(), theta.sin()]
            })
            .collect();
        Ok(ArmGeometry {
            n_springs,
            segments,
            directions,
        })
    }

    pub fn n_segments(&self) -> usize {
        self.segments.len()
    }

    pub fn n_springs(&self) -> usize {
        self.n_springs
    }

    pub fn segments(&self) -> &[SegmentGeometry] {
        &self.segments
    }

    pub fn directions(&self) -> &[[f64; 2]] {
        &self.directions
    }

    /// Number of stiffness values of one configuration (`n_segments * n_springs`).
    pub fn n_stiffness(&self) -> usize {
        self.segments.len() * self.n_springs
    }

    /// Relaxed length of the whole arm, `sum l0_i` (mm).
    pub fn rest_length_total(&self) -> f64 {
        self.segments.iter().map(|s| s.rest_length).sum()
    }

    /// Check one configuration's stiffness: every value within [`STIFFNESS_RANGE`].
    pub fn validate_stiffness(&self, stiffness: &[f64]) -> Result<()> {
        for (index, &k) in stiffness.iter().enumerate() {
            if !(k.is_finite() && (STIFFNESS_RANGE.0..=STIFFNESS_RANGE.1).contains(&k)) {
                return check_stiffness(
                    "stiffness",
                    format!(
                        "segment {}, spring {}",
                        index / self.n_springs + 1,
                        index % self.n_springs + 1
                    ),
                    k,
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn last_spring_lies_on_plus_x() {
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let [c, s] = arm.directions()[5];
        assert!((c - 1.0).abs() < 1e-15 && s.abs() < 1e-15);
        let [c1, s1] = arm.directions()[0];
        assert!((c1 - 0.5).abs() < 1e-15 && (s1 - 3f64.sqrt() / 2.0).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_geometry() {
        assert!(ArmGeometry::new(2, &[31.0], &[25.0], &[63.0]).is_err());
        assert!(ArmGeometry::new(6, &[], &[], &[]).is_err());
        assert!(ArmGeometry::new(6, &[-1.0], &[25.0], &[63.0]).is_err());
        assert!(ArmGeometry::new(6, &[31.0], &[f64::NAN], &[63.0]).is_err());
        assert!(ArmGeometry::new(6, &[31.0], &[25.0], &[20.0]).is_err());
        assert!(ArmGeometry::new(6, &[31.0, 31.0], &[25.0], &[63.0]).is_err());
    }

    #[test]
    fn collision_limit_is_eq3_capped_at_one() {
        let seg = SegmentGeometry {
            rest_length: 31.0,
            spring_radius: 25.0,
            plate_radius: 63.0,
        };
        assert!((seg.max_inclination_sine(11.0) - 11.0 / 126.0).abs() < 1e-15);
        assert_eq!(seg.max_inclination_sine(500.0), 1.0);
    }
}
