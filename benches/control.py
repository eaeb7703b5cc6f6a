"""Control-step cost: qp and pinv steps against scipy.optimize.lsq_linear, and the
paper's 40-trial experiment (Sec. V-B), timed in one process on this machine.

Run: python benches/control.py  (needs scipy). Medians after a warm-up; no pass/fail.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np
import stiffarm
from scipy.optimize import lsq_linear

K_MIN, K_MAX = 0.05, 2.0


def per_call(function, calls=2000, repeat=5):
    function()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        samples.append((time.perf_counter() - start) / calls)
    return statistics.median(samples)


def main() -> None:
    arm = stiffarm.Arm(1, 6, rest_length=10.0, spring_radius=8.0)
    stiffness = np.array([0.9, 0.1, 0.9, 0.1, 0.9, 0.1])
    goal = np.array([0.9, 0.3, 4.5])
    controllers = {
        m: stiffarm.StiffnessController(arm, K_MIN, K_MAX, method=m, model=stiffarm.Model.paper())
        for m in ("qp", "pinv", "lyapunov")
    }

    # The same bounded least-squares problem in SciPy (M from the library, bounds for dt).
    dt = 0.01
    d = np.linalg.norm(goal)
    m = arm.control_matrix(stiffness, d, model=stiffarm.Model.paper())[0]
    xi = arm.forward(stiffness, d, model=stiffarm.Model.paper()).position[:2]
    wanted = 1.0 * (xi - goal[:2])
    lower, upper = (K_MIN - stiffness) / dt, (K_MAX - stiffness) / dt

    # A state on the trajectory where a stiffness bound is active (spring at k_min).
    trajectory = stiffarm.simulate(controllers["qp"], stiffness, goal)
    bound_state = trajectory.stiffness[np.argmax(trajectory.bound_active), 0]
    assert trajectory.bound_active.any()

    rows = []
    for name, ctrl in controllers.items():
        rows.append(
            (
                f"{name} step, no bound active",
                per_call(lambda c=ctrl: c.rate(stiffness, goal, dt=dt)),
            )
        )
        rows.append(
            (
                f"{name} step, a bound active",
                per_call(lambda c=ctrl: c.rate(bound_state, goal, dt=dt), calls=500),
            )
        )
    scipy_time = per_call(lambda: lsq_linear(m, wanted, bounds=(lower, upper)), calls=300)
    rows.append(("scipy lsq_linear (same QP only)", scipy_time))

    # Per step inside the Rust loop: whole simulations divided by their step counts.
    for name in ("qp", "pinv"):
        ctrl = controllers[name]
        stiffarm.simulate(ctrl, stiffness, goal)
        start = time.perf_counter()
        steps = 0
        for _ in range(5):
            steps += len(stiffarm.simulate(ctrl, stiffness, goal).t)
        rows.append((f"{name} step inside simulate()", (time.perf_counter() - start) / steps))

    rng = np.random.default_rng(40)
    trials = []
    for _ in range(40):
        ring = rng.uniform(K_MIN, K_MAX, 6)
        trials.append(
            (
                rng.uniform(K_MIN, K_MAX, 6),
                arm.forward(ring, rng.uniform(4.0, 9.5), model=stiffarm.Model.paper()).position,
            )
        )
    start = time.perf_counter()
    runs = [stiffarm.simulate(controllers["qp"], k0, target) for k0, target in trials]
    total = time.perf_counter() - start

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, stiffarm {stiffarm.__version__}"
    )
    print(
        "Python rate() calls include ~4 us of call overhead; 'inside simulate()' is the Rust loop"
    )
    print(f"{'case':<36}{'microseconds':>14}{'x lsq_linear':>14}")
    for name, seconds in rows:
        print(f"{name:<36}{1e6 * seconds:>14.2f}{seconds / scipy_time:>14.4f}")
    converged = sum(run.converged for run in runs)
    times = [run.time for run in runs if run.converged]
    steps = sum(len(run.t) for run in runs)
    active = sum(int(run.bound_active.sum()) for run in runs)
    print(
        f"40-trial experiment (qp, dt = 0.01 s): {total:.3f} s wall, {steps} steps, "
        f"({active} with a bound active), {converged}/40 converged, simulated convergence "
        f"time mean {np.mean(times):.2f} s "
        f"(sd {np.std(times):.2f} s); paper: 91 s (sd 44.5 s), < 60 ms per control action"
    )


if __name__ == "__main__":
    main()
