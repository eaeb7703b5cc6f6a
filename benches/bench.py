"""The performance suite: every case against a baseline run in this same process.

Run: python benches/bench.py [--json PATH] [--quick]
Prints one row per case: our median time, the baseline's, and the ratio (baseline / ours, so
> 1 means stiffarm is faster). Medians of repeated runs after a warm-up; nothing here asserts a
time. NumPy baselines are written to be well vectorised (no Python loops over configurations).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from typing import Callable, Dict, List

import numpy as np
import stiffarm
from stiffarm import paper


def median(function: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    function()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            function()
        samples.append((time.perf_counter() - start) / number)
    return statistics.median(samples)


# -- NumPy baselines -----------------------------------------------------------------------


def numpy_forward_one_segment(stiffness, tendon, rest, radius, plate):
    """Eq. 13-16, 3, 11-12 and 35 for one segment, vectorised: pose, quaternion, energy."""
    n = stiffness.shape[-1]
    theta = 2 * np.pi * np.arange(n) / n  # spring 1 on +x, as the library
    c, s = np.cos(theta), np.sin(theta)
    axx, axy, ayy = stiffness @ (c * c), stiffness @ (c * s), stiffness @ (s * s)
    bx, by = stiffness @ c, stiffness @ s
    det = axx * ayy - axy * axy
    beta = (rest - tendon) / (2 * radius)
    sx = -beta * (ayy * bx - axy * by) / det
    sy = -beta * (axx * by - axy * bx) / det
    norm = np.hypot(sx, sy)
    limit = np.minimum(tendon / (2 * plate), 1.0)
    scale = np.where(norm > limit, limit / np.where(norm > 0, norm, 1), 1.0)
    sx, sy = sx * scale, sy * scale
    cz = np.sqrt(np.maximum(1 - sx * sx - sy * sy, 0))
    position = np.stack([tendon * sx, tendon * sy, tendon * cz], axis=-1)
    quaternion = np.stack([cz, -sy, sx, np.zeros_like(sx)], axis=-1)
    springs = tendon[:, None] - 2 * radius * (sx[:, None] * c + sy[:, None] * s)
    energy = 0.5 * np.sum(stiffness * (rest - springs) ** 2, axis=-1)
    return position, quaternion, springs, energy, norm > limit


def numpy_position_one_segment(stiffness, tendon, rest, radius, plate):
    """Only the tip position of one segment (Eq. 13-16, 3, 11-12), vectorised: what a user
    who needs positions would write."""
    n = stiffness.shape[-1]
    theta = 2 * np.pi * np.arange(n) / n
    c, s = np.cos(theta), np.sin(theta)
    axx, axy, ayy = stiffness @ (c * c), stiffness @ (c * s), stiffness @ (s * s)
    bx, by = stiffness @ c, stiffness @ s
    beta = (rest - tendon) / (2 * radius) / (axx * ayy - axy * axy)
    sx, sy = -beta * (ayy * bx - axy * by), -beta * (axx * by - axy * bx)
    norm = np.hypot(sx, sy)
    limit = np.minimum(tendon / (2 * plate), 1.0)
    scale = np.where(norm > limit, limit / np.where(norm > 0, norm, 1), 1.0)
    sx, sy = sx * scale, sy * scale
    cz = np.sqrt(np.maximum(1 - sx * sx - sy * sy, 0))
    return np.stack([tendon * sx, tendon * sy, tendon * cz], axis=-1)


def numpy_forward_arm(stiffness, tendon, rest, radius, plate):
    """The 3-segment forward with frames: Eq. 18 lengths, each segment's pose, composition."""
    batch, n_seg, n = stiffness.shape
    theta = 2 * np.pi * np.arange(n) / n  # spring 1 on +x, as the library
    c, s = np.cos(theta), np.sin(theta)
    k_eq = stiffness.sum(axis=-1)
    force = np.maximum((rest * n_seg - tendon) / np.sum(1 / k_eq, axis=-1), 0)
    lengths = rest - force[:, None] / k_eq
    frames = np.broadcast_to(np.eye(4), (batch, n_seg + 1, 4, 4)).copy()
    for i in range(n_seg):  # over segments only: every configuration at once
        k = stiffness[:, i]
        axx, axy, ayy = k @ (c * c), k @ (c * s), k @ (s * s)
        bx, by = k @ c, k @ s
        det = axx * ayy - axy * axy
        d = lengths[:, i]
        beta = (rest - d) / (2 * radius)
        sx = -beta * (ayy * bx - axy * by) / det
        sy = -beta * (axx * by - axy * bx) / det
        norm = np.hypot(sx, sy)
        limit = np.minimum(d / (2 * plate), 1.0)
        scale = np.where(norm > limit, limit / np.where(norm > 0, norm, 1), 1.0)
        sx, sy = sx * scale, sy * scale
        cz = np.sqrt(np.maximum(1 - sx * sx - sy * sy, 0))
        local = np.zeros((batch, 4, 4))
        local[:, 0, 0] = 1 - 2 * sx * sx
        local[:, 0, 1] = local[:, 1, 0] = -2 * sx * sy
        local[:, 0, 2], local[:, 1, 2] = 2 * sx * cz, 2 * sy * cz
        local[:, 2, 0], local[:, 2, 1] = -2 * sx * cz, -2 * sy * cz
        local[:, 1, 1] = 1 - 2 * sy * sy
        local[:, 2, 2] = 1 - 2 * (sx * sx + sy * sy)
        local[:, :3, 3] = d[:, None] * np.stack([sx, sy, cz], axis=-1)
        local[:, 3, 3] = 1
        frames[:, i + 1] = frames[:, i] @ local
    return frames


# -- cases ---------------------------------------------------------------------------------


def run(quick: bool) -> List[Dict[str, object]]:
    rows: List[Dict[str, object]] = []
    rng = np.random.default_rng(0)

    def row(case, ours, baseline_name, baseline, note="", target=None):
        """One measured case. ``target``: the target bound on ``ratio`` as ``(">=" | "<=",
        value)``, reported as met or not (never asserted)."""
        ratio = baseline / ours
        met = None
        if target is not None:
            met = bool(ratio >= target[1]) if target[0] == ">=" else bool(ratio <= target[1])
        rows.append(
            {
                "case": case,
                "ours_s": ours,
                "baseline": baseline_name,
                "baseline_s": baseline,
                "ratio": ratio,
                "note": note,
                "target": None if target is None else f"ratio {target[0]} {target[1]}",
                "met": met,
            }
        )

    n1 = 200_000 if quick else 1_000_000
    segment = paper.hardware_segment()
    k1 = rng.uniform(0.5, 2.0, (n1, 6))
    t1 = rng.uniform(11.0, 31.0, n1)
    ours = median(lambda: segment.forward(k1, t1, model=stiffarm.Model.paper()))
    base = median(lambda: numpy_forward_one_segment(k1, t1, 31.0, 25.0, 63.0))
    row(f"1. forward, 1 segment, {n1:,} configs", ours, "NumPy", base)
    pose = segment.forward(k1, t1, model=stiffarm.Model.paper())
    fields = [np.asarray(pose[name]) for name in pose.keys()]

    def copy_time(moved: int) -> float:
        source = np.empty(moved // 8)
        target = np.empty_like(source)
        return median(lambda: np.copyto(target, source))

    def allocate_and_write() -> list:
        # Fresh arrays of every field's shape and type, each written once and kept (as a
        # Pose keeps them): the memory traffic a forward cannot avoid.
        kept = []
        for field in fields:
            array = np.empty(field.shape, field.dtype)
            array.fill(1)
            kept.append(array)
        return kept

    moved = k1.nbytes + t1.nbytes + sum(f.nbytes for f in fields)
    row(
        f"1. forward, 1 segment, {n1:,} configs",
        ours,
        "allocate + write its outputs",
        median(allocate_and_write),
        f"{sum(f.nbytes for f in fields) / n1:.0f} output bytes per configuration",
        target=(">=", 0.5),
    )
    row(
        f"1. forward, 1 segment, {n1:,} configs",
        ours,
        "np.copyto of in+out bytes",
        copy_time(moved),
        f"{moved / n1:.0f} bytes per configuration",
    )
    # Only the position asked for.
    positions = median(
        lambda: segment.forward(k1, t1, outputs=("position",), model=stiffarm.Model.paper())
    )
    row(
        f"1. forward, 1 segment, {n1:,} configs, outputs=position",
        positions,
        "NumPy, position only",
        median(lambda: numpy_position_one_segment(k1, t1, 31.0, 25.0, 63.0)),
        target=(">=", 5.0),
    )
    row(
        f"1. forward, 1 segment, {n1:,} configs, outputs=position",
        positions,
        "np.copyto of in+out bytes",
        copy_time(k1.nbytes + t1.nbytes + fields[0].nbytes),
        f"{(k1.nbytes + t1.nbytes + fields[0].nbytes) / n1:.0f} bytes per configuration",
        target=(">=", 0.5),
    )
    row(
        f"1. forward, 1 segment, {n1:,} configs, outputs=position",
        positions,
        "all ten fields",
        ours,
    )
    threads = stiffarm.get_threads()
    if threads > 1:
        # Alternated run by run, so that a change in the machine's speed during the suite (it
        # is shared) moves both sides alike.
        times: Dict[int, List[float]] = {1: [], threads: []}
        for _ in range(5):
            for count in times:
                stiffarm.set_threads(count)
                start = time.perf_counter()
                segment.forward(k1, t1, model=stiffarm.Model.paper())
                times[count].append(time.perf_counter() - start)
        stiffarm.set_threads(threads)
        row(
            f"1. forward, 1 segment, {n1:,} configs",
            statistics.median(times[threads]),
            "the same, 1 thread",
            statistics.median(times[1]),
            f"{threads} threads against 1, alternated",
            target=(">=", 1.7),
        )

    n2 = 50_000 if quick else 200_000
    arm = paper.hardware_arm()
    k3 = rng.uniform(0.5, 2.0, (n2, 3, 6))
    t3 = rng.uniform(40.0, 90.0, n2)
    ours = median(lambda: arm.frames(k3, t3, model=stiffarm.Model.paper()))
    base = median(lambda: numpy_forward_arm(k3, t3, 31.0, 25.0, 63.0))
    row(f"2. frames, 3 segments, {n2:,} configs", ours, "NumPy", base)

    forward = median(lambda: arm.forward(k3, t3, model=stiffarm.Model.paper()))
    jacobian = median(lambda: arm.jacobian(k3, t3, model=stiffarm.Model.paper()))
    # The bound "jacobian <= 3 forwards" is ratio = forward / jacobian >= 1/3.
    row(
        f"3. jacobian, 3 segments, {n2:,} configs",
        jacobian,
        "one forward",
        forward,
        target=(">=", round(1 / 3, 3)),
    )
    row(
        f"3. jacobian, 3 segments, {n2:,} configs",
        jacobian,
        "37 forwards (central diff.)",
        37 * forward,
    )

    single_k, single_t = np.array(paper.FIG3_STIFFNESS), 20.0
    call = median(
        lambda: segment.forward(single_k, single_t, model=stiffarm.Model.paper()), number=20000
    )
    empty = median(lambda: None, number=20000)
    row(
        "4. forward, one configuration, per call",
        call,
        "an empty Python call",
        max(empty, 1e-9),
        f"{call * 1e6:.2f} us per call (target: <= 3 us)",
    )
    position_call = median(
        lambda: segment.forward(
            single_k, single_t, outputs="position", model=stiffarm.Model.paper()
        ),
        number=20000,
    )
    row(
        "4. forward, one configuration, outputs=position",
        position_call,
        "an empty Python call",
        max(empty, 1e-9),
        f"{position_call * 1e6:.2f} us per call",
    )

    control = paper.control_segment()
    qp = stiffarm.StiffnessController(control, 0.05, 2.0, method="qp", model=stiffarm.Model.paper())
    pinv = stiffarm.StiffnessController(
        control, 0.05, 2.0, method="pinv", model=stiffarm.Model.paper()
    )
    start = np.array(paper.FIG5_INITIAL["case 1"])
    trajectory = stiffarm.simulate(qp, start, paper.FIG5_GOAL)
    bound_state = trajectory.stiffness[np.argmax(trajectory.bound_active), 0]
    from scipy.optimize import lsq_linear

    d = float(np.linalg.norm(paper.FIG5_GOAL))
    m_matrix = control.control_matrix(bound_state, d, model=stiffarm.Model.paper())[0]
    xi = control.forward(bound_state, d, model=stiffarm.Model.paper()).position[:2]
    lower, upper = (0.05 - bound_state) / 0.01, (2.0 - bound_state) / 0.01
    # The faster of SciPy's two methods on this small problem is the baseline.
    scipy_time = min(
        median(
            lambda m=method: lsq_linear(
                m_matrix, xi - paper.FIG5_GOAL[:2], bounds=(lower, upper), method=m
            ),
            number=200,
        )
        for method in ("trf", "bvls")
    )
    for name, ctrl in (("qp", qp), ("pinv", pinv)):
        free = median(lambda c=ctrl: c.rate(start, paper.FIG5_GOAL, dt=0.01), number=2000)
        bound = median(lambda c=ctrl: c.rate(bound_state, paper.FIG5_GOAL, dt=0.01), number=500)
        row(f"5. {name} step, no bound active", free, "scipy lsq_linear (trf|bvls)", scipy_time)
        row(
            f"5. {name} step, a bound active",
            bound,
            "scipy lsq_linear (trf|bvls)",
            scipy_time,
            f"{bound * 1e6:.1f} us per step" + (" (target: <= 20 us)" if name == "qp" else ""),
            target=(">=", 1.0) if name == "qp" else None,
        )

    for label, plate in (("no limit binds", 25.0), ("limits bind", 63.0)):
        bent = stiffarm.Arm(3, 6, 31.0, 25.0, plate)
        paper_time = median(lambda a=bent: a.forward(k3, t3, model=stiffarm.Model.paper()))
        exact = median(lambda a=bent: a.forward(k3, t3, model=stiffarm.Model.exact()))
        share = float(
            bent.forward(k3, t3, model=stiffarm.Model.exact()).at_limit.any(axis=-1).mean()
        )
        row(
            f"6. exact modes, 3 segments, {label}",
            exact,
            "paper modes",
            paper_time,
            f"{share:.0%} of configurations with a limit active",
            target=(">=", 0.2) if plate == 63.0 else None,
        )

    # The whole-arm Newton solves against the linear exact forward (`Model.exact()`, no law,
    # no load) of the same configurations: non-uniform rings of 0.5-2 N/mm, 3 segments.
    linear = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0)
    heavy = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, plate_mass=0.058, plate_thickness=4.0)
    stiffening = stiffarm.SpringLaw.polynomial([0.02])
    cubic = stiffarm.Arm(3, 6, 31.0, 25.0, 63.0, spring_law=stiffening)
    # Alternated run by run, so that a change in the machine's speed moves all three alike.
    times: Dict[str, List[float]] = {"linear": [], "loaded": [], "law": []}
    calls = {
        "linear": lambda: linear.forward(k3, t3, model=stiffarm.Model.exact()),
        "loaded": lambda: heavy.forward(
            k3, t3, model=stiffarm.Model.exact(), gravity=[0, 0, -9.81]
        ),
        "law": lambda: cubic.forward(k3, t3, model=stiffarm.Model.exact()),
    }
    for call in calls.values():
        call()
    for _ in range(5):
        for name, call in calls.items():
            start = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - start)
    linear_time = statistics.median(times["linear"])
    loaded = statistics.median(times["loaded"])
    row(
        f"7. loaded forward, 3 segments, {n2:,} configs",
        loaded,
        "linear exact forward",
        linear_time,
        f"4 mm / 58 g plates under gravity; {loaded / n2 * 1e6:.1f} us per configuration "
        f"(target: <= 5x the linear exact forward)",
        target=(">=", 0.2),
    )
    law = statistics.median(times["law"])
    row(
        f"7. nonlinear law forward, 3 segments, {n2:,} configs",
        law,
        "linear exact forward",
        linear_time,
        f"f = delta + 0.02 delta^2, no load; {law / n2 * 1e6:.1f} us per configuration "
        f"(target: <= 10x the linear exact forward)",
        target=(">=", 0.1),
    )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the rows as JSON to this path")
    parser.add_argument("--quick", action="store_true", help="smaller batches")
    args = parser.parse_args()
    rows = run(args.quick)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, NumPy {np.__version__}, stiffarm "
        f"{stiffarm.__version__}, {stiffarm.get_threads()} threads"
    )
    print(
        f"{'case':<56}{'ours':>12}  {'baseline':<30}{'baseline':>12}{'ratio':>9}  "
        f"{'target':<26}note"
    )
    for r in rows:
        target = "" if r["target"] is None else f"{r['target']} {'met' if r['met'] else 'NOT met'}"
        print(
            f"{r['case']:<56}{r['ours_s'] * 1e3:>10.3f}ms  {r['baseline']:<30}"
            f"{r['baseline_s'] * 1e3:>10.3f}ms{r['ratio']:>9.2f}  {target:<26}{r['note']}"
        )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(
                {"machine": platform.machine(), "cores": os.cpu_count(), "rows": rows},
                handle,
                indent=2,
            )


if __name__ == "__main__":
    main()
