//! The rotation algebra of the tracker's frames: unit quaternions `[w, x, y, z]` (Hamilton
//! product, as everywhere in the library), their product matrices, the exponential of a
//! rotation vector with SO(3)'s left Jacobian, and the derivative of a rotated vector in the
//! quaternion's components: what the chain rule from the tip plate's pose to what a tracker
//! sees is written in.

use nalgebra::{Matrix3, Matrix3x4, Matrix4, Matrix4x3, Vector3, Vector4};

/// A quaternion `[w, x, y, z]`.
pub type Quaternion = Vector4<f64>;

/// Below this angle (rad) the exponential and the left Jacobian take their series: the
/// closed forms divide by the angle.
const SMALL_ANGLE: f64 = 1e-6;

/// `L(q)` with `q * p = L(q) p`.
pub fn left(q: &Quaternion) -> Matrix4<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix4::new(
        w, -x, -y, -z, //
        x, w, -z, y, //
        y, z, w, -x, //
        z, -y, x, w,
    )
}

/// `R(q)` with `p * q = R(q) p`.
pub fn right(q: &Quaternion) -> Matrix4<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix4::new(
        w, -x, -y, -z, //
        x, w, z, -y, //
        y, -z, w, x, //
        z, y, -x, w,
    )
}

/// The Hamilton product `a * b`.
pub fn multiply(a: &Quaternion, b: &Quaternion) -> Quaternion {
    left(a) * b
}

/// `[v]x` with `[v]x u = v x u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        0.0, -v.z, v.y, //
        v.z, 0.0, -v.x, //
        -v.y, v.x, 0.0,
    )
}

/// The unit quaternion of the rotation `exp([omega]x)`, angle `|omega|` rad.
pub fn from_rotation_vector(omega: &Vector3<f64>) -> Quaternion {
    let angle = omega.norm();
    if angle < 1e-12 {
        // cos(a/2) ~ 1 and sin(a/2)/a ~ 1/2, normalised.
        let q = Quaternion::new(1.0, 0.5 * omega.x, 0.5 * omega.y, 0.5 * omega.z);
        return q / (1.0 + 0.25 * angle * angle).sqrt();
    }
    let sine = (0.5 * angle).sin() / angle;
    Quaternion::new(
        (0.5 * angle).cos(),
        sine * omega.x,
        sine * omega.y,
        sine * omega.z,
    )
}

/// SO(3)'s left Jacobian: `exp(omega + delta) = exp(J_l(omega) delta) exp(omega)` to first
/// order in `delta`.
pub fn left_jacobian(omega: &Vector3<f64>) -> Matrix3<f64> {
    let angle = omega.norm();
    let w = skew(omega);
    let w2 = w * w;
    if angle < SMALL_ANGLE {
        return Matrix3::identity() + w * 0.5 + w2 / 6.0;
    }
    let a2 = angle * angle;
    Matrix3::identity()
        + w * ((1.0 - angle.cos()) / a2)
        + w2 * ((angle - angle.sin()) / (a2 * angle))
}

/// The rotation matrix of a unit quaternion.
pub fn rotation_matrix(q: &Quaternion) -> Matrix3<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// `R(q) v` written in the quaternion's components, `(w^2 - |u|^2) v + 2 (u.v) u + 2 w u x v`
/// (the rotation for a unit `q`; homogeneous of degree 2, so [`rotate_by_quaternion`] is its
/// derivative in every component).
pub fn rotate(q: &Quaternion, v: &Vector3<f64>) -> Vector3<f64> {
    let (w, u) = (q[0], Vector3::new(q[1], q[2], q[3]));
    v * (w * w - u.norm_squared()) + u * (2.0 * u.dot(v)) + u.cross(v) * (2.0 * w)
}

/// `d(R(q) v)/dq`, 3 x 4, of [`rotate`].
pub fn rotate_by_quaternion(q: &Quaternion, v: &Vector3<f64>) -> Matrix3x4<f64> {
    let (w, u) = (q[0], Vector3::new(q[1], q[2], q[3]));
    let by_w = v * (2.0 * w) + u.cross(v) * 2.0;
    let by_u =
        v * u.transpose() * -2.0 + Matrix3::identity() * (2.0 * u.dot(v)) + u * v.transpose() * 2.0
            - skew(v) * (2.0 * w);
    let mut out = Matrix3x4::zeros();
    out.set_column(0, &by_w);
    out.fixed_view_mut::<3, 3>(0, 1).copy_from(&by_u);
    out
}

/// `[0; I/2]`: a small turn `omega` applied on the left, `q <- exp(omega) q`, moves `q` by
/// `R(q) HALF omega`.
pub fn half() -> Matrix4x3<f64> {
    let mut out = Matrix4x3::zeros();
    for i in 0..3 {
        out[(i + 1, i)] = 0.5;
    }
    out
}

/// `d/ddelta` of `exp(omega + delta) * reference` at `delta = 0` (4 x 3): the turn is
/// `exp(J_l delta)` on the left of `q = exp(omega) reference`, so `R(q) HALF J_l(omega)`.
pub fn turned_by_rotation_vector(omega: &Vector3<f64>, reference: &Quaternion) -> Matrix4x3<f64> {
    let q = multiply(&from_rotation_vector(omega), reference);
    right(&q) * half() * left_jacobian(omega)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::Rng;

    fn random_vector(rng: &mut Rng, scale: f64) -> Vector3<f64> {
        Vector3::new(
            rng.uniform(-scale, scale),
            rng.uniform(-scale, scale),
            rng.uniform(-scale, scale),
        )
    }

    fn random_unit(rng: &mut Rng) -> Quaternion {
        from_rotation_vector(&random_vector(rng, 2.0))
    }

    #[test]
    fn products_and_matrices_agree() {
        let mut rng = Rng(3);
        for _ in 0..20 {
            let (a, b) = (random_unit(&mut rng), random_unit(&mut rng));
            let product = multiply(&a, &b);
            assert!((right(&b) * a - product).norm() < 1e-15);
            // The matrix of a product is the product of the matrices, and rotate is the matrix.
            let v = random_vector(&mut rng, 10.0);
            let composed = rotation_matrix(&a) * rotation_matrix(&b);
            assert!((rotation_matrix(&product) - composed).norm() < 1e-14);
            assert!((rotate(&product, &v) - composed * v).norm() < 1e-13);
            // Hand-checked case: a quarter turn about z takes x to y.
            let quarter =
                from_rotation_vector(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
            assert!((rotate(&quarter, &Vector3::x()) - Vector3::y()).norm() < 1e-15);
        }
    }

    #[test]
    fn the_exponential_is_a_rotation_by_the_vector() {
        let mut rng = Rng(5);
        for _ in 0..20 {
            let omega = random_vector(&mut rng, 2.0);
            let q = from_rotation_vector(&omega);
            assert!((q.norm() - 1.0).abs() < 1e-15);
            // The axis is fixed; a perpendicular vector turns by the angle.
            let axis = omega.normalize();
            assert!((rotate(&q, &axis) - axis).norm() < 1e-14);
            let across = axis.cross(&Vector3::new(0.3, -0.7, 0.2)).normalize();
            let turned = rotate(&q, &across);
            assert!((turned.dot(&across) - omega.norm().cos()).abs() < 1e-14);
        }
        // The series at tiny angles joins the closed form.
        let tiny = Vector3::new(3e-13, -1e-13, 2e-13);
        let q = from_rotation_vector(&tiny);
        assert!((q - Quaternion::new(1.0, 1.5e-13, -0.5e-13, 1e-13)).norm() < 1e-25);
    }

    #[test]
    fn the_left_jacobian_is_the_derivative_of_the_exponential() {
        // exp(omega + delta) ~ exp(J_l delta) exp(omega): the chain rule of every rotation
        // parameter of the tracker, against central differences, at ordinary and tiny angles.
        let mut rng = Rng(11);
        let h = 1e-6;
        for scale in [2.0, 1e-7] {
            for _ in 0..10 {
                let omega = random_vector(&mut rng, scale);
                let reference = random_unit(&mut rng);
                let analytic = turned_by_rotation_vector(&omega, &reference);
                for column in 0..3 {
                    let mut step = Vector3::zeros();
                    step[column] = h;
                    let plus = multiply(&from_rotation_vector(&(omega + step)), &reference);
                    let minus = multiply(&from_rotation_vector(&(omega - step)), &reference);
                    let central = (plus - minus) / (2.0 * h);
                    let error = (analytic.column(column) - central).norm();
                    assert!(error < 1e-9, "scale {scale}, column {column}: {error}");
                }
            }
        }
    }

    #[test]
    fn rotate_by_quaternion_is_the_derivative_of_rotate() {
        let mut rng = Rng(17);
        let h = 1e-6;
        for _ in 0..20 {
            // Any quaternion, not only unit ones: the derivative is of the written form.
            let q = random_unit(&mut rng) * rng.uniform(0.5, 1.5);
            let v = random_vector(&mut rng, 20.0);
            let analytic = rotate_by_quaternion(&q, &v);
            for column in 0..4 {
                let mut step = Quaternion::zeros();
                step[column] = h;
                let central = (rotate(&(q + step), &v) - rotate(&(q - step), &v)) / (2.0 * h);
                let error = (analytic.column(column) - central).norm();
                assert!(error < 1e-7 * v.norm(), "column {column}: {error}");
            }
        }
    }

    #[test]
    fn skew_is_the_cross_product() {
        let mut rng = Rng(23);
        let (a, b) = (random_vector(&mut rng, 3.0), random_vector(&mut rng, 3.0));
        assert!((skew(&a) * b - a.cross(&b)).norm() < 1e-14);
    }
}
