"""Extreme rings and geometry keep their precision or say so."""

from fractions import Fraction

import numpy as np
import pytest
import stiffarm


def _exact_k_eff(stiffness, angles):
    """K_eff = K - b^T A^-1 b in exact rational arithmetic of the given floats."""
    k = [Fraction(float(v)) for v in stiffness]
    c = [Fraction(float(np.cos(t))) for t in angles]
    s = [Fraction(float(np.sin(t))) for t in angles]
    axx = sum(ki * ci * ci for ki, ci in zip(k, c))
    axy = sum(ki * ci * si for ki, ci, si in zip(k, c, s))
    ayy = sum(ki * si * si for ki, si in zip(k, s))
    bx = sum(ki * ci for ki, ci in zip(k, c))
    by = sum(ki * si for ki, si in zip(k, s))
    det = axx * ayy - axy * axy
    quadratic = (ayy * bx * bx - 2 * axy * bx * by + axx * by * by) / det
    return sum(k) - quadratic


@pytest.mark.parametrize("ratio", [1.0, 1e2, 1e4, 1e6, 1e8, 1e9, 1e10, 1e11, 1e12])
@pytest.mark.parametrize("pivot_angle", [0.0, 1.0])
def test_a_dominant_spring_keeps_k_eff_to_full_precision(ratio, pivot_angle):
    # One spring `ratio` times stiffer than the rest: K_eq - b^T A^-1 b written directly
    # cancels (147% error at 1e9 in the issue); the pivot-frame form keeps every digit.
    angles = 2 * np.pi * np.arange(6) / 6 + pivot_angle
    arm = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0, spring_angles=angles)
    stiffness = np.ones(6)
    stiffness[0] = ratio
    pose = arm.forward(stiffness, 20.0, model=stiffarm.Model(lengths="exact", collisions="none"))
    exact = float(_exact_k_eff(stiffness, arm.spring_angles[0]))
    assert pose.segment_lengths[0] == pytest.approx(20.0, rel=1e-12)
    assert pose.tendon_force == pytest.approx(exact * 11.0, rel=1e-9)


def test_several_segments_with_dominant_springs_sum_to_the_tendon():
    arm = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0)
    rng = np.random.default_rng(3)
    stiffness = rng.uniform(0.5, 2.0, (3, 6))
    stiffness[0, 2] = 1e11
    stiffness[2, 5] = 1e9
    pose = arm.forward(stiffness, 60.0, model=stiffarm.Model.exact())
    assert pose.segment_lengths.sum() == pytest.approx(60.0, rel=1e-9)
    assert pose.tendon_force > 0


def test_a_tiny_spring_radius_does_not_overflow_into_a_straight_pose():
    # R = 1e-160 of l0: (l0 - d)/(2R) A^-1 b overflows a naive norm; the pose must be the
    # folded one at the plate limit, not a straight one flagged at_limit.
    arm = stiffarm.Arm(1, 3, 1.0, 1e-160, 1e-160)
    ring = [1.0, 2.0, 3.0]
    pose = arm.forward(ring, 0.5, model=stiffarm.Model.paper())
    lean = np.hypot(*pose.position[:2]) / 0.5
    assert pose.at_limit[0] and lean == pytest.approx(1.0)


@pytest.mark.parametrize("ratio", [1e6, 1e9, 1e12])
@pytest.mark.parametrize("index", [0, 2])
def test_the_paper_mode_tension_keeps_its_precision(ratio, index):
    # The paper-mode tension recomputed sum k r, which cancels for a dominant
    # spring; a free segment pulls with K_eff (l0 - d) exactly.
    arm = stiffarm.Arm(1, 6, 31.0, 25.0, 63.0)
    stiffness = np.ones(6)
    stiffness[index] = ratio
    pose = arm.forward(stiffness, 20.0, model=stiffarm.Model(lengths="paper", collisions="none"))
    exact = float(_exact_k_eff(stiffness, arm.spring_angles[0]))
    assert pose.tendon_force == pytest.approx(exact * 11.0, rel=1e-9)
