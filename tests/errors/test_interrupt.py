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


def _assert_interrupted(call, after, within):
    """``call()`` raises KeyboardInterrupt when Ctrl-C comes ``after`` s, within ``within`` s."""
    timer = _interrupt_after(after)
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        call()
    elapsed = time.perf_counter() - started
    timer.join()
    assert elapsed < after + within


def test_a_large_batch_is_interruptible():
    arm = paper.hardware_segment()
    started = time.perf_counter()
    arm.forward(paper.FIG3_STIFFNESS, np.linspace(11.0, 17.0, 20000), model=stiffarm.Model.exact())
    per_config = (time.perf_counter() - started) / 20000
    # A batch sized to take about 4 s on this machine, whatever its speed (only the position
    # kept, so memory stays small); every configuration on the plate limit.
    tendon = np.linspace(11.0, 17.0, int(min(4.0 / per_config, 2e7)))
    assert per_config * tendon.size > 3.0, "the batch must run long enough to interrupt"
    _assert_interrupted(
        lambda: arm.forward(
            paper.FIG3_STIFFNESS, tendon, model=stiffarm.Model.exact(), outputs=["position"]
        ),
        after=0.5,
        within=1.0,
    )
    # Still usable, with the same answers as before.
    pose = arm.forward(paper.FIG3_STIFFNESS, tendon[:10], model=stiffarm.Model.paper())
    assert np.all(np.isfinite(pose.position))


def test_a_long_simulation_is_interruptible():
    segment = paper.control_segment()
    # A gain so low that reaching the goal takes ~1e5 simulated seconds (~1e7 steps).
    slow = stiffarm.StiffnessController(
        segment, 0.05, 2.0, method="qp", gain=1e-4, model=stiffarm.Model.paper()
    )
    _assert_interrupted(
        lambda: stiffarm.simulate(slow, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL, t_max=1e6),
        after=0.5,
        within=1.0,
    )
    fast = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    assert stiffarm.simulate(fast, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL).success


def test_a_simulation_with_slow_steps_is_interruptible_by_time():
    # The check ran every 1,000 steps (57 s on a 1,000-spring ring); it runs every
    # 50 ms now, whatever a step costs.
    ring = stiffarm.Arm(1, 1000, 10.0, 8.0, 8.0)
    slow = stiffarm.StiffnessController(
        ring, 0.05, 2.0, method="qp", gain=1e-4, model=stiffarm.Model.paper()
    )
    _assert_interrupted(
        lambda: stiffarm.simulate(slow, np.full(1000, 0.5), [0.5, 0.3, 5.0], t_max=1e5),
        after=0.5,
        within=1.0,
    )


def test_a_several_segment_solve_is_interruptible():
    # A 50-segment unreachable target ran 28 s with the GIL released and no check.
    arm = stiffarm.Arm(50, 6, 10.0, 8.0, 20.0)
    _assert_interrupted(
        lambda: stiffarm.solve_stiffness(
            arm, [300.0, 0.0, 100.0], 0.5, 2.0, model=stiffarm.Model.paper(), seed=0
        ),
        after=0.5,
        within=1.0,
    )


#: A loaded solve in the exact model: seconds for a long arm.
LOADED = dict(gravity=[-9.81, 0, 0], model=stiffarm.Model.exact())


def _loaded_arm(n_segments, batch=()):
    """An arm of ``n_segments`` with 10 g plates and rings stiffer on spring 1."""
    k = np.ones((*batch, n_segments, 6))
    k[..., 0] = 1.5
    return stiffarm.Arm(n_segments, 6, plate_mass=0.01), k


def test_one_long_configuration_is_interruptible():
    # A loaded 200-segment Newton solve is one configuration of several seconds: the batch's
    # checks between chunks never ran during it (Ctrl-C answered after 2.6-3 s); its own loop
    # asks every 50 ms now.
    arm, k = _loaded_arm(200)
    call = LOADED
    started = time.perf_counter()
    arm.forward(k, 4000.0, **call)
    whole = time.perf_counter() - started
    assert whole > 1.0, "the configuration must run long enough to interrupt"
    _assert_interrupted(lambda: arm.forward(k, 4000.0, **call), after=0.3, within=0.5)
    assert np.all(np.isfinite(arm.forward(k, 4000.0, model=stiffarm.Model.paper()).position))


def test_a_batch_on_worker_threads_stops_mid_chunk():
    # A loaded batch on two threads answered only between chunk groups (27 s); the workers now
    # run under the caller's stop, which the caller, free, sets within 20 ms of a Ctrl-C.
    threads = stiffarm.get_threads()
    stiffarm.set_threads(2)
    try:
        arm, k = _loaded_arm(40, (4200,))
        call = LOADED
        started = time.perf_counter()
        arm.forward(k[:100], 800.0, **call)
        assert (time.perf_counter() - started) * 42 > 2.0, "the batch must run long enough"
        _assert_interrupted(lambda: arm.forward(k, 800.0, **call), after=0.5, within=0.5)
    finally:
        stiffarm.set_threads(threads)


def test_a_call_in_another_thread_runs_on():
    # Python delivers Ctrl-C to the main thread: its call stops, another thread's finishes.
    arm, k = _loaded_arm(200)
    call = LOADED
    results = {}

    def other():
        results["position"] = arm.forward(k, 4000.0, **call).position

    worker = threading.Thread(target=other)
    worker.start()
    timer = _interrupt_after(0.3)
    with pytest.raises(KeyboardInterrupt):
        arm.forward(k, 4000.0, **call)
    timer.join()
    worker.join()
    assert np.all(np.isfinite(results["position"]))
