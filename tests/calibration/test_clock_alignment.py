"""Aligning an encoder log's clock with a take's: synthetic logs with a known offset (the
take's tip from ``tests/experiment.py``, the log sampled on its own clock and rate, with an
encoder zero and noise of its own)."""

import warnings

import numpy as np
import pytest
import stiffarm
from experiment import Truth, observe

TAKE = np.arange(0.0, 30.0, 1 / 120)  # a 120 Hz take, s
LOG = np.arange(-8.0, 45.0, 1 / 200)  # a 200 Hz log on its own clock, s


def _unequal_cycles(t):
    """A sweep whose cycles differ, mm: no offset but the true one lines it up."""
    return 65 + 20 * np.sin(2 * np.pi * t / 7.0) + 8 * np.sin(2 * np.pi * t / 2.9 + 1.0)


@pytest.mark.parametrize("offset, seed", [(2.37, 0), (-5.1, 1), (13.004, 2), (0.0021, 3)])
def test_a_known_offset_is_recovered_to_a_fraction_of_a_frame(offset, seed):
    rng = np.random.default_rng(seed)
    take = observe(Truth(), _unequal_cycles(TAKE), rng)  # 0.5 mm of tracker noise
    encoder = _unequal_cycles(LOG + offset) + 3.0 + rng.normal(0.0, 0.05, LOG.size)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        found = stiffarm.io.align_clock(LOG, encoder, TAKE, take.position)
    assert found.success and found.status == "aligned", found.message
    # Within a quarter of the take's frame (measured: 0.06-1.2 ms of its 8.3 ms).
    assert abs(found.offset - offset) < 0.25 / 120, found.offset - offset
    # The log at the take's times is the encoder's reading there, NaN where it has none.
    covered = (TAKE - found.offset >= LOG[0]) & (TAKE - found.offset <= LOG[-1])
    np.testing.assert_array_equal(np.isnan(found.tendon_length), ~covered)
    np.testing.assert_allclose(
        found.tendon_length[covered], _unequal_cycles(TAKE[covered]) + 3.0, atol=0.25
    )


def test_a_periodic_sweep_is_ambiguous_until_the_search_is_narrowed():
    def periodic(t):
        return 65 + 20 * np.sin(2 * np.pi * t / 5.0)

    take = observe(Truth(), periodic(TAKE), np.random.default_rng(4))
    with pytest.warns(UserWarning, match="align_clock: offsets far apart correlate alike"):
        wide = stiffarm.io.align_clock(LOG, periodic(LOG + 1.3), TAKE, take.position)
    assert wide.status == "ambiguous" and not wide.success
    assert abs((wide.offset - 1.3) / 5.0 - round((wide.offset - 1.3) / 5.0)) < 0.01  # a period off
    narrow = stiffarm.io.align_clock(
        LOG, periodic(LOG + 1.3), TAKE, take.position, guess=1.0, max_offset=2.0
    )
    assert narrow.success and abs(narrow.offset - 1.3) < 0.25 / 120


def test_a_log_of_another_take_does_not_match_and_bad_times_are_named():
    rng = np.random.default_rng(5)
    take = observe(Truth(), _unequal_cycles(TAKE), rng)
    with pytest.warns(UserWarning, match="no offset correlates"):
        other = stiffarm.io.align_clock(LOG, rng.normal(60, 10, LOG.size), TAKE, take.position)
    assert other.status == "no_match"
    with pytest.raises(stiffarm.StiffarmError, match="log_time: sample 3 is not after"):
        stiffarm.io.align_clock([0, 1, 2, 2, 3], np.ones(5), TAKE, take.position)
    with pytest.raises(stiffarm.StiffarmError, match=r"position: expected shape \(3600, 3\)"):
        stiffarm.io.align_clock(LOG, np.ones(LOG.size), TAKE, take.position[:10])
    with pytest.raises(stiffarm.StiffarmError, match="max_offset: no offset within 1 s"):
        stiffarm.io.align_clock(
            LOG, np.ones(LOG.size), TAKE, take.position, guess=100.0, max_offset=1.0
        )
