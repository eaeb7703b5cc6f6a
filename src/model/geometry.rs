//! Arm geometry: segment count, springs per ring, and per-segment rest length and radii.

use super::law::SpringLaw;
use super::validate::{
    check_each_non_negative, check_positive, check_ring, check_stiffness, count_error, one_or_each,
    MAX_SEGMENTS, MAX_SPRINGS, STIFFNESS_RANGE,
};
use crate::error::{Error, Result};

/// Relative slack of the plate-collision limit (Eq. 3) for rounding, about 10 ulps: a pose
/// computed on the limit, or a tip measured from it, lands within it.
const PLATE_LIMIT_ROUNDING: f64 = 1e-12;

/// The geometry of one segment (paper Sec. II-A), all in mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentGeometry {
    /// Natural spring length `l0`, which is also the segment's relaxed length.
    pub rest_length: f64,
    /// Radius `R` of the circle the springs sit on.
    pub spring_radius: f64,
    /// Outer plate radius `R_o` of the collision limit (Eq. 3); `>= spring_radius`.
    pub plate_radius: f64,
    /// Thickness of the segment's top plate: a rigid offset along that plate's normal between
    /// where this segment's springs end and where the next segment's begin (or, for the last
    /// segment, the end effector on the plate's outer face). 0 is the paper's thin plate.
    pub plate_thickness: f64,
}

impl SegmentGeometry {
    /// A segment with a thin top plate (the paper's model).
    pub fn new(rest_length: f64, spring_radius: f64, plate_radius: f64) -> Self {
        SegmentGeometry {
            rest_length,
            spring_radius,
            plate_radius,
            plate_thickness: 0.0,
        }
    }

    /// Largest admissible `|s| = sin(inclination)` at length `d` (Eq. 3: `sin(alpha) <= d/(2 R_o)`).
    /// Eq. 3 is undefined for `d > 2 R_o` (`asin` of more than 1); there the only bound left is
    /// `|s| <= 1`, where the plate has turned by 180 degrees and `z = 0` (a long segment with
    /// small plates can fold flat).
    ///
    /// ```
    /// use stiffarm::SegmentGeometry;
    /// // The paper's hardware segment: l0 = 31, R = 25, R_o = 63 mm.
    /// let segment = SegmentGeometry::new(31.0, 25.0, 63.0);
    /// assert_eq!(segment.max_inclination_sine(31.0), 31.0 / 126.0);
    /// // The plates cannot meet before the segment has folded flat: |s| <= 1.
    /// assert_eq!(segment.max_inclination_sine(200.0), 1.0);
    /// ```
    #[inline]
    pub fn max_inclination_sine(&self, length: f64) -> f64 {
        (length / (2.0 * self.plate_radius)).min(1.0)
    }

    /// `dsigma/dd` of the collision disc's radius `sigma(d) = min(d / (2 R_o), 1)`
    /// ([`SegmentGeometry::max_inclination_sine`]): it grows with `d` until the cap.
    pub fn max_inclination_slope(&self, length: f64) -> f64 {
        if length < 2.0 * self.plate_radius {
            1.0 / (2.0 * self.plate_radius)
        } else {
            0.0
        }
    }

    /// Whether `|s| = sine` at length `d` is on the plate-collision limit (Eq. 3) to within
    /// rounding: a pose computed there lands a few ulps either side of it.
    #[inline]
    pub fn on_plate_limit(&self, sine: f64, length: f64) -> bool {
        sine >= self.max_inclination_sine(length) * (1.0 - PLATE_LIMIT_ROUNDING)
    }

    /// Whether `|s| = sine` at length `d` is beyond the plate-collision limit (Eq. 3) by more
    /// than rounding.
    #[inline]
    pub fn beyond_plate_limit(&self, sine: f64, length: f64) -> bool {
        sine > self.max_inclination_sine(length) * (1.0 + PLATE_LIMIT_ROUNDING)
    }

    /// The centre of the top plate's outer face (segment frame, mm) of the segment whose chord
    /// is `chord`: `chord + t n`, `n` the plate normal (the third column of Eq. 32).
    pub fn face_for_chord(&self, chord: nalgebra::Vector3<f64>) -> nalgebra::Vector3<f64> {
        let length = length_of(&chord);
        if length == 0.0 {
            return nalgebra::Vector3::new(0.0, 0.0, self.plate_thickness);
        }
        let (sx, sy, cz) = (chord.x / length, chord.y / length, chord.z / length);
        let normal = nalgebra::Vector3::new(
            2.0 * sx * cz,
            2.0 * sy * cz,
            1.0 - 2.0 * (sx * sx + sy * sy),
        );
        chord + normal * self.plate_thickness
    }

    /// The segment's chord `p` (bottom-plate centre to the top plate's spring face, segment
    /// frame) whose top plate's outer face centre is at `face` (mm); `None` where no pose of
    /// positive length has its face there.
    ///
    /// With thickness `t` the face is `p + t n`, `n` the plate normal. In the bending plane
    /// `p = d (sin a, cos a)` and `n = (sin 2a, cos 2a)`, so `face + t z = (d + 2 t cos a)
    /// (sin a, cos a)`: the chord points along `face + t z`, and
    /// `d = |face + t z| - 2 t cos a`.
    pub fn chord_for_face(&self, face: nalgebra::Vector3<f64>) -> Option<nalgebra::Vector3<f64>> {
        let t = self.plate_thickness;
        let lifted = face + nalgebra::Vector3::new(0.0, 0.0, t);
        let reach = length_of(&lifted);
        if !(reach > 0.0 && lifted.z >= 0.0) {
            return None;
        }
        let length = reach - 2.0 * t * lifted.z / reach;
        (length > 0.0).then(|| lifted * (length / reach))
    }
}

/// The smallest sum of squares [`length_2d`] takes the square root of directly (below it the
/// squares may have lost digits to underflow).
pub(crate) const SMALLEST_SQUARE: f64 = 1e-290;

/// `|(x, y)|` without overflow or underflow in the squares, at the cost of `sqrt` where the
/// squares are representable (libm's `hypot` is several times slower). Mirrored lane by lane
/// in `closed_form_lanes`, which must stay bit for bit the same.
#[inline]
pub fn length_2d(x: f64, y: f64) -> f64 {
    let squared = x * x + y * y;
    if squared.is_finite() && squared >= SMALLEST_SQUARE {
        squared.sqrt()
    } else {
        x.hypot(y)
    }
}

/// `|v|` without overflow or underflow in the squares (a target of 1e300 mm, or 1e-300 mm,
/// has a length as well).
pub fn length_of(v: &nalgebra::Vector3<f64>) -> f64 {
    let scale = v.amax();
    if scale == 0.0 || !scale.is_finite() {
        return scale;
    }
    scale * (v / scale).norm()
}

/// The paper's evenly spaced ring with spring 1 on +x: array index `j` at `2 pi j / N_v`.
/// (The paper prints `theta_v = 2 pi v / N_v`: the same ring turned by one spring; pass
/// `spring_angles` to use it.)
pub fn default_spring_angles(n_springs: usize) -> Vec<f64> {
    (0..n_springs)
        .map(|j| std::f64::consts::TAU * j as f64 / n_springs as f64)
        .collect()
}

/// A whole arm: `n_segments` segments stacked base to tip, each with a ring of `n_springs`.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmGeometry {
    n_springs: usize,
    segments: Vec<SegmentGeometry>,
    /// Spring angles (rad) of every ring, segment-major, ring offsets included.
    angles: Vec<f64>,
    /// Unit spring directions `e_v = (cos theta_v, sin theta_v)`, segment-major.
    directions: Vec<[f64; 2]>,
    /// Each segment's spring law; linear by default.
    laws: Vec<SpringLaw>,
    /// Each segment's top-plate mass, kg; loads it under gravity.
    plate_masses: Vec<f64>,
    /// Whether every law stiffens over every compression a pose can reach, with the plates
    /// as the bound and without (checked once, when the laws are set).
    laws_stiffen: [Result<()>; 2],
}

impl ArmGeometry {
    /// Build and validate an arm with the default ring (spring 1 on +x, even spacing) and thin
    /// plates. Each per-segment slice has one value per segment.
    ///
    /// ```
    /// use stiffarm::ArmGeometry;
    /// // The paper's hardware arm: three segments of six springs, l0 = 31, R = 25, R_o = 63 mm.
    /// let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
    /// assert_eq!((arm.n_segments(), arm.n_springs(), arm.n_stiffness()), (3, 6, 18));
    /// assert_eq!(arm.rest_length_total(), 93.0);
    /// assert_eq!(arm.directions(0)[0], [1.0, 0.0]); // spring 1 on +x
    /// assert!(arm.is_linear()); // the paper's springs (Eq. 7)
    ///
    /// // Two springs cannot hold a plate against bending in every direction.
    /// let error = ArmGeometry::new(2, &[31.0], &[25.0], &[63.0]).unwrap_err();
    /// assert_eq!(error.argument(), Some("n_springs"));
    /// // Plates smaller than the spring circle are refused, naming the segment.
    /// let error = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0, 20.0]).unwrap_err();
    /// assert!(error.to_string().starts_with("plate_radius at segment 2"), "{error}");
    /// ```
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
                return Err(count_error(
                    argument,
                    values.len(),
                    &format!("one per segment ({n_segments})"),
                ));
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
            segments.push(SegmentGeometry::new(
                rest_length[i],
                spring_radius[i],
                plate_radius[i],
            ));
        }
        let ring = default_spring_angles(n_springs);
        let angles: Vec<f64> = (0..n_segments).flat_map(|_| ring.iter().copied()).collect();
        let directions = angles.iter().map(|t| [t.cos(), t.sin()]).collect();
        Ok(ArmGeometry {
            n_springs,
            segments,
            angles,
            directions,
            laws: vec![SpringLaw::Linear; n_segments],
            plate_masses: vec![0.0; n_segments],
            laws_stiffen: [Ok(()), Ok(())],
        })
    }

    /// The same arm with explicit spring angles (rad): `n_springs` values shared by every ring
    /// or `n_segments * n_springs` (segment-major), each ring then turned by its
    /// `ring_offset` (rad, one per segment). Every ring's angles must be finite, distinct
    /// modulo `2 pi`, and not all on one line through the centre (which makes `A` of Eq. 15
    /// singular for every stiffness).
    ///
    /// ```
    /// use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    /// use stiffarm::ArmGeometry;
    /// let arm = ArmGeometry::new(4, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
    /// // One ring of four for both segments, the second turned by an eighth of a turn.
    /// let ring = [0.0, FRAC_PI_2, 2.0 * FRAC_PI_2, 3.0 * FRAC_PI_2];
    /// let turned = arm.clone().with_spring_angles(&ring, &[0.0, FRAC_PI_4]).unwrap();
    /// assert_eq!(turned.spring_angles()[4], FRAC_PI_4);
    /// let [x, y] = turned.directions(1)[0];
    /// assert!((x - FRAC_PI_4.cos()).abs() < 1e-15 && (y - FRAC_PI_4.sin()).abs() < 1e-15);
    /// // Two springs at the same angle are one spring counted twice.
    /// let twice = arm.with_spring_angles(&[0.0, 1.0, 1.0, 2.0], &[0.0; 2]).unwrap_err();
    /// assert_eq!(twice.argument(), Some("spring_angles"));
    /// ```
    pub fn with_spring_angles(mut self, angles: &[f64], ring_offset: &[f64]) -> Result<Self> {
        let (n, m) = (self.n_segments(), self.n_springs);
        let shared = angles.len() == m;
        if !shared && angles.len() != n * m {
            return Err(count_error(
                "spring_angles",
                angles.len(),
                &format!("n_springs ({m}) or n_segments * n_springs ({})", n * m),
            ));
        }
        if ring_offset.len() != n {
            return Err(count_error(
                "ring_offset",
                ring_offset.len(),
                &format!("one per segment ({n})"),
            ));
        }
        for (i, &offset) in ring_offset.iter().enumerate() {
            if !offset.is_finite() {
                return Err(Error::invalid(
                    "ring_offset",
                    format!("segment {}", i + 1),
                    offset,
                    "finite (rad)",
                ));
            }
        }
        let mut all = Vec::with_capacity(n * m);
        for i in 0..n {
            let ring = if shared {
                angles
            } else {
                &angles[i * m..(i + 1) * m]
            };
            // Turned first (by the offset modulo 2 pi, so a huge offset keeps the angles'
            // precision), then checked: distinct and not on one line after the turn.
            let offset = ring_offset[i].rem_euclid(std::f64::consts::TAU);
            let turned: Vec<f64> = ring.iter().map(|a| a + offset).collect();
            check_ring(&turned, i, shared && offset == 0.0)?;
            all.extend(turned);
        }
        self.directions = all.iter().map(|t| [t.cos(), t.sin()]).collect();
        self.angles = all;
        Ok(self)
    }

    /// The same arm with thick plates: one thickness (mm, finite and `>= 0`) per segment's top
    /// plate (see [`SegmentGeometry::plate_thickness`]).
    ///
    /// ```
    /// use stiffarm::ArmGeometry;
    /// let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
    /// let thick = arm.clone().with_plate_thickness(&[3.0, 0.0]).unwrap();
    /// assert_eq!(thick.segments()[0].plate_thickness, 3.0);
    /// let error = arm.with_plate_thickness(&[3.0, -1.0]).unwrap_err();
    /// assert!(error.to_string().starts_with("plate_thickness at segment 2"), "{error}");
    /// ```
    pub fn with_plate_thickness(mut self, thickness: &[f64]) -> Result<Self> {
        let n = self.n_segments();
        if thickness.len() != n {
            return Err(count_error(
                "plate_thickness",
                thickness.len(),
                &format!("one per segment's top plate ({n})"),
            ));
        }
        check_each_non_negative("plate_thickness", thickness, "mm")?;
        for (segment, &t) in self.segments.iter_mut().zip(thickness) {
            segment.plate_thickness = t;
        }
        Ok(self)
    }

    /// The same arm with each segment's top-plate mass (kg, finite and `>= 0`): one value
    /// for every segment or one per segment. Gravity acts on it at the plate's centre.
    ///
    /// ```
    /// use stiffarm::ArmGeometry;
    /// let arm = ArmGeometry::new(6, &[31.0; 3], &[25.0; 3], &[63.0; 3]).unwrap();
    /// let heavy = arm.clone().with_plate_masses(&[0.05]).unwrap();
    /// assert_eq!(heavy.plate_mass(2), 0.05);
    /// let error = arm.with_plate_masses(&[0.05, 0.02]).unwrap_err();
    /// assert_eq!(error.argument(), Some("plate_mass"));
    /// ```
    pub fn with_plate_masses(mut self, masses: &[f64]) -> Result<Self> {
        let masses = one_or_each("plate_mass", masses, self.n_segments(), "one value")?;
        check_each_non_negative("plate_mass", &masses, "kg")?;
        self.plate_masses = masses;
        Ok(self)
    }

    /// Segment `i`'s top-plate mass, kg.
    pub fn plate_mass(&self, segment: usize) -> f64 {
        self.plate_masses[segment]
    }

    /// The same arm with spring laws: one for every segment, or one per segment.
    ///
    /// ```
    /// use stiffarm::model::SpringLaw;
    /// use stiffarm::ArmGeometry;
    /// let arm = ArmGeometry::new(6, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
    /// // The base segment's springs stiffen with compression, the tip's stay linear.
    /// let law = SpringLaw::polynomial(&[0.02]).unwrap();
    /// let mixed = arm.with_spring_laws(&[law.clone(), SpringLaw::Linear]).unwrap();
    /// assert!(!mixed.is_linear());
    /// assert_eq!((mixed.law(0), mixed.law(1)), (&law, &SpringLaw::Linear));
    /// assert!(mixed.laws_stiffen(true).is_ok());
    /// ```
    pub fn with_spring_laws(mut self, laws: &[SpringLaw]) -> Result<Self> {
        self.laws = one_or_each("spring_law", laws, self.n_segments(), "one law")?;
        self.laws_stiffen = [false, true].map(|plates| self.check_laws_stiffen(plates));
        Ok(self)
    }

    /// Every law stiffens (`f' > 0`) over the compressions any pose of its segment can reach,
    /// `plates` bounding them or not (checked once, when the laws are set).
    pub fn laws_stiffen(&self, plates: bool) -> Result<()> {
        self.laws_stiffen[usize::from(plates)].clone()
    }

    /// Every law must stiffen (`f' > 0`) over the compressions any pose of its segment can
    /// reach, `l0 - d + 2R e.s` with `0 <= d <= l0`: from `-l0 R / R_o` (at rest length, on
    /// the plate limit) to `l0` (closed) with the plates, `-2R` to `l0 + 2R` without. The
    /// searches visit that whole range, and only a convex energy there has one minimum.
    fn check_laws_stiffen(&self, plates: bool) -> Result<()> {
        for (i, geometry) in self.segments().iter().enumerate() {
            let (l0, r) = (geometry.rest_length, geometry.spring_radius);
            let (low, high) = if plates {
                (-l0 * r / geometry.plate_radius, l0)
            } else {
                (-2.0 * r, l0 + 2.0 * r)
            };
            self.law(i)
                .check_stiffening(low, high)
                .map_err(|error| match error {
                    Error::InvalidValue {
                        value,
                        allowed,
                        location,
                        ..
                    } => Error::InvalidValue {
                        argument: "spring_law",
                        location: format!("segment {}, {location}", i + 1),
                        value,
                        allowed,
                    },
                    other => other,
                })?;
        }
        Ok(())
    }

    /// Segment `i`'s spring law.
    pub fn law(&self, segment: usize) -> &SpringLaw {
        &self.laws[segment]
    }

    /// Whether every segment's springs are linear (the paper's Eq. 7).
    pub fn is_linear(&self) -> bool {
        self.laws.iter().all(|law| *law == SpringLaw::Linear)
    }

    /// Number of segments.
    pub fn n_segments(&self) -> usize {
        self.segments.len()
    }

    /// Springs per ring.
    pub fn n_springs(&self) -> usize {
        self.n_springs
    }

    /// Every segment's geometry, base first.
    pub fn segments(&self) -> &[SegmentGeometry] {
        &self.segments
    }

    /// Spring directions `e_v` of segment `segment`'s ring (0-based).
    pub fn directions(&self, segment: usize) -> &[[f64; 2]] {
        &self.directions[segment * self.n_springs..(segment + 1) * self.n_springs]
    }

    /// Spring angles (rad) of every ring, segment-major, ring offsets included.
    pub fn spring_angles(&self) -> &[f64] {
        &self.angles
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
    fn first_spring_lies_on_plus_x() {
        // The paper's descriptions fit only spring 1 on +x.
        let arm = ArmGeometry::new(6, &[31.0], &[25.0], &[63.0]).unwrap();
        let [c, s] = arm.directions(0)[0];
        assert!(c == 1.0 && s == 0.0);
        let [c1, s1] = arm.directions(0)[1];
        assert!((c1 - 0.5).abs() < 1e-15 && (s1 - 3f64.sqrt() / 2.0).abs() < 1e-15);
    }

    #[test]
    fn explicit_angles_are_validated_and_offset() {
        let arm = ArmGeometry::new(4, &[31.0; 2], &[25.0; 2], &[63.0; 2]).unwrap();
        let quarter = std::f64::consts::FRAC_PI_2;
        let angles = [0.0, quarter, 2.0 * quarter, 3.0 * quarter];
        let turned = arm
            .clone()
            .with_spring_angles(&angles, &[0.0, 0.5])
            .unwrap();
        assert!((turned.spring_angles()[5] - (quarter + 0.5)).abs() < 1e-15);
        assert!((turned.directions(1)[0][0] - 0.5f64.cos()).abs() < 1e-15);
        for bad in [
            [0.0, 1.0, f64::NAN, 2.0],
            [0.0, 1.0, 1.0 + std::f64::consts::TAU, 2.0],
            [
                0.0,
                std::f64::consts::PI,
                0.0 + 4.0 * quarter * 2.0 + 1e-12,
                3.0,
            ],
            [
                0.0,
                std::f64::consts::PI,
                std::f64::consts::TAU * 2.0 + 1e-3,
                3.0 * std::f64::consts::PI,
            ],
        ] {
            assert!(
                arm.clone().with_spring_angles(&bad, &[0.0, 0.0]).is_err(),
                "{bad:?}"
            );
        }
        let err = arm
            .clone()
            .with_spring_angles(
                &[0.0, std::f64::consts::PI, 0.0, std::f64::consts::PI],
                &[0.0; 2],
            )
            .unwrap_err();
        assert!(err.to_string().contains("same angle"), "{err}");
        // Nearly on one line through the centre (x axis).
        let err = arm
            .clone()
            .with_spring_angles(
                &[0.0, 1e-6, std::f64::consts::PI, std::f64::consts::PI + 1e-6],
                &[0.0; 2],
            )
            .unwrap_err();
        assert!(err.to_string().contains("one line"), "{err}");
        assert!(arm
            .clone()
            .with_spring_angles(&[0.0; 3], &[0.0; 2])
            .is_err());
        assert!(arm
            .clone()
            .with_spring_angles(&angles, &[0.0, f64::INFINITY])
            .is_err());
        assert!(arm.clone().with_plate_thickness(&[1.0, -1.0]).is_err());
        assert!(arm.with_plate_thickness(&[1.0]).is_err());
    }

    #[test]
    fn chord_for_face_inverts_the_plate_offset() {
        let mut seg = SegmentGeometry::new(31.0, 25.0, 63.0);
        seg.plate_thickness = 4.0;
        for (d, s) in [(20.0, [0.1, -0.05]), (11.0, [0.0, 0.0]), (5.0, [-0.3, 0.2])] {
            let pose = crate::paper::SegmentPose {
                length: d,
                s: nalgebra::Vector2::new(s[0], s[1]),
                at_limit: false,
            };
            let (rotation, chord, _) = pose.frame_parts();
            let face = chord + rotation.column(2) * 4.0;
            let back = seg.chord_for_face(face).unwrap();
            assert!((back - chord).norm() < 1e-12, "{back} vs {chord}");
            assert!((seg.face_for_chord(chord) - face).norm() < 1e-12);
        }
        assert!(seg
            .chord_for_face(nalgebra::Vector3::new(0.0, 0.0, -3.0))
            .is_none());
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
        let seg = SegmentGeometry::new(31.0, 25.0, 63.0);
        assert!((seg.max_inclination_sine(11.0) - 11.0 / 126.0).abs() < 1e-15);
        // Beyond d = 2 R_o Eq. 3 is undefined: |s| <= 1 is all that is left.
        assert_eq!(seg.max_inclination_sine(126.0), 1.0);
        assert_eq!(seg.max_inclination_sine(500.0), 1.0);
    }
}
