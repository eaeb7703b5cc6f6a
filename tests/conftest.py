import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

import stiffarm  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

# Property tests: a bounded number of examples in CI; HYPOTHESIS_PROFILE=long for a local soak.
settings.register_profile(
    "ci", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "long", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# The paper's data (Fig. 3, Table I) come from `stiffarm.paper`, the one copy of them.


@pytest.fixture
def fig3_arm():
    """The paper's one-segment hardware arm (Fig. 3)."""
    return stiffarm.Arm(
        n_segments=1, n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0
    )


@pytest.fixture
def table1_arm():
    """The paper's three-segment hardware arm (Table I)."""
    return stiffarm.Arm(
        n_segments=3, n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0
    )


@pytest.fixture
def random_arm():
    """``random_arm(rng, n_segments=None, n_springs=None, plate_factor=(1, 3), layout=False)``
    -> ``(arm, stiffness, tendon)``: see ``_random_arm``."""
    return _random_arm


@pytest.fixture
def random_layout():
    """``random_layout(rng, n_segments, n_springs)`` -> keyword arguments of ``Arm``."""
    return _random_layout


def _random_layout(rng, n_segments, n_springs):
    """Uneven spring angles per segment (each spring up to a third of the even spacing off its
    place), random ring offsets, and plates up to 6 mm thick."""
    even = 2.0 * np.pi * np.arange(n_springs) / n_springs
    jitter = rng.uniform(-1.0, 1.0, (n_segments, n_springs)) * (2.0 * np.pi / n_springs) / 3.0
    return dict(
        spring_angles=even + jitter,
        ring_offset=rng.uniform(-np.pi, np.pi, n_segments),
        plate_thickness=rng.uniform(0.0, 6.0, n_segments),
    )


def _random_arm(rng, n_segments=None, n_springs=None, plate_factor=(1.0, 3.0), layout=False):
    """A random arm with a random stiffness and a taut, admissible tendon length; with
    ``layout`` also uneven rings and thick plates (``random_layout``)."""
    n_segments = n_segments or int(rng.integers(1, 5))
    n_springs = n_springs or int(rng.choice([3, 4, 6, 8]))
    rest = rng.uniform(10.0, 40.0, n_segments)
    radius = rng.uniform(3.0, 30.0, n_segments)
    plate = radius * rng.uniform(*plate_factor, n_segments)
    extra = _random_layout(rng, n_segments, n_springs) if layout else {}
    arm = stiffarm.Arm(n_segments, n_springs, rest, radius, plate, **extra)
    for _draw in range(1000):  # bounded: fails, never hangs
        stiffness = rng.uniform(0.3, 2.0, (n_segments, n_springs))
        tendon = rest.sum() * rng.uniform(0.45, 0.98)
        k_eq = stiffness.sum(axis=1)
        force = (rest.sum() - tendon) / np.sum(1.0 / k_eq)
        if np.all(rest - force / k_eq > 0.05 * rest):
            return arm, stiffness, tendon
    else:
        raise AssertionError("no draw met the conditions in 1000 tries")
