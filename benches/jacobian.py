"""Jacobian throughput against forward, for a 3-segment, 6-spring arm.

Run: python benches/jacobian.py [--batch N] [--repeat R]
Reports medians of R timed runs after a warm-up, all in this one process, as ratios to the
forward pass over the same batch. Nothing here is a pass/fail assertion.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
import stiffarm


def median_seconds(function, repeat):
    function()  # warm-up
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=200_000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    arm = stiffarm.Arm(
        n_segments=3, n_springs=6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0
    )
    stiffness = rng.uniform(0.5, 2.0, (args.batch, 3, 6))
    tendon = rng.uniform(40.0, 90.0, args.batch)
    at_limit = (
        arm.forward(stiffness, tendon, model=stiffarm.Model.paper()).at_limit.any(axis=-1).mean()
    )

    forward = median_seconds(
        lambda: arm.forward(stiffness, tendon, model=stiffarm.Model.paper()), args.repeat
    )
    jacobian = median_seconds(
        lambda: arm.jacobian(stiffness, tendon, model=stiffarm.Model.paper()), args.repeat
    )
    # Central differences over the 18 stiffnesses and the tendon need 2 * 19 forward passes;
    # 37 (one shared centre dropped) is the count for the 18 stiffnesses the issue names.
    fd_passes = 37

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, stiffarm {stiffarm.__version__}"
    )
    print(
        f"3-segment arm, {args.batch} configurations ({at_limit:.0%} with a segment at the "
        f"collision limit), median of {args.repeat}"
    )
    print(f"{'case':<34}{'total s':>10}{'ns/config':>11}{'x forward':>11}")
    rows = [
        ("forward", forward),
        ("jacobian (analytical, with pose)", jacobian),
        (f"central differences ({fd_passes} forwards)", fd_passes * forward),
    ]
    for name, seconds in rows:
        print(
            f"{name:<34}{seconds:>10.4f}{1e9 * seconds / args.batch:>11.1f}"
            f"{seconds / forward:>11.2f}"
        )


if __name__ == "__main__":
    main()
