"""An independent NumPy/SciPy implementation of the paper's model, for checking the library.

Nothing here calls stiffarm. The segment pose is built from the constraints of Sec. II-A
(no torsion, no shear: the top plate turns by twice the inclination about the horizontal axis
perpendicular to the tilt) with Rodrigues' rotation formula, the springs from Eq. 2, and the
energy from Eq. 7 with true vector norms; the closed form of Eq. 13-14 is not used.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares


def spring_angles(n_springs) -> np.ndarray:
    """Spring angles of a ring: an array is used as given; a count ``N_v`` gives the evenly
    spaced ring with spring 1 on +x, index j at 2 pi j / N_v. (The paper prints 2 pi v / N_v,
    the same ring turned by one spring; its own descriptions fix spring 1 on +x: the Fig. 3
    ring has "lower stiffnesses in the -x direction", which only this numbering gives.)"""
    if np.ndim(n_springs) > 0:
        return np.asarray(n_springs, float)
    return 2.0 * np.pi * np.arange(int(n_springs)) / int(n_springs)


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    kx, ky, kz = axis / np.linalg.norm(axis)
    cross = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + np.sin(angle) * cross + (1.0 - np.cos(angle)) * cross @ cross


def segment_transform(tip: np.ndarray, thickness: float = 0.0) -> np.ndarray:
    """4x4 transform of a segment with top-plate centre ``tip`` under the constraints, then a
    rigid plate of ``thickness`` (mm) along the top plate's own z axis."""
    x, y, z = tip
    rho = np.hypot(x, y)
    t = np.eye(4)
    if rho > 0.0:
        inclination = np.arctan2(rho, z)
        t[:3, :3] = rodrigues([-y, x, 0.0], 2.0 * inclination)
    t[:3, 3] = tip
    plate = np.eye(4)
    plate[2, 3] = thickness
    return t @ plate


def spring_vectors(tip: np.ndarray, n_springs, spring_radius: float) -> np.ndarray:
    """Eq. 2: l_v = p + Rot(q) r_v - r_v, one row per spring (``n_springs`` a count or the
    ring's angles)."""
    theta = spring_angles(n_springs)
    r = spring_radius * np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=1)
    rot = segment_transform(tip)[:3, :3]
    return tip[None, :] + r @ rot.T - r


def signed_spring_lengths(tip: np.ndarray, n_springs, spring_radius: float) -> np.ndarray:
    """Eq. 2's spring vectors measured along the segment axis p / |p|. Without shear they are
    parallel to p, so this is +-|l_v|; negative means a spring pushed through zero length,
    which the plates forbid physically (where Eq. 7's |l_v| would reward it)."""
    return spring_vectors(tip, n_springs, spring_radius) @ (tip / np.linalg.norm(tip))


def segment_energy(tip, stiffness, rest_length, spring_radius, angles=None) -> float:
    """Eq. 7 for one segment, with the true spring lengths |l_v|."""
    ring = len(stiffness) if angles is None else angles
    lengths = np.linalg.norm(spring_vectors(np.asarray(tip, float), ring, spring_radius), axis=1)
    return 0.5 * float(np.sum(np.asarray(stiffness) * (rest_length - lengths) ** 2))


def tip_from_xi(xi: np.ndarray, length: float) -> np.ndarray:
    # Clipped so that a search wandering past |xi| = d sees a finite (if unphysical) value.
    return np.array([xi[0], xi[1], np.sqrt(max(length**2 - xi[0] ** 2 - xi[1] ** 2, 0.0))])


def brute_force_segment(stiffness, rest_length, spring_radius, length, angles=None) -> np.ndarray:
    """Minimise Eq. 7 over the tip at a fixed segment length; returns the tip (mm).

    Least squares on the residuals sqrt(k_v) (l0 - |l_v|), whose squared sum is twice the
    energy: this resolves the minimiser to ~1e-9 mm where minimising the energy directly
    cannot (it is flat to machine precision within ~1e-7 mm of the minimum).
    """
    stiffness = np.asarray(stiffness, float)
    weights = np.sqrt(stiffness)
    ring = len(stiffness) if angles is None else angles

    def residuals(xi):
        tip = tip_from_xi(xi, length)
        lengths = np.linalg.norm(spring_vectors(tip, ring, spring_radius), axis=1)
        return weights * (rest_length - lengths)

    start = np.array([1e-3 * length, 0.0])
    fit = least_squares(
        residuals,
        start,
        jac="3-point",
        method="trf",
        x_scale=length,
        xtol=1e-15,
        ftol=1e-15,
        gtol=1e-15,
        max_nfev=2000,
    )
    return tip_from_xi(fit.x, length)


def paper_lengths(stiffness, rest_length, tendon_length) -> tuple[np.ndarray, float]:
    """Eq. 17-18 as the paper writes them (per-segment rest lengths allowed)."""
    k_eq = np.asarray(stiffness, float).sum(axis=-1)
    rest = np.broadcast_to(np.asarray(rest_length, float), k_eq.shape)
    shortening = max(rest.sum() - tendon_length, 0.0)
    force = shortening / np.sum(1.0 / k_eq)
    return rest - force / k_eq, force


def compose(tips: list[np.ndarray], thickness=None) -> list[np.ndarray]:
    """Global plate transforms, base first: T_1, T_1 T_2, ... (plate thickness per segment)."""
    thickness = (
        np.zeros(len(tips)) if thickness is None else np.broadcast_to(thickness, (len(tips),))
    )
    frames = [np.eye(4)]
    for tip, t in zip(tips, thickness):
        frames.append(frames[-1] @ segment_transform(tip, t))
    return frames


def brute_force_arm(
    stiffness, rest_length, spring_radius, tendon_length, angles=None, thickness=None
):
    """The paper's multi-segment model: Eq. 18 lengths, each segment minimised by brute force.
    ``angles``: ``(n_segments, n_springs)`` spring angles (default ring when None);
    ``thickness``: per-segment top-plate thickness, mm.

    Returns (end-effector position, list of global frames, segment lengths, springs-in-series
    force of Eq. 18).
    """
    stiffness = np.asarray(stiffness, float)
    n_segments = stiffness.shape[0]
    rest = np.broadcast_to(np.asarray(rest_length, float), (n_segments,))
    radius = np.broadcast_to(np.asarray(spring_radius, float), (n_segments,))
    rings = [None] * n_segments if angles is None else list(np.asarray(angles, float))
    lengths, force = paper_lengths(stiffness, rest, tendon_length)
    tips = [
        brute_force_segment(stiffness[i], rest[i], radius[i], lengths[i], rings[i])
        for i in range(n_segments)
    ]
    frames = compose(tips, thickness)
    return frames[-1][:3, 3], frames, lengths, force


def rotation_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """[w, x, y, z] with w >= 0 (Shepperd's method)."""
    m = rot
    trace = np.trace(m)
    candidates = [trace, m[0, 0], m[1, 1], m[2, 2]]
    i = int(np.argmax(candidates))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + trace)
        q = [
            w,
            (m[2, 1] - m[1, 2]) / (4 * w),
            (m[0, 2] - m[2, 0]) / (4 * w),
            (m[1, 0] - m[0, 1]) / (4 * w),
        ]
    elif i == 1:
        x = 0.5 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [
            (m[2, 1] - m[1, 2]) / (4 * x),
            x,
            (m[0, 1] + m[1, 0]) / (4 * x),
            (m[0, 2] + m[2, 0]) / (4 * x),
        ]
    elif i == 2:
        y = 0.5 * np.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = [
            (m[0, 2] - m[2, 0]) / (4 * y),
            (m[0, 1] + m[1, 0]) / (4 * y),
            y,
            (m[1, 2] + m[2, 1]) / (4 * y),
        ]
    else:
        z = 0.5 * np.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = [
            (m[1, 0] - m[0, 1]) / (4 * z),
            (m[0, 2] + m[2, 0]) / (4 * z),
            (m[1, 2] + m[2, 1]) / (4 * z),
            z,
        ]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def tip_from_s(s: np.ndarray, length: float) -> np.ndarray:
    return length * np.array([s[0], s[1], np.sqrt(max(1.0 - s[0] ** 2 - s[1] ** 2, 0.0))])


def brute_force_disc(stiffness, rest_length, spring_radius, plate_radius, length):
    """Minimise Eq. 7 over the tip at a fixed length on the collision disc
    |s| <= min(d / (2 R_o), 1) (Eq. 3). Returns (tip, on_boundary).

    A convex function's minimum over a disc is its free minimum when that lies inside, and
    otherwise on the boundary circle, where it is a 1-D search over the azimuth.
    """
    from scipy.optimize import minimize_scalar

    radius = min(length / (2.0 * plate_radius), 1.0)
    free = brute_force_segment(stiffness, rest_length, spring_radius, length)
    if np.hypot(*free[:2]) / length <= radius and np.hypot(*free[:2]) < 0.999 * length:
        return free, False

    def on_circle(angle):
        s = radius * np.array([np.cos(angle), np.sin(angle)])
        return segment_energy(tip_from_s(s, length), stiffness, rest_length, spring_radius)

    grid = np.linspace(-np.pi, np.pi, 721)
    start = grid[np.argmin([on_circle(a) for a in grid])]
    best = minimize_scalar(
        on_circle, bounds=(start - 0.01, start + 0.01), method="bounded", options={"xatol": 1e-13}
    )
    s = radius * np.array([np.cos(best.x), np.sin(best.x)])
    return tip_from_s(s, length), True


def arm_energy(stiffness, rest_length, spring_radius, lengths, bending):
    """Eq. 7 of the whole arm for segment lengths d_i and bending s_i (= xi_i / d_i)."""
    return sum(
        segment_energy(
            tip_from_s(bending[i], lengths[i]), stiffness[i], rest_length[i], spring_radius[i]
        )
        for i in range(len(lengths))
    )


def brute_force_exact_lengths_free(
    stiffness, rest_length, spring_radius, tendon_length, start_lengths
):
    """The whole arm's minimum of Eq. 7 under sum d_i = l_t with free bending (no plates):
    least squares on every spring's residual over lengths d = l_t softmax(z) (positive, summing
    to the tendon) and bending s_1..s_N. Springs keep their sign (``signed_spring_lengths``):
    without plates, Eq. 7's |l_v| has spurious minima with springs pushed through zero."""
    stiffness = np.asarray(stiffness, float)
    n = stiffness.shape[0]
    weights = np.sqrt(stiffness)

    def unpack(z):
        w = np.exp(z[:n] - z[:n].max())
        return tendon_length * w / w.sum(), z[n:].reshape(n, 2)

    def residuals(z):
        lengths, bending = unpack(z)
        out = []
        for i in range(n):
            tip = tip_from_s(bending[i], lengths[i])
            springs = signed_spring_lengths(tip, stiffness.shape[1], spring_radius[i])
            out.append(weights[i] * (rest_length[i] - springs))
        return np.concatenate(out)

    z0 = np.concatenate([np.log(np.asarray(start_lengths, float)), np.full(2 * n, 1e-3)])
    fit = least_squares(
        residuals, z0, jac="3-point", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=20000
    )
    lengths, bending = unpack(fit.x)
    tips = [tip_from_s(bending[i], lengths[i]) for i in range(n)]
    return compose(tips)[-1][:3, 3], lengths, 0.5 * float(np.sum(fit.fun**2))


def brute_force_exact_with_plates(
    stiffness, rest_length, spring_radius, plate_radius, tendon_length, start_lengths
):
    """The whole arm's minimum of Eq. 7 under sum d_i = l_t, |s_i| <= d_i/(2 R_o), d_i >= 0,
    by SciPy's SLSQP (a general constrained solver: energies compare, positions to ~1e-5)."""
    from scipy.optimize import minimize

    stiffness = np.asarray(stiffness, float)
    n = stiffness.shape[0]

    def unpack(z):
        return z[:n], z[n:].reshape(n, 2)

    def energy(z):
        lengths, bending = unpack(z)
        return arm_energy(stiffness, rest_length, spring_radius, lengths, bending)

    constraints = [{"type": "eq", "fun": lambda z: np.sum(z[:n]) - tendon_length}]
    for i in range(n):
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda z, i=i: (
                    (z[i] / (2 * plate_radius[i])) ** 2 - z[n + 2 * i] ** 2 - z[n + 2 * i + 1] ** 2
                ),
            }
        )
    z0 = np.concatenate([np.asarray(start_lengths, float), np.zeros(2 * n)])
    fit = minimize(
        energy,
        z0,
        method="SLSQP",
        constraints=constraints,
        bounds=[(0, None)] * n + [(-1, 1)] * (2 * n),
        options={"ftol": 1e-16, "maxiter": 2000},
    )
    lengths, bending = unpack(fit.x)
    # SLSQP meets its constraints only to a tolerance, and a violated plate limit lowers the
    # energy: land the answer on the feasible set (lengths summing to the tendon, every tip
    # inside its disc) and report that point's energy, an honest upper bound of the minimum.
    lengths = np.maximum(lengths, 0.0) * tendon_length / np.maximum(lengths, 0.0).sum()
    for i in range(n):
        limit = min(lengths[i] / (2 * plate_radius[i]), 1.0)
        norm = np.hypot(*bending[i])
        if norm > limit:
            bending[i] = bending[i] * (limit / norm)
    tips = [tip_from_s(bending[i], lengths[i]) for i in range(n)]
    energy = arm_energy(stiffness, rest_length, spring_radius, lengths, bending)
    return compose(tips)[-1][:3, 3], lengths, float(energy)
