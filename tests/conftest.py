import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

import stiffarm  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

# Property tests: a bounded number of examples in CI; HYPOTHESIS_PROFILE=long for a local soak.
settings.register_profile("ci", max_examples=40, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("long", max_examples=3000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

FIG3_STIFFNESS = np.array([1.93, 0.83, 0.62, 0.50, 0.60, 0.60])
TABLE1 = {
    "I": np.array([[1.57, 1.59, 1.63, 1.58, 1.60, 1.52],
                   [1.41, 1.51, 2.09, 2.35, 2.19, 1.42],
                   [1.27, 1.37, 1.83, 1.95, 1.86, 1.41]]),
    "II": np.array([[1.62, 1.60, 1.60, 0.58, 0.52, 0.52],
                    [2.08, 1.83, 2.35, 1.94, 2.19, 1.86],
                    [1.02, 1.37, 1.41, 1.42, 1.41, 1.27]]),
}
TABLE1_FINAL_TENDON = {"I": 33.0, "II": 28.0}


@pytest.fixture
def fig3_arm():
    return stiffarm.Arm(n_segments=1, n_springs=6, rest_length=31.0, spring_radius=25.0,
                        plate_radius=63.0)


@pytest.fixture
def table1_arm():
    return stiffarm.Arm(n_segments=3, n_springs=6, rest_length=31.0, spring_radius=25.0,
                        plate_radius=63.0)


def random_layout(rng, n_segments, n_springs):
    """Uneven spring angles per segment (each spring up to a third of the even spacing off its
    place), random ring offsets, and plates up to 6 mm thick."""
    even = 2.0 * np.pi * np.arange(n_springs) / n_springs
    jitter = rng.uniform(-1.0, 1.0, (n_segments, n_springs)) * (2.0 * np.pi / n_springs) / 3.0
    return dict(spring_angles=even + jitter, ring_offset=rng.uniform(-np.pi, np.pi, n_segments),
                plate_thickness=rng.uniform(0.0, 6.0, n_segments))


def random_arm(rng, n_segments=None, n_springs=None, plate_factor=(1.0, 3.0), layout=False):
    """A random arm with a random stiffness and a taut, admissible tendon length; with
    ``layout`` also uneven rings and thick plates (``random_layout``)."""
    n_segments = n_segments or int(rng.integers(1, 5))
    n_springs = n_springs or int(rng.choice([3, 4, 6, 8]))
    rest = rng.uniform(10.0, 40.0, n_segments)
    radius = rng.uniform(3.0, 30.0, n_segments)
    plate = radius * rng.uniform(*plate_factor, n_segments)
    extra = random_layout(rng, n_segments, n_springs) if layout else {}
    arm = stiffarm.Arm(n_segments, n_springs, rest, radius, plate, **extra)
    while True:
        stiffness = rng.uniform(0.3, 2.0, (n_segments, n_springs))
        tendon = rest.sum() * rng.uniform(0.45, 0.98)
        k_eq = stiffness.sum(axis=1)
        force = (rest.sum() - tendon) / np.sum(1.0 / k_eq)
        if np.all(rest - force / k_eq > 0.05 * rest):
            return arm, stiffness, tendon
