//! Spring laws (the paper's first future work: its TPU springs are not linear): the
//! force of a spring of tunable stiffness 1 N/mm as a function of its compression.
//!
//! A spring of stiffness `k_v` under compression `delta = l0 - l` (mm, compression positive)
//! pushes with `F = k_v f(delta)` (N) and stores `k_v W(delta)`, `W(delta) = integral_0^delta f`
//! (N mm). `f(0) = 0`: the rest length is where the spring is unloaded. The linear law
//! `f(delta) = delta` is the paper's (Eq. 7). Each law must stiffen, `f' > 0`, over the
//! compressions a pose uses: then every spring's energy is convex in its length and, the
//! lengths being affine in a segment's `(d, s)` under the paper's constraints, the segment's
//! energy stays convex with one minimum.

use crate::error::{show, Error, Result};

/// A force law per unit tunable stiffness.
#[derive(Debug, Clone, PartialEq)]
pub enum SpringLaw {
    /// `f(delta) = delta` (the paper's).
    Linear,
    /// `f(delta) = delta + c[0] delta^2 + c[1] delta^3 + ...`, `c[j]` in mm^-(j+1).
    Polynomial(Vec<f64>),
    /// A measured curve, interpolated by monotone piecewise-cubic Hermite interpolation
    /// (PCHIP, Fritsch and Butland's slopes as in SciPy's `PchipInterpolator`), extended
    /// linearly with the end slopes beyond the measured range (C1 throughout).
    Table(Table),
}

/// The nodes and slopes of a tabulated law.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    compression: Vec<f64>,
    force: Vec<f64>,
    slope: Vec<f64>,
    /// `W` at each node.
    energy: Vec<f64>,
}

/// The most coefficients a polynomial law takes (degree 33): beyond, a fit's powers of a
/// compression of tens of mm leave float64's range and its stiffening test (the roots of `f''`)
/// grows as the cube of the degree in every check.
pub const MOST_COEFFICIENTS: usize = 32;

/// The compressions over which a law's `f`, `f'` and `W` must be finite when it is made, mm:
/// far beyond any spring of a millimetre-scale arm, so a law that overflows there (an
/// energy of `inf` at 2 mm) is refused at once rather than in a pose.
pub const FINITE_OVER: f64 = 1e3;

impl SpringLaw {
    /// A polynomial law, validated: at most [`MOST_COEFFICIENTS`] finite coefficients
    /// (trailing zeros trimmed), with `f`, `f'` and `W` finite over `|delta| <= FINITE_OVER`.
    ///
    /// ```
    /// use stiffarm::model::SpringLaw;
    /// // f = delta + 0.1 delta^2: at 2 mm, f = 2.4 mm, f' = 1.4, W = 2 + 0.8 / 3 mm^2.
    /// let law = SpringLaw::polynomial(&[0.1]).unwrap();
    /// let (force, slope, energy) = law.evaluate(2.0);
    /// assert!((force - 2.4).abs() < 1e-15 && (slope - 1.4).abs() < 1e-15);
    /// assert!((energy - (2.0 + 0.8 / 3.0)).abs() < 1e-15);
    /// // Only zeros: the paper's linear law.
    /// assert_eq!(SpringLaw::polynomial(&[0.0, 0.0]).unwrap(), SpringLaw::Linear);
    /// let error = SpringLaw::polynomial(&[f64::NAN]).unwrap_err();
    /// assert_eq!(error.argument(), Some("coefficients"));
    /// ```
    pub fn polynomial(coefficients: &[f64]) -> Result<Self> {
        if coefficients.len() > MOST_COEFFICIENTS {
            return Err(Error::InvalidArgument {
                argument: "coefficients",
                message: format!(
                    "has {} values, allowed: at most {MOST_COEFFICIENTS} (degree {}); a \
                     measured curve of more detail is a table law (SpringLaw.table)",
                    coefficients.len(),
                    MOST_COEFFICIENTS + 1
                ),
            });
        }
        for (j, &c) in coefficients.iter().enumerate() {
            if !c.is_finite() {
                return Err(Error::invalid(
                    "coefficients",
                    format!("c[{j}]"),
                    c,
                    "finite (mm^-(j+1))",
                ));
            }
        }
        let mut kept = coefficients.to_vec();
        while kept.last() == Some(&0.0) {
            kept.pop();
        }
        if kept.is_empty() {
            return Ok(SpringLaw::Linear);
        }
        let law = SpringLaw::Polynomial(kept);
        // A polynomial's largest |f|, |f'|, |W| over the interval is at an end or where its
        // derivative vanishes; the ends suffice for overflow, which the highest power decides.
        for delta in [-FINITE_OVER, FINITE_OVER] {
            let (force, slope, energy) = law.evaluate(delta);
            if !(force.is_finite() && slope.is_finite() && energy.is_finite()) {
                return Err(Error::InvalidArgument {
                    argument: "coefficients",
                    message: format!(
                        "the law's force, slope or energy overflows float64 at compression \
                         {delta} mm (f = {}, f' = {}, W = {}); allowed: coefficients whose \
                         law is finite over |compression| <= {FINITE_OVER} mm",
                        show(force),
                        show(slope),
                        show(energy)
                    ),
                });
            }
        }
        Ok(law)
    }

    /// A tabulated law from a measured curve of a 1 N/mm spring: compressions (mm) strictly
    /// increasing and within `+-FINITE_OVER`, forces (N) strictly increasing (the spring
    /// stiffens everywhere) with finite positive slopes and energies, at least two points,
    /// and the rest state `(0, 0)` among them.
    ///
    /// ```
    /// use stiffarm::model::SpringLaw;
    /// // A measured curve that stiffens under compression.
    /// let law = SpringLaw::table(&[-1.0, 0.0, 1.0, 2.0], &[-0.8, 0.0, 1.2, 3.0]).unwrap();
    /// let (force, slope, energy) = law.evaluate(1.0);
    /// assert_eq!(force, 1.2); // through the nodes
    /// assert!(slope > 0.0 && energy > 0.0);
    /// // Beyond the last node it goes on with its end slope.
    /// let (at_two, end_slope, _) = law.evaluate(2.0);
    /// assert!((law.evaluate(3.0).0 - (at_two + end_slope)).abs() < 1e-12);
    /// // The rest length must be among the nodes.
    /// let error = SpringLaw::table(&[1.0, 2.0], &[1.0, 2.0]).unwrap_err();
    /// assert_eq!(error.argument(), Some("compression"));
    /// ```
    pub fn table(compression: &[f64], force: &[f64]) -> Result<Self> {
        if compression.len() != force.len() {
            return Err(Error::InvalidArgument {
                argument: "force",
                message: format!(
                    "has {} values, compression {}: one force per compression",
                    force.len(),
                    compression.len()
                ),
            });
        }
        if compression.len() < 2 {
            return Err(Error::InvalidArgument {
                argument: "compression",
                message: format!("has {} points, at least 2 are needed", compression.len()),
            });
        }
        for (argument, values) in [("compression", compression), ("force", force)] {
            for (i, &v) in values.iter().enumerate() {
                if !v.is_finite() {
                    return Err(Error::invalid(argument, format!("point {i}"), v, "finite"));
                }
                if i > 0 && v <= values[i - 1] {
                    return Err(Error::invalid(
                        argument,
                        format!("point {i}"),
                        v,
                        format!(
                            "> {} (point {}): strictly increasing, a spring that stiffens \
                             (f' > 0) everywhere",
                            values[i - 1],
                            i - 1
                        ),
                    ));
                }
            }
        }
        let Some(rest) = compression.iter().position(|&c| c == 0.0) else {
            return Err(Error::InvalidArgument {
                argument: "compression",
                message: "must contain 0 (the rest length, where the force is 0)".into(),
            });
        };
        if force[rest] != 0.0 {
            return Err(Error::invalid(
                "force",
                format!("point {rest} (compression 0)"),
                force[rest],
                "0 N: the rest length is where the spring is unloaded",
            ));
        }
        for (i, &c) in compression.iter().enumerate() {
            if c.abs() > FINITE_OVER {
                return Err(Error::invalid(
                    "compression",
                    format!("point {i}"),
                    c,
                    format!("within +-{FINITE_OVER} mm (a spring of a millimetre-scale arm)"),
                ));
            }
        }
        let slope = pchip_slopes(compression, force);
        if let Some(i) = slope.iter().position(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::invalid(
                "force",
                format!("point {i}"),
                force[i],
                format!(
                    "forces whose interpolated slope is finite and > 0 (it is {} there: the \
                     forces over- or underflow float64's range)",
                    show(slope[i])
                ),
            ));
        }
        let mut table = Table {
            compression: compression.to_vec(),
            force: force.to_vec(),
            slope,
            energy: vec![0.0; compression.len()],
        };
        // W at every node, integrated outwards from the rest node.
        for i in rest + 1..compression.len() {
            table.energy[i] = table.energy[i - 1] + table.interval_energy(i - 1, 1.0);
        }
        for i in (0..rest).rev() {
            table.energy[i] = table.energy[i + 1] - table.interval_energy(i, 1.0);
        }
        if let Some(i) = table.energy.iter().position(|w| !w.is_finite()) {
            return Err(Error::invalid(
                "force",
                format!("point {i}"),
                force[i],
                "forces whose energy (their integral) stays within float64's range",
            ));
        }
        Ok(SpringLaw::Table(table))
    }

    /// `(f, f', W)` at compression `delta` (mm): force per unit stiffness (mm, i.e. N per
    /// N/mm), its slope (dimensionless) and the energy per unit stiffness (mm^2).
    ///
    /// ```
    /// use stiffarm::model::SpringLaw;
    /// // The paper's law (Eq. 7): f = delta, W = delta^2 / 2.
    /// assert_eq!(SpringLaw::Linear.evaluate(2.0), (2.0, 1.0, 2.0));
    /// ```
    pub fn evaluate(&self, delta: f64) -> (f64, f64, f64) {
        match self {
            SpringLaw::Linear => (delta, 1.0, 0.5 * delta * delta),
            SpringLaw::Polynomial(c) => {
                // f = delta + sum_j c_j delta^(j+2), Horner in each sum.
                let (mut force, mut slope, mut energy) = (0.0, 0.0, 0.0);
                for (j, &cj) in c.iter().enumerate().rev() {
                    let power = (j + 2) as f64;
                    force = force * delta + cj;
                    slope = slope * delta + power * cj;
                    energy = energy * delta + cj / (power + 1.0);
                }
                let square = delta * delta;
                (
                    delta + force * square,
                    1.0 + slope * delta,
                    0.5 * square + energy * square * delta,
                )
            }
            SpringLaw::Table(table) => table.evaluate(delta),
        }
    }

    /// [`SpringLaw::evaluate`] for a caller's compression: `delta` finite, and `(f, f', W)`
    /// finite there, or an error naming `delta` (never NaN or inf as an answer).
    pub fn evaluate_checked(&self, delta: f64) -> Result<(f64, f64, f64)> {
        if !delta.is_finite() {
            return Err(Error::invalid("delta", "", delta, "finite (mm)"));
        }
        let values = self.evaluate(delta);
        if [values.0, values.1, values.2].iter().all(|v| v.is_finite()) {
            Ok(values)
        } else {
            Err(Error::invalid(
                "delta",
                "",
                delta,
                format!(
                    "a compression where the law's force, slope and energy are finite \
                     (f = {}, f' = {}, W = {} there)",
                    show(values.0),
                    show(values.1),
                    show(values.2)
                ),
            ))
        }
    }

    /// `f''` at compression `delta` (1/mm): the law's curvature, which the tip stiffness's
    /// derivative in the springs needs (the springs' energy differentiated three times). A
    /// table's cubic has a piecewise linear `f''`, taken from the interval `delta` lies in.
    pub fn curvature(&self, delta: f64) -> f64 {
        match self {
            SpringLaw::Linear => 0.0,
            SpringLaw::Polynomial(c) => c.iter().enumerate().rev().fold(0.0, |sum, (j, &cj)| {
                sum * delta + ((j + 2) * (j + 1)) as f64 * cj
            }),
            SpringLaw::Table(table) => table.curvature(delta),
        }
    }

    /// The least `f'` over `low..=high` (mm) and where it is: exact for the linear and
    /// polynomial laws (end points and the roots of `f''`), node-and-critical-point exact for
    /// tables (each cubic's `f'` is a quadratic).
    pub fn least_slope(&self, low: f64, high: f64) -> (f64, f64) {
        let mut candidates = vec![low, high];
        match self {
            SpringLaw::Linear => {}
            SpringLaw::Polynomial(c) => {
                // f'' = sum_j (j+2)(j+1) c_j delta^j: its real roots (the companion matrix's
                // real eigenvalues) are where f' can have an interior minimum.
                let second: Vec<f64> = c
                    .iter()
                    .enumerate()
                    .map(|(j, &cj)| ((j + 2) * (j + 1)) as f64 * cj)
                    .collect();
                candidates.extend(
                    real_roots(&second)
                        .into_iter()
                        .filter(|r| (low..=high).contains(r)),
                );
            }
            SpringLaw::Table(table) => {
                for (i, &node) in table.compression.iter().enumerate() {
                    if (low..=high).contains(&node) {
                        candidates.push(node);
                    }
                    if i + 1 < table.compression.len() {
                        if let Some(critical) = table.slope_extremum(i) {
                            if (low..=high).contains(&critical) {
                                candidates.push(critical);
                            }
                        }
                    }
                }
            }
        }
        candidates
            .into_iter()
            .map(|delta| (self.evaluate(delta).1, delta))
            .fold((f64::INFINITY, low), |best, next| {
                if next.0 < best.0 {
                    next
                } else {
                    best
                }
            })
    }

    /// Check that the law stiffens (`f' > 0`) over compressions `low..=high` (mm), naming the
    /// place where it does not.
    pub fn check_stiffening(&self, low: f64, high: f64) -> Result<()> {
        let (slope, at) = self.least_slope(low, high);
        if slope > 0.0 {
            Ok(())
        } else {
            Err(Error::invalid(
                "spring_law",
                format!("compression {at} mm"),
                slope,
                format!(
                    "f' > 0 over the compressions {low}..{high} mm (a softening spring has no \
                     unique equilibrium)"
                ),
            ))
        }
    }
}

impl Table {
    /// Interval `i`'s width and its end forces and slopes, `(h, f0, f1, m0, m1)`.
    fn interval(&self, i: usize) -> (f64, f64, f64, f64, f64) {
        (
            self.compression[i + 1] - self.compression[i],
            self.force[i],
            self.force[i + 1],
            self.slope[i],
            self.slope[i + 1],
        )
    }

    fn evaluate(&self, delta: f64) -> (f64, f64, f64) {
        let (x, n) = (&self.compression, self.compression.len());
        if delta <= x[0] || delta >= x[n - 1] {
            // Linear beyond the measured range, with the end slope.
            let end = if delta <= x[0] { 0 } else { n - 1 };
            let step = delta - x[end];
            let (f, m) = (self.force[end], self.slope[end]);
            return (
                f + m * step,
                m,
                self.energy[end] + f * step + 0.5 * m * step * step,
            );
        }
        let i = x.partition_point(|&node| node <= delta) - 1;
        let (h, f0, f1, m0, m1) = self.interval(i);
        let t = (delta - x[i]) / h;
        let (h00, h10, h01, h11) = hermite(t);
        let force = h00 * f0 + h10 * h * m0 + h01 * f1 + h11 * h * m1;
        let (d00, d10, d01, d11) = hermite_slope(t);
        let slope = (d00 * f0 + d01 * f1) / h + d10 * m0 + d11 * m1;
        (force, slope, self.energy[i] + self.interval_energy(i, t))
    }

    /// `f''`: zero beyond the measured range (linear there); inside, the derivative of the
    /// interval's `f'` (`slope_extremum`'s quadratic) over `h^2`.
    fn curvature(&self, delta: f64) -> f64 {
        let (x, n) = (&self.compression, self.compression.len());
        if delta <= x[0] || delta >= x[n - 1] {
            return 0.0;
        }
        let i = x.partition_point(|&node| node <= delta) - 1;
        let (h, f0, f1, m0, m1) = self.interval(i);
        let t = (delta - x[i]) / h;
        ((12.0 * t - 6.0) * (f0 - f1) + (6.0 * t - 4.0) * h * m0 + (6.0 * t - 2.0) * h * m1)
            / (h * h)
    }

    /// `integral` of interval `i`'s cubic from its start to the fraction `t` of it.
    fn interval_energy(&self, i: usize, t: f64) -> f64 {
        let (h, f0, f1, m0, m1) = self.interval(i);
        // Antiderivatives of the Hermite basis in t, times h.
        let (t2, t3, t4) = (t * t, t * t * t, t * t * t * t);
        let a00 = t4 / 2.0 - t3 + t;
        let a10 = t4 / 4.0 - 2.0 * t3 / 3.0 + t2 / 2.0;
        let a01 = -t4 / 2.0 + t3;
        let a11 = t4 / 4.0 - t3 / 3.0;
        h * (a00 * f0 + a10 * h * m0 + a01 * f1 + a11 * h * m1)
    }

    /// Where interval `i`'s `f'` (a quadratic in t) has its extremum, if inside.
    fn slope_extremum(&self, i: usize) -> Option<f64> {
        let (h, f0, f1, m0, m1) = self.interval(i);
        // f'(t) h = (6t^2 - 6t)(f0 - f1) + (3t^2 - 4t + 1) h m0 + (3t^2 - 2t) h m1:
        // its derivative in t is (12t - 6)(f0 - f1) + (6t - 4) h m0 + (6t - 2) h m1.
        let a = 12.0 * (f0 - f1) + 6.0 * h * (m0 + m1);
        let b = -6.0 * (f0 - f1) - 4.0 * h * m0 - 2.0 * h * m1;
        if a == 0.0 {
            return None;
        }
        let t = -b / a;
        (0.0 < t && t < 1.0).then(|| self.compression[i] + t * h)
    }
}

/// The cubic Hermite basis at `t` in [0, 1].
fn hermite(t: f64) -> (f64, f64, f64, f64) {
    let (t2, t3) = (t * t, t * t * t);
    (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + t,
        -2.0 * t3 + 3.0 * t2,
        t3 - t2,
    )
}

/// The basis' derivatives in `t`.
fn hermite_slope(t: f64) -> (f64, f64, f64, f64) {
    let t2 = t * t;
    (
        6.0 * t2 - 6.0 * t,
        3.0 * t2 - 4.0 * t + 1.0,
        -6.0 * t2 + 6.0 * t,
        3.0 * t2 - 2.0 * t,
    )
}

/// PCHIP node slopes as SciPy's `PchipInterpolator` computes them: interior, the weighted
/// harmonic mean of the neighbouring secants (0 where they differ in sign or one is 0); ends,
/// the one-sided three-point estimate, limited to keep the shape.
fn pchip_slopes(x: &[f64], y: &[f64]) -> Vec<f64> {
    let n = x.len();
    let h: Vec<f64> = (0..n - 1).map(|i| x[i + 1] - x[i]).collect();
    let m: Vec<f64> = (0..n - 1).map(|i| (y[i + 1] - y[i]) / h[i]).collect();
    if n == 2 {
        return vec![m[0], m[0]];
    }
    let mut slope = vec![0.0; n];
    for k in 1..n - 1 {
        if m[k - 1] * m[k] > 0.0 {
            let w1 = 2.0 * h[k] + h[k - 1];
            let w2 = h[k] + 2.0 * h[k - 1];
            slope[k] = (w1 + w2) / (w1 / m[k - 1] + w2 / m[k]);
        }
    }
    let end = |h0: f64, h1: f64, m0: f64, m1: f64| {
        let d = ((2.0 * h0 + h1) * m0 - h0 * m1) / (h0 + h1);
        if d.signum() != m0.signum() {
            0.0
        } else if m0.signum() != m1.signum() && d.abs() > 3.0 * m0.abs() {
            3.0 * m0
        } else {
            d
        }
    };
    slope[0] = end(h[0], h[1], m[0], m[1]);
    slope[n - 1] = end(h[n - 2], h[n - 3], m[n - 2], m[n - 3]);
    slope
}

/// Real roots of `sum_j p[j] x^j` (trailing zeros allowed), from the companion matrix.
fn real_roots(p: &[f64]) -> Vec<f64> {
    let mut p = p.to_vec();
    while p.last() == Some(&0.0) {
        p.pop();
    }
    let degree = p.len().saturating_sub(1);
    if degree == 0 {
        return Vec::new();
    }
    let lead = p[degree];
    let companion = nalgebra::DMatrix::from_fn(degree, degree, |r, c| {
        if c == degree - 1 {
            -p[r] / lead
        } else if r == c + 1 {
            1.0
        } else {
            0.0
        }
    });
    companion
        .complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() <= 1e-9 * z.re.abs().max(1.0))
        .map(|z| z.re)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Long and overflowing polynomials are refused when made, not in a pose: a law of 100,000
    /// coefficients once asked for an 80 GB companion matrix in every configuration.
    #[test]
    fn polynomials_are_bounded_and_finite_when_made() {
        assert!(SpringLaw::polynomial(&[1e-12; MOST_COEFFICIENTS]).is_ok());
        let long = SpringLaw::polynomial(&vec![1e-12; 100_000]).unwrap_err();
        assert!(long.to_string().contains("at most 32"), "{long}");
        let huge = SpringLaw::polynomial(&[1e300]).unwrap_err();
        assert!(huge.to_string().contains("overflows"), "{huge}");
        let law = SpringLaw::polynomial(&[0.01]).unwrap();
        assert!(law.evaluate_checked(f64::NAN).is_err());
        assert!(law.evaluate_checked(1e300).is_err());
        assert_eq!(law.evaluate_checked(2.0).unwrap(), law.evaluate(2.0));
    }

    /// `W' = f`, `f'` is the slope of `f` and `f''` that of `f'`, by central differences, for
    /// every law.
    #[test]
    fn energy_and_slope_are_the_integral_and_derivative_of_the_force() {
        let laws = [
            SpringLaw::Linear,
            SpringLaw::polynomial(&[0.05, 0.01]).unwrap(),
            SpringLaw::table(&[-2.0, 0.0, 1.0, 2.5, 4.0], &[-1.5, 0.0, 1.2, 3.5, 7.0]).unwrap(),
        ];
        for law in &laws {
            for &delta in &[-3.0, -1.0, -0.2, 0.3, 1.7, 3.9, 5.0] {
                let h = 1e-5;
                let (f, slope, _) = law.evaluate(delta);
                let (fp, _, wp) = law.evaluate(delta + h);
                let (fm, _, wm) = law.evaluate(delta - h);
                assert!(
                    ((wp - wm) / (2.0 * h) - f).abs() < 1e-8,
                    "{law:?} at {delta}"
                );
                assert!(
                    ((fp - fm) / (2.0 * h) - slope).abs() < 1e-6,
                    "{law:?} at {delta}"
                );
                let (sp, sm) = (law.evaluate(delta + h).1, law.evaluate(delta - h).1);
                assert!(
                    ((sp - sm) / (2.0 * h) - law.curvature(delta)).abs() < 1e-6,
                    "{law:?} f'' at {delta}"
                );
            }
            let (f0, _, w0) = law.evaluate(0.0);
            assert_eq!((f0, w0), (0.0, 0.0));
        }
    }

    #[test]
    fn a_softening_polynomial_is_caught_where_it_softens() {
        // c = [-0.3]: f = delta - 0.3 delta^2, f' = 1 - 0.6 delta, 0 at 5/3 mm.
        let law = SpringLaw::polynomial(&[-0.3]).unwrap();
        assert!(law.check_stiffening(-1.0, 1.5).is_ok());
        let error = law.check_stiffening(-1.0, 2.0).unwrap_err().to_string();
        assert!(error.contains("compression 2 mm"), "{error}");
        // An interior minimum of f' (at a root of f''), against a fine scan.
        let law = SpringLaw::polynomial(&[0.0, -0.2, 0.03]).unwrap();
        let (least, at) = law.least_slope(-5.0, 5.0);
        let brute = (0..=10000)
            .map(|i| law.evaluate(-5.0 + i as f64 * 1e-3).1)
            .fold(f64::INFINITY, f64::min);
        assert!(
            (least - brute).abs() < 1e-6 && least <= brute + 1e-12,
            "{least} at {at}"
        );
    }

    #[test]
    fn tables_are_validated() {
        assert!(SpringLaw::table(&[0.0, 1.0], &[0.0, 1.0]).is_ok());
        for (x, y, needle) in [
            (vec![0.0], vec![0.0], "at least 2"),
            (vec![0.0, 1.0], vec![0.0], "one force per compression"),
            (
                vec![0.0, 1.0, 1.0],
                vec![0.0, 1.0, 2.0],
                "strictly increasing",
            ),
            (vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.5], "stiffens"),
            (vec![0.5, 1.0], vec![0.0, 1.0], "must contain 0"),
            (vec![0.0, 1.0], vec![0.2, 1.0], "unloaded"),
            (vec![0.0, f64::NAN], vec![0.0, 1.0], "finite"),
        ] {
            let error = SpringLaw::table(&x, &y).unwrap_err().to_string();
            assert!(error.contains(needle), "{error}");
        }
    }
}
