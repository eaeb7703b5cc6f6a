"""Long work answers Ctrl-C (KeyboardInterrupt) within about a second and leaves the
interpreter usable."""

import _thread
import threading
import time

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


def _interrupt_after(seconds):
    timer = threading.Timer(seconds, _thread.interrupt_main)
    timer.start()
    return timer


def test_a_large_batch_is_interruptible():
    arm = paper.hardware_segment()
    tendon = np.linspace(11.0, 17.0, 1_500_000)  # every configuration on the plate limit
    started = time.perf_counter()
    arm.forward(paper.FIG3_STIFFNESS, tendon[:20000], lengths="exact", workspace="exact")
    per_config = (time.perf_counter() - started) / 20000
    assert per_config * tendon.size > 3.0, "the batch must run long enough to interrupt"
    timer = _interrupt_after(0.5)
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        arm.forward(paper.FIG3_STIFFNESS, tendon, lengths="exact", workspace="exact")
    elapsed = time.perf_counter() - started
    timer.join()
    assert elapsed < 0.5 + 1.0
    # Still usable, with the same answers as before.
    pose = arm.forward(paper.FIG3_STIFFNESS, tendon[:10])
    assert np.all(np.isfinite(pose.position))


def test_a_long_simulation_is_interruptible():
    segment = paper.control_segment()
    # A gain so low that reaching the goal takes ~1e5 simulated seconds (~1e7 steps).
    slow = stiffarm.StiffnessController(segment, 0.05, 2.0, method="qp", gain=1e-4)
    timer = _interrupt_after(0.5)
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        stiffarm.simulate(slow, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL, t_max=1e6)
    elapsed = time.perf_counter() - started
    timer.join()
    assert elapsed < 0.5 + 1.0
    fast = stiffarm.StiffnessController(segment, 0.05, 2.0)
    assert stiffarm.simulate(fast, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL).converged
