//! One segment's equilibrium at a fixed length under any stiffening spring law: the
//! bending that minimises its energy on the plate-collision disc, and the reduced energy's
//! slope and curvature in the length, which a whole-arm length balance needs. The linear law's
//! closed forms (`disc`, `lengths`) are the special case; this is what a nonlinear law uses.
//!
//! Under the paper's constraints spring `v`'s length is exactly `d - 2R e_v . s` (Eq. 35), so
//! with `delta_v = l0 - d + 2R e_v . s` the energy `E = sum_v k_v W(delta_v)` has
//! `grad_s E = 2R sum k f e_v`, `H = 4R^2 sum k f' e_v e_v^T` (positive definite for a law
//! with `f' > 0` on a ring that spans the plane), `dE/dd = -sum k f`: no second derivative of
//! the law is needed anywhere below.

use std::cell::Cell;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::model::{SegmentGeometry, SpringLaw};

/// A segment's ring under a law.
pub struct LawSegment<'a> {
    /// The geometry.
    pub geometry: &'a SegmentGeometry,
    /// The ring's unit directions `e_v`.
    pub directions: &'a [[f64; 2]],
    /// The ring's stiffnesses, N/mm.
    pub stiffness: &'a [f64],
    /// The law.
    pub law: &'a SpringLaw,
    /// The last minimiser found: where the next solve starts (the searches call `minimum`
    /// at nearby lengths again and again).
    last: Cell<Vector2<f64>>,
}

/// The minimum at one length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawMinimum {
    /// The bending `s = xi / d`.
    pub s: Vector2<f64>,
    /// The disc's multiplier (`grad_s E + mu s = 0`; 0 inside).
    pub mu: f64,
    /// The energy, N mm.
    pub energy: f64,
    /// `e'(d)`: minus the segment's push on the tendon, N.
    pub slope: f64,
    /// `e''(d)`, N/mm (positive: the reduced energy is convex).
    pub curvature: f64,
}

/// `(E, grad_s E, H, sum k f, sum k f', c = 2R sum k f' e_v)` at `(d, s)`.
struct Local {
    energy: f64,
    gradient: Vector2<f64>,
    hessian: Matrix2<f64>,
    push: f64,
    axial: f64,
    cross: Vector2<f64>,
}

impl<'a> LawSegment<'a> {
    /// A segment's ring under `law`.
    pub fn new(
        geometry: &'a SegmentGeometry,
        directions: &'a [[f64; 2]],
        stiffness: &'a [f64],
        law: &'a SpringLaw,
    ) -> Self {
        LawSegment {
            geometry,
            directions,
            stiffness,
            law,
            last: Cell::new(Vector2::zeros()),
        }
    }

    fn local(&self, length: f64, s: Vector2<f64>) -> Local {
        let r = self.geometry.spring_radius;
        let mut local = Local {
            energy: 0.0,
            gradient: Vector2::zeros(),
            hessian: Matrix2::zeros(),
            push: 0.0,
            axial: 0.0,
            cross: Vector2::zeros(),
        };
        for (&k, &[cx, cy]) in self.stiffness.iter().zip(self.directions) {
            let e = Vector2::new(cx, cy);
            let delta = self.geometry.rest_length - length + 2.0 * r * e.dot(&s);
            let (f, slope, w) = self.law.evaluate(delta);
            local.energy += k * w;
            local.gradient += e * (2.0 * r * k * f);
            local.hessian += e * e.transpose() * (4.0 * r * r * k * slope);
            local.push += k * f;
            local.axial += k * slope;
            local.cross += e * (2.0 * r * k * slope);
        }
        local
    }

    /// The free minimum by Newton's method with a backtracking line search from `start`
    /// (convex: it converges; kept within `|s| <= 1`).
    fn free_minimum(&self, length: f64, start: Vector2<f64>) -> Option<Vector2<f64>> {
        let mut s = start;
        for _ in 0..100 {
            let here = self.local(length, s);
            let step = -here.hessian.try_inverse()? * here.gradient;
            if step.norm() <= 1e-15 * (1.0 + s.norm()) {
                return Some(s);
            }
            let mut t = 1.0;
            loop {
                let next = s + step * t;
                // Near the minimum the energy changes below its rounding: there Newton's full
                // step is taken on trust (quadratic convergence), elsewhere it must descend.
                let near = step.norm() <= 1e-6 * (1.0 + s.norm());
                if next.norm() < 1.0
                    && (near
                        || self.local(length, next).energy
                            <= here.energy + 1e-4 * t * here.gradient.dot(&step))
                {
                    s = next;
                    break;
                }
                t *= 0.5;
                if t < 1e-20 {
                    return Some(s);
                }
            }
        }
        Some(s)
    }

    /// The minimum on the circle `|s| = radius`, by Newton's method on its angle from
    /// `angle`, guarded to descend.
    fn boundary_minimum(&self, length: f64, radius: f64, mut angle: f64) -> Vector2<f64> {
        let at = |angle: f64| Vector2::new(angle.cos(), angle.sin()) * radius;
        for _ in 0..200 {
            let s = at(angle);
            let here = self.local(length, s);
            let tangent = Vector2::new(-angle.sin(), angle.cos()) * radius;
            let first = here.gradient.dot(&tangent);
            let second = tangent.dot(&(here.hessian * tangent)) - here.gradient.dot(&s);
            let step = if second > 0.0 {
                -first / second
            } else {
                -first.signum() * 0.1
            };
            let mut t = 1.0;
            loop {
                let next = angle + step * t;
                let near = second > 0.0 && step.abs() <= 1e-6;
                if near || self.local(length, at(next)).energy <= here.energy {
                    angle = next;
                    break;
                }
                t *= 0.5;
                if t < 1e-20 {
                    return s;
                }
            }
            if (step * t).abs() <= 1e-15 {
                break;
            }
        }
        at(angle)
    }

    /// The energy's minimum over `|s| <= radius` at `length` (mm) and its derivatives in the
    /// length, by implicit differentiation of the optimality conditions (interior:
    /// `grad E = 0`; on the disc: `grad E + mu s = 0`, `|s| = sigma(d)`).
    pub fn minimum(&self, length: f64, radius: f64) -> Option<LawMinimum> {
        // Warm: from the last minimiser, pulled inside the unit disc Newton keeps to.
        let start = self.last.get();
        let start = if start.norm() < 0.99 {
            start
        } else {
            start * (0.99 / start.norm())
        };
        let free = self.free_minimum(length, start)?;
        let here = self.local(length, free);
        if free.norm() <= radius {
            self.last.set(free);
            // e'' = sum k f' - c^T H^-1 c (H ds/dd = c).
            let curvature =
                here.axial - here.cross.dot(&(here.hessian.try_inverse()? * here.cross));
            return Some(LawMinimum {
                s: free,
                mu: 0.0,
                energy: here.energy,
                slope: -here.push,
                curvature,
            });
        }
        let s = self.boundary_minimum(length, radius, free.y.atan2(free.x));
        self.last.set(free);
        let here = self.local(length, s);
        let mu = (-here.gradient.dot(&s) / (radius * radius)).max(0.0);
        let sigma_slope = self.geometry.max_inclination_slope(length);
        // [H + mu I, s; s^T, 0] [ds/dd; dmu/dd] = [c; sigma sigma'].
        let h = here.hessian;
        let system = Matrix3::new(
            h[(0, 0)] + mu,
            h[(0, 1)],
            s.x,
            h[(1, 0)],
            h[(1, 1)] + mu,
            s.y,
            s.x,
            s.y,
            0.0,
        );
        let right = Vector3::new(here.cross.x, here.cross.y, radius * sigma_slope);
        let solution = system.lu().solve(&right)?;
        let (ds, dmu) = (Vector2::new(solution.x, solution.y), solution.z);
        Some(LawMinimum {
            s,
            mu,
            energy: here.energy,
            slope: -here.push - mu * radius * sigma_slope,
            curvature: here.axial
                - here.cross.dot(&ds)
                - sigma_slope * (radius * dmu + mu * sigma_slope),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::super::disc::disc_minimum;
    use super::*;
    use crate::paper::RingSums;
    use crate::test_support::{even_ring, Rng};

    /// The linear law is the closed form's minimum (`disc_minimum`), free and on the disc.
    #[test]
    fn the_linear_law_is_the_closed_forms_minimum() {
        let mut rng = Rng(21);
        let (mut free, mut limited) = (0, 0);
        for _ in 0..200 {
            let geometry =
                SegmentGeometry::new(rng.uniform(8.0, 30.0), rng.uniform(3.0, 20.0), 0.0);
            let geometry = SegmentGeometry {
                plate_radius: geometry.spring_radius * rng.uniform(1.0, 3.0),
                ..geometry
            };
            let directions = even_ring(6, rng.uniform(0.0, 1.0));
            let stiffness: Vec<f64> = (0..6).map(|_| rng.uniform(0.05, 2.0)).collect();
            let length = geometry.rest_length * rng.uniform(0.3, 0.98);
            let radius = geometry.max_inclination_sine(length);
            let sums = RingSums::new(&stiffness, &directions);
            let (s, mu) = disc_minimum(&sums, &geometry, length, radius);
            let law = SpringLaw::Linear;
            let segment = LawSegment::new(&geometry, &directions, &stiffness, &law);
            let minimum = segment.minimum(length, radius).unwrap();
            assert!((minimum.s - s).norm() < 1e-10, "{:?} vs {s:?}", minimum.s);
            assert!((minimum.mu - mu).abs() < 1e-8 * (1.0 + mu));
            if mu == 0.0 {
                free += 1;
                let k_eff = sums.effective_axial_stiffness();
                assert!((minimum.curvature - k_eff).abs() < 1e-9 * k_eff);
            } else {
                limited += 1;
            }
        }
        assert!(
            free > 20 && limited > 20,
            "{free} free, {limited} on the disc"
        );
    }

    /// A stiffening nonlinear law: `e'` and `e''` against central differences of the minimum
    /// energy, free and on the disc, and the optimality conditions.
    #[test]
    fn a_nonlinear_laws_derivatives_match_central_differences() {
        let mut rng = Rng(22);
        let laws = [
            SpringLaw::polynomial(&[0.05, 0.004]).unwrap(),
            SpringLaw::table(&[-3.0, 0.0, 2.0, 5.0, 9.0], &[-2.5, 0.0, 2.4, 7.5, 19.0]).unwrap(),
        ];
        let (mut free, mut limited) = (0, 0);
        for trial in 0..120 {
            let law = &laws[trial % 2];
            let geometry = SegmentGeometry::new(20.0, 8.0, 8.0 * rng.uniform(1.0, 1.6));
            let directions = even_ring(6, 0.3);
            // Uneven rings and small plates: enough of these meet the disc (asserted below).
            let stiffness: Vec<f64> = (0..6).map(|_| rng.uniform(0.05, 3.0)).collect();
            let length = rng.uniform(5.0, 14.0);
            let segment = LawSegment::new(&geometry, &directions, &stiffness, law);
            let at = |d: f64| {
                segment
                    .minimum(d, geometry.max_inclination_sine(d))
                    .unwrap()
            };
            let here = at(length);
            let local = segment.local(length, here.s);
            if here.mu == 0.0 {
                free += 1;
                assert!(local.gradient.norm() < 1e-9 * (1.0 + local.push.abs()));
            } else {
                limited += 1;
                let radius = geometry.max_inclination_sine(length);
                assert!((here.s.norm() - radius).abs() < 1e-12);
                assert!((local.gradient + here.s * here.mu).norm() < 1e-8 * local.gradient.norm());
            }
            let h = 1e-5 * length;
            let slope = (at(length + h).energy - at(length - h).energy) / (2.0 * h);
            let curvature = (at(length + h).slope - at(length - h).slope) / (2.0 * h);
            assert!(
                (here.slope - slope).abs() < 1e-6 * here.slope.abs().max(1.0),
                "{trial}"
            );
            assert!(
                (here.curvature - curvature).abs() < 1e-5 * here.curvature.abs().max(1.0),
                "{trial}: {} vs {curvature}",
                here.curvature
            );
            assert!(here.curvature > 0.0);
        }
        assert!(
            free > 10 && limited > 10,
            "{free} free, {limited} on the disc"
        );
    }
}
