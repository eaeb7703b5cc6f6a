"""Threads and scale-out: results do not depend on the thread count; Dask chunks work."""

import pickle
import threading

import numpy as np
import pytest
import stiffarm
from stiffarm import paper


@pytest.fixture
def restore_threads():
    before = stiffarm.get_threads()
    yield
    stiffarm.set_threads(before)


def test_thread_count_gives_bit_identical_results(restore_threads):
    arm = paper.hardware_arm()
    rng = np.random.default_rng(0)
    k = rng.uniform(0.5, 2.0, (30000, 3, 6))
    t = rng.uniform(40.0, 90.0, 30000)
    stiffarm.set_threads(1)
    assert stiffarm.get_threads() == 1
    serial = arm.forward(k, t, model=stiffarm.Model.exact())
    serial_jac = arm.jacobian(k, t, model=stiffarm.Model.paper())
    stiffarm.set_threads(2)
    parallel = arm.forward(k, t, model=stiffarm.Model.exact())
    for name in serial.keys():
        np.testing.assert_array_equal(serial[name], parallel[name])
    np.testing.assert_array_equal(
        serial_jac.position_by_stiffness,
        arm.jacobian(k, t, model=stiffarm.Model.paper()).position_by_stiffness,
    )
    with pytest.raises(ValueError, match="threads"):
        stiffarm.set_threads(0)


def test_threads_environment_variable():
    import os
    import subprocess
    import sys

    code = "import stiffarm; print(stiffarm.get_threads())"
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "STIFFARM_THREADS": "1"},
        check=True,
    )
    assert done.stdout.strip() == "1"


def test_many_python_threads_at_once_match_serial_calls():
    arm = paper.hardware_arm()
    rng = np.random.default_rng(1)
    inputs = [
        (rng.uniform(0.5, 2.0, (2000, 3, 6)), rng.uniform(40.0, 90.0, 2000)) for _ in range(8)
    ]
    expected = [arm.forward(k, t, model=stiffarm.Model.paper()).position for k, t in inputs]
    results = [None] * len(inputs)

    def work(i):
        k, t = inputs[i]
        results[i] = arm.forward(k, t, model=stiffarm.Model.paper()).position

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(inputs))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for got, want in zip(results, expected):
        np.testing.assert_array_equal(got, want)


def test_jacobian_and_simulate_from_many_threads_match_serial_calls():
    arm = paper.hardware_arm()
    segment = paper.control_segment()
    ctrl = stiffarm.StiffnessController(segment, 0.05, 2.0, model=stiffarm.Model.paper())
    rng = np.random.default_rng(3)
    jobs = [
        (
            rng.uniform(0.5, 2.0, (500, 3, 6)),
            rng.uniform(40.0, 90.0, 500),
            rng.uniform(0.05, 2.0, 6),
        )
        for _ in range(6)
    ]
    expected = [
        (
            arm.jacobian(k, t, model=stiffarm.Model.paper()).position_by_stiffness,
            stiffarm.simulate(ctrl, k0, paper.FIG5_GOAL).stiffness,
        )
        for k, t, k0 in jobs
    ]
    results = [None] * len(jobs)

    def work(i):
        k, t, k0 = jobs[i]
        results[i] = (
            arm.jacobian(k, t, model=stiffarm.Model.paper()).position_by_stiffness,
            stiffarm.simulate(ctrl, k0, paper.FIG5_GOAL).stiffness,
        )

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(jobs))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for (jac, run), (want_jac, want_run) in zip(results, expected):
        np.testing.assert_array_equal(jac, want_jac)
        np.testing.assert_array_equal(run, want_run)


def test_dask_apply_gufunc_on_chunked_arrays():
    da = pytest.importorskip("dask.array")
    arm = paper.hardware_arm()
    rng = np.random.default_rng(2)
    k = rng.uniform(0.5, 2.0, (10000, 3, 6))
    t = rng.uniform(40.0, 90.0, 10000)
    chunked_k = da.from_array(k, chunks=(2500, 3, 6))
    chunked_t = da.from_array(t, chunks=2500)
    position = da.apply_gufunc(
        lambda kk, tt: arm.forward(kk, tt, model=stiffarm.Model.paper()).position,
        "(s,v),()->(c)",
        chunked_k,
        chunked_t,
        output_dtypes=float,
        output_sizes={"c": 3},
    )
    np.testing.assert_array_equal(
        position.compute(scheduler="threads"),
        arm.forward(k, t, model=stiffarm.Model.paper()).position,
    )
    energy = da.apply_gufunc(
        lambda kk, tt: arm.forward(kk, tt, model=stiffarm.Model.paper()).energy,
        "(s,v),()->()",
        chunked_k,
        chunked_t,
        output_dtypes=float,
    )
    np.testing.assert_array_equal(
        energy.compute(scheduler="threads"), arm.forward(k, t, model=stiffarm.Model.paper()).energy
    )


def test_everything_a_worker_receives_pickles():
    arm = paper.hardware_arm()
    pose = arm.forward(paper.TABLE1["I"], 50.0, model=stiffarm.Model.paper())
    jac = arm.jacobian(paper.TABLE1["I"], 50.0, model=stiffarm.Model.paper())
    ctrl = stiffarm.StiffnessController(
        paper.control_segment(), 0.05, 2.0, model=stiffarm.Model.paper()
    )
    run = stiffarm.simulate(ctrl, paper.FIG5_INITIAL["case 2"], paper.FIG5_GOAL)
    for value in (arm, pose, jac, ctrl, run):
        again = pickle.loads(pickle.dumps(value))
        assert type(again) is type(value)
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(run)).stiffness, run.stiffness)
