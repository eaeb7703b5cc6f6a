"""The loaded, nonlinear reference checked before anything is compared with it: it
reproduces the library's exact modes where those apply (linear springs, no load), and its
loads and laws obey hand physics."""

import numpy as np
import pytest
import reference_loaded as loaded
from stiffarm import Model


@pytest.mark.parametrize("seed", range(4))
def test_without_loads_it_is_the_exact_modes_minimum(seed, random_arm):
    rng = np.random.default_rng(16000 + seed)
    arm, stiffness, tendon = random_arm(rng, plate_factor=(2.0, 6.0))
    pose = arm.forward(stiffness, tendon, model=Model.exact())
    _, lengths, energy, potential = loaded.brute_force_loaded(
        stiffness,
        arm.rest_length,
        arm.spring_radius,
        arm.plate_radius,
        tendon,
        start_lengths=pose.segment_lengths * 0.9 + 0.1 * tendon / arm.n_segments,
    )
    # Compressed by the tendon, the one-sided tendon is taut, and the minimum is the library's.
    assert lengths.sum() == pytest.approx(tendon, rel=1e-6)
    assert potential == energy
    assert energy == pytest.approx(pose.energy, rel=1e-6)


def _straight_segment_shortening(law, force, stiffness):
    """A uniform ring on a slack tendon pushed down along its axis by ``force`` N: it stays
    straight and shortens by delta with sum(k) f(delta) = F."""
    position, lengths, _, _ = loaded.brute_force_loaded(
        np.full((1, 6), stiffness),
        10.0,
        8.0,
        16.0,
        20.0,  # longer than the rest length: slack
        law=law,
        tip_force=(0.0, 0.0, -force),
    )
    assert abs(position[0]) < 1e-6 and abs(position[1]) < 1e-6
    return 10.0 - lengths[0]


def test_a_downward_tip_force_on_a_slack_tendon_shortens_it_by_f_over_the_stiffness():
    k = 0.5
    shortening = _straight_segment_shortening(None, 0.3, k)
    assert shortening == pytest.approx(0.3 / (6 * k), rel=1e-6)
    # A stiffening polynomial law: sum(k) (delta + c delta^2) = F.
    c = 0.2
    shortening = _straight_segment_shortening(("polynomial", [c]), 1.2, k)
    expected = (-1.0 + np.sqrt(1.0 + 4.0 * c * 1.2 / (6 * k))) / (2.0 * c)
    assert shortening == pytest.approx(expected, rel=1e-6)
    # A tabulated straight line is the linear law.
    table = ("table", [-2.0, 0.0, 1.0, 3.0], [-2.0, 0.0, 1.0, 3.0])
    assert _straight_segment_shortening(table, 0.3, k) == pytest.approx(0.1, rel=1e-6)


def test_gravity_sags_a_horizontally_mounted_arm_towards_it():
    # Mounted on a wall, the arm's axis is the base z, horizontal; gravity along -x of the base.
    stiffness = np.full((3, 6), 1.0)
    unloaded, _, _, _ = loaded.brute_force_loaded(stiffness, 31.0, 25.0, 63.0, 80.0)
    sagged, _, _, _ = loaded.brute_force_loaded(
        stiffness, 31.0, 25.0, 63.0, 80.0, gravity=(-9.81, 0.0, 0.0), plate_mass=0.058
    )
    # SLSQP resolves positions to ~1e-5 mm on these flat minima.
    assert abs(unloaded[0]) < 1e-4
    assert sagged[0] < -1.0  # towards gravity (3.1 mm for 58 g plates at 1 N/mm springs)
    assert abs(sagged[1]) < 1e-4
