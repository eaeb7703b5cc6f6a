"""Forked processes, process clusters, memory and dimensions."""

import multiprocessing
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

K = paper.TABLE1["I"]


def _forward_in_child(_):
    return float(
        paper.hardware_arm()
        .forward(np.ones((5000, 3, 6)), 50.0, model=stiffarm.Model.paper())
        .position[:, 2]
        .sum()
    )


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork is POSIX-only")
def test_a_fork_pool_after_a_parallel_batch_does_not_deadlock():
    # The parent's worker pool exists after a batch of more than one chunk; a forked child
    # must not wait for the parent's threads (it used to, forever).
    stiffarm.set_threads(2)
    expected = _forward_in_child(None)
    context = multiprocessing.get_context("fork")
    with context.Pool(2) as pool:
        result = pool.map_async(_forward_in_child, range(4))
        values = result.get(timeout=60)
    assert values == [expected] * 4


def test_a_process_cluster_of_workers():
    distributed = pytest.importorskip("distributed")
    import dask.array as da

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            tendon = da.linspace(40.0, 90.0, 4000, chunks=1000)
            arm = paper.hardware_arm()
            z = tendon.map_blocks(
                lambda t: arm.forward(K, t, model=stiffarm.Model.paper()).position[:, 2],
                dtype=float,
            )
            got, lengths = z.compute(scheduler=client), tendon.compute(scheduler=client)
    np.testing.assert_array_equal(
        got, arm.forward(K, lengths, model=stiffarm.Model.paper()).position[:, 2]
    )


def _child(script: str, limit_bytes: int = 0) -> subprocess.CompletedProcess:
    prelude = "import resource\n"
    if limit_bytes:
        prelude += f"resource.setrlimit(resource.RLIMIT_AS, ({limit_bytes}, {limit_bytes}))\n"
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(script)],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.slow
def test_a_broadcast_call_of_ten_million_costs_its_outputs_only():
    # 10M tendon lengths against one (3, 6) stiffness: the stiffness is indexed, not copied
    # 10M times (that was 1.44 GB more); peak memory is the outputs plus a small constant.
    done = _child("""
        import numpy as np, resource, stiffarm
        from stiffarm import paper
        arm = paper.hardware_arm()
        tendon = np.full(10_000_000, 50.0)
        before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        pose = arm.forward(paper.TABLE1["I"], tendon)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        outputs = sum(np.asarray(field).nbytes for field in (pose[name] for name in pose.keys()))
        print(peak - before, outputs)
    """)
    assert done.returncode == 0, done.stderr
    grown, outputs = map(int, done.stdout.split())
    assert grown <= outputs + 64 * 2**20, (grown, outputs)


def test_an_allocation_failure_is_a_memory_error_not_a_signal():
    done = _child(
        """
        import numpy as np, stiffarm
        from stiffarm import paper
        try:
            paper.hardware_arm().forward(paper.TABLE1["I"], np.full(50_000_000, 50.0))
        except MemoryError as error:
            print("MemoryError", error)
    """,
        limit_bytes=2 * 2**30,
    )
    assert done.returncode == 0, (done.returncode, done.stderr[-500:])
    assert done.stdout.startswith("MemoryError"), done.stdout


def test_a_broadcast_scalar_of_two_to_the_forty_is_a_memory_error():
    with pytest.raises(MemoryError):
        paper.hardware_arm().forward(
            K, np.broadcast_to(50.0, (2**40,)), model=stiffarm.Model.paper()
        )


def test_numpy_broadcast_views_are_indexed_correctly():
    arm = paper.hardware_arm()
    stiffness = np.broadcast_to(K, (7, 3, 6))
    tendon = np.linspace(40.0, 90.0, 7)
    np.testing.assert_array_equal(
        arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).position,
        arm.forward(np.ascontiguousarray(stiffness), tendon, model=stiffarm.Model.paper()).position,
    )
    columns = np.stack([K, 1.1 * K, 0.9 * K])  # (3, 3, 6) against (4, 1) tendons
    grid = arm.forward(columns, tendon[:4, None], model=stiffarm.Model.paper()).position
    for i in range(4):
        for j in range(3):
            np.testing.assert_array_equal(
                grid[i, j],
                arm.forward(columns[j], tendon[i], model=stiffarm.Model.paper()).position,
            )


@pytest.mark.parametrize("ndim, method", [(32, "forward"), (30, "frames")])
def test_more_than_numpy_s_dimensions_is_a_clear_error(ndim, method):
    arm = paper.hardware_arm()
    with pytest.raises(stiffarm.StiffarmError, match="tendon_length: .* at most 32") as info:
        getattr(arm, method)(K, np.full((1,) * ndim, 50.0))
    assert info.value.argument == "tendon_length"
