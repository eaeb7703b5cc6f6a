//! A second-order jet in up to three variables: a value with its exact gradient and Hessian,
//! carried through `+`, `*`, `sqrt`, `sin`, `cos` (forward-mode differentiation). The loaded
//! equilibrium (`crate::loaded`) writes each segment's frame (Eq. 32-33) and spring energy once
//! in these and gets the analytic first and second derivatives it needs without a hand-expanded
//! formula per entry; the paper model's Hessian (`crate::derivatives`) composes the same frames'
//! jets. It stands apart from both because the derivatives ask the loaded equilibrium for the
//! exact model's Hessian.

use std::ops::{Add, Mul, Neg, Sub};

use nalgebra::{Matrix3, Vector3};

/// `f` with `df/dz` and `d2f/dz2` in the segment's (up to three) variables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jet {
    /// The value.
    pub value: f64,
    /// The gradient.
    pub gradient: Vector3<f64>,
    /// The Hessian (symmetric).
    pub hessian: Matrix3<f64>,
}

impl Jet {
    /// A constant.
    pub fn constant(value: f64) -> Self {
        Jet {
            value,
            gradient: Vector3::zeros(),
            hessian: Matrix3::zeros(),
        }
    }

    /// Variable number `index` (0, 1 or 2) at `value`.
    pub fn variable(value: f64, index: usize) -> Self {
        let mut jet = Jet::constant(value);
        jet.gradient[index] = 1.0;
        jet
    }

    /// `g(self)` given `g`, `g'` and `g''` at `self.value` (the chain rule).
    pub fn compose(self, value: f64, first: f64, second: f64) -> Self {
        Jet {
            value,
            gradient: self.gradient * first,
            hessian: self.hessian * first + self.gradient * self.gradient.transpose() * second,
        }
    }

    /// The square root (of a positive value).
    pub fn sqrt(self) -> Self {
        let root = self.value.sqrt();
        self.compose(root, 0.5 / root, -0.25 / (root * self.value))
    }

    /// The cosine.
    pub fn cos(self) -> Self {
        let (sin, cos) = self.value.sin_cos();
        self.compose(cos, -sin, -cos)
    }

    /// The sine.
    pub fn sin(self) -> Self {
        let (sin, cos) = self.value.sin_cos();
        self.compose(sin, cos, -sin)
    }

    /// `self * factor` for a constant factor.
    pub fn scale(self, factor: f64) -> Self {
        Jet {
            value: self.value * factor,
            gradient: self.gradient * factor,
            hessian: self.hessian * factor,
        }
    }
}

impl Add for Jet {
    type Output = Jet;
    fn add(self, other: Jet) -> Jet {
        Jet {
            value: self.value + other.value,
            gradient: self.gradient + other.gradient,
            hessian: self.hessian + other.hessian,
        }
    }
}

impl Sub for Jet {
    type Output = Jet;
    fn sub(self, other: Jet) -> Jet {
        Jet {
            value: self.value - other.value,
            gradient: self.gradient - other.gradient,
            hessian: self.hessian - other.hessian,
        }
    }
}

impl Neg for Jet {
    type Output = Jet;
    fn neg(self) -> Jet {
        Jet {
            value: -self.value,
            gradient: -self.gradient,
            hessian: -self.hessian,
        }
    }
}

impl Add<f64> for Jet {
    type Output = Jet;
    fn add(mut self, other: f64) -> Jet {
        self.value += other;
        self
    }
}

impl Mul for Jet {
    type Output = Jet;
    fn mul(self, other: Jet) -> Jet {
        let cross = self.gradient * other.gradient.transpose();
        Jet {
            value: self.value * other.value,
            gradient: self.gradient * other.value + other.gradient * self.value,
            hessian: self.hessian * other.value
                + other.hessian * self.value
                + cross
                + cross.transpose(),
        }
    }
}

impl Mul<f64> for Jet {
    type Output = Jet;
    fn mul(self, factor: f64) -> Jet {
        self.scale(factor)
    }
}

/// One segment's frame in jets of its coordinates: the rotation of Eq. 32 in the bending
/// `s = (sx, sy)` (`c = sqrt(1 - |s|^2)` the inclination's cosine) and the translation to the
/// next frame, the chord `d (s, c)` (Eq. 11) then the top plate's `thickness` along its normal.
pub struct FrameJets {
    /// The rotation, row-major.
    pub rotation: [[Jet; 3]; 3],
    /// The translation to the next frame, in this frame's parent.
    pub translation: [Jet; 3],
    /// `sqrt(1 - |s|^2)`.
    pub cosine: Jet,
}

impl FrameJets {
    /// The frame of bending `(sx, sy)` and length `d`.
    pub fn new(sx: Jet, sy: Jet, d: Jet, thickness: f64) -> Self {
        let one = Jet::constant(1.0);
        let (xx, yy, xy) = (sx * sx, sy * sy, sx * sy);
        let c = (one - xx - yy).sqrt();
        // Each product once (the same bits as writing them out entry by entry).
        let (xy2, xc2, yc2) = (xy.scale(2.0), (sx * c).scale(2.0), (sy * c).scale(2.0));
        let rotation = [
            [one - xx.scale(2.0), -xy2, xc2],
            [-xy2, one - yy.scale(2.0), yc2],
            [-xc2, -yc2, one - (xx + yy).scale(2.0)],
        ];
        let translation = [
            d * sx + rotation[0][2].scale(thickness),
            d * sy + rotation[1][2].scale(thickness),
            d * c + rotation[2][2].scale(thickness),
        ];
        FrameJets {
            rotation,
            translation,
            cosine: c,
        }
    }

    /// The rotation's value.
    pub fn rotation_value(&self) -> Matrix3<f64> {
        Matrix3::from_fn(|r, c| self.rotation[r][c].value)
    }

    /// The frames of a chain of segments (Eq. 5): `rotations[f]` and `origins[f]`, `f = 0`
    /// the base and `f = i + 1` after segment `i`.
    pub fn compose<'a>(
        chain: impl IntoIterator<Item = &'a FrameJets>,
    ) -> (Vec<Matrix3<f64>>, Vec<Vector3<f64>>) {
        let (mut rotations, mut origins) = (vec![Matrix3::identity()], vec![Vector3::zeros()]);
        for (i, jets) in chain.into_iter().enumerate() {
            let t = Vector3::from_fn(|r, _| jets.translation[r].value);
            origins.push(origins[i] + rotations[i] * t);
            rotations.push(rotations[i] * jets.rotation_value());
        }
        (rotations, origins)
    }

    /// `dR/dz_a` and `dt/dz_a` of the frame.
    pub fn first_derivatives(&self, a: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (
            Matrix3::from_fn(|r, c| self.rotation[r][c].gradient[a]),
            Vector3::from_fn(|r, _| self.translation[r].gradient[a]),
        )
    }

    /// `d2R/dz_a dz_b` and `d2t/dz_a dz_b` of the frame.
    pub fn second_derivatives(&self, a: usize, b: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (
            Matrix3::from_fn(|r, c| self.rotation[r][c].hessian[(a, b)]),
            Vector3::from_fn(|r, _| self.translation[r].hessian[(a, b)]),
        )
    }

    /// `d/dz_a` of the point at `local` in the next frame (`t + R local`), in this frame's
    /// parent.
    pub fn point_velocity(&self, local: &Vector3<f64>, a: usize) -> Vector3<f64> {
        Vector3::from_fn(|r, _| {
            self.translation[r].gradient[a]
                + (0..3)
                    .map(|c| self.rotation[r][c].gradient[a] * local[c])
                    .sum::<f64>()
        })
    }

    /// `d2/dz_a dz_b` of the point at `local` in the next frame, in this frame's parent.
    pub fn point_acceleration(&self, local: &Vector3<f64>, a: usize, b: usize) -> Vector3<f64> {
        Vector3::from_fn(|r, _| {
            self.translation[r].hessian[(a, b)]
                + (0..3)
                    .map(|c| self.rotation[r][c].hessian[(a, b)] * local[c])
                    .sum::<f64>()
        })
    }

    /// The frame's angular velocity in coordinate `a`, in the base frame, given the rotation
    /// `parent` of the frame below: the axial vector of `parent (dR/dz_a R^T) parent^T`.
    /// Everything beyond this frame turns with it, so for a later segment's coordinate `b`
    /// `d2P/dz_a dz_b = omega_a x dP/dz_b`.
    pub fn angular_velocity(&self, parent: &Matrix3<f64>, a: usize) -> Vector3<f64> {
        let spin = self.first_derivatives(a).0 * self.rotation_value().transpose();
        parent * Vector3::new(spin[(2, 1)], spin[(0, 2)], spin[(1, 0)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `f(x, y, z) = sqrt(1 - x^2 - y^2) * cos(z) + x y`: the jet against central differences.
    #[test]
    fn derivatives_match_central_differences() {
        let f = |p: [f64; 3]| {
            let [x, y, z] = p.map(|v| v);
            (1.0 - x * x - y * y).sqrt() * z.cos() + x * y
        };
        let at = [0.3, -0.2, 0.7];
        let [x, y, z] = [0, 1, 2].map(|i| Jet::variable(at[i], i));
        let jet = ((Jet::constant(1.0) - x * x - y * y).sqrt() * z.cos()) + x * y;
        assert!((jet.value - f(at)).abs() < 1e-15);
        let h = 1e-4;
        for i in 0..3 {
            let shifted = |p: [f64; 3], j: usize, step: f64| {
                let mut q = p;
                q[j] += step;
                q
            };
            let first = (f(shifted(at, i, h)) - f(shifted(at, i, -h))) / (2.0 * h);
            assert!((jet.gradient[i] - first).abs() < 1e-8);
            for j in 0..3 {
                let second = (f(shifted(shifted(at, i, h), j, h))
                    - f(shifted(shifted(at, i, h), j, -h))
                    - f(shifted(shifted(at, i, -h), j, h))
                    + f(shifted(shifted(at, i, -h), j, -h)))
                    / (4.0 * h * h);
                assert!((jet.hessian[(i, j)] - second).abs() < 1e-6, "{i}{j}");
            }
        }
        let s = Jet::variable(0.4, 0).sin();
        assert!((s.hessian[(0, 0)] + 0.4f64.sin()).abs() < 1e-15);
    }
}
