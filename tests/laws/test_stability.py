"""The stability report: each segment's energy in the twist and shear the paper's
constraints forbid, against central differences of an independent Eq. 7 (true spring-vector
norms, the top plate twisted and sheared explicitly with Rodrigues' formula)."""

import numpy as np
import pytest
import reference
import stiffarm


def _segment_energy(tip, stiffness, rest, radius, angles, twist, shear):
    """Eq. 7 of one segment whose top plate is turned by ``twist`` about its own normal and
    moved by ``shear`` (mm) along the base x and y axes turned by the inclination."""
    rho = np.hypot(tip[0], tip[1])
    if rho > 0:
        axis = np.array([-tip[1], tip[0], 0.0])
        inclination = np.arctan2(rho, tip[2])
        plate = reference.rodrigues(axis, 2 * inclination)
        half = reference.rodrigues(axis, inclination)
    else:
        plate = half = np.eye(3)
    plate = plate @ reference.rodrigues([0.0, 0.0, 1.0], twist)
    offset = half[:, 0] * shear[0] + half[:, 1] * shear[1]
    r = radius * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    springs = tip[None, :] + offset[None, :] + r @ plate.T - r
    return 0.5 * np.sum(stiffness * (rest - np.linalg.norm(springs, axis=1)) ** 2)


@pytest.mark.parametrize("seed", range(6))
def test_stability_terms_match_central_differences_of_eq7(seed):
    rng = np.random.default_rng(1600 + seed)
    n_segments = 1 + seed % 3
    arm = stiffarm.Arm(n_segments, 6, rest_length=20.0, spring_radius=8.0, plate_radius=20.0)
    stiffness = rng.uniform(0.3, 2.0, (n_segments, 6))
    tendon = 20.0 * n_segments * rng.uniform(0.5, 0.9)
    pose = arm.forward(stiffness, tendon, model=stiffarm.Model.exact())
    terms = arm.stability(stiffness, tendon, model=stiffarm.Model.exact())
    # Each segment's tip in its own frame, from the global frames.
    frames = arm.frames(stiffness, tendon, model=stiffarm.Model.exact())
    for i in range(n_segments):
        local = np.linalg.solve(frames[i], frames[i + 1])
        tip = local[:3, 3]
        assert np.linalg.norm(tip) == pytest.approx(pose.segment_lengths[i], rel=1e-9)
        angles = arm.spring_angles[i]

        def energy(q, i=i, tip=tip, angles=angles):
            return _segment_energy(tip, stiffness[i], 20.0, 8.0, angles, q[0], q[1:])

        h = np.array([1e-5, 1e-5, 1e-5])
        gradient = np.zeros(3)
        hessian = np.zeros((3, 3))
        for a in range(3):
            up, down = np.zeros(3), np.zeros(3)
            up[a], down[a] = h[a], -h[a]
            gradient[a] = (energy(up) - energy(down)) / (2 * h[a])
            for b in range(3):
                pp, pm, mp, mm = (np.zeros(3) for _ in range(4))
                pp[a] += h[a]
                pp[b] += h[b]
                pm[a] += h[a]
                pm[b] -= h[b]
                mp[a] -= h[a]
                mp[b] += h[b]
                mm[a] -= h[a]
                mm[b] -= h[b]
                hessian[a, b] = (energy(pp) - energy(pm) - energy(mp) + energy(mm)) / (
                    4 * h[a] * h[b]
                )
        analytic_gradient = np.array([terms["torque"][i], *terms["shear_force"][i]])
        analytic = np.zeros((3, 3))
        analytic[0, 0] = terms["torsional_stiffness"][i]
        analytic[0, 1:] = analytic[1:, 0] = terms["twist_shear"][i]
        analytic[1:, 1:] = terms["shear_stiffness"][i]
        scale = np.abs(hessian).max()
        np.testing.assert_allclose(analytic, hessian, atol=1e-4 * scale)
        np.testing.assert_allclose(analytic_gradient, gradient, atol=1e-6 * max(1.0, scale))
        assert terms["torsion_required"][i] == pytest.approx(max(0.0, -analytic[0, 0]))
        least = np.linalg.eigvalsh(analytic[1:, 1:]).min()
        assert terms["shear_required"][i] == pytest.approx(max(0.0, -least), abs=1e-12)


def test_the_fig3_ring_needs_torsional_support_when_compressed():
    # The closed form for a straight ring, and what compression costs in stability.
    arm = stiffarm.Arm(1, 6, rest_length=10.0, spring_radius=8.0, plate_radius=16.0)
    ring = np.full(6, 0.5)
    terms = arm.stability(ring, np.array([10.0, 8.0, 6.0]), model=stiffarm.Model.paper())
    d = np.array([10.0, 8.0, 6.0])
    expected = 3.0 * (10.0 - d) * 64.0 / d  # K (l0 - d) R^2 / d, K = 3 N/mm
    np.testing.assert_allclose(terms["torsion_required"][:, 0], expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(terms["shear_required"][:, 0], 3.0 * (10.0 - d) / d, atol=1e-12)
    assert terms["torsional_stiffness"].shape == (3, 1)
    assert terms["shear_stiffness"].shape == (3, 1, 2, 2)
