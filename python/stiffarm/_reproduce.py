"""``python -m stiffarm reproduce --out DIR``: the paper's figures and a comparison table."""

from __future__ import annotations

import pathlib
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple, Union

import numpy as np

from . import _progress, paper
from ._control import StiffnessController, simulate
from ._core import Model

#: The files ``reproduce`` writes, with what each shows.
FIGURES: Dict[str, str] = {
    "fig3a_segment_poses.png": "Fig. 3a: the Fig. 3 segment relaxed (31 mm) and contracted (11 mm)",
    "fig3b_energy_landscape.png": "Fig. 3b: its energy over tip positions at d = 20 mm, with the "
    "equilibrium path of the contraction",
    "fig3c_trajectory.png": "Fig. 3c: its end-effector path, paper model vs exact physics",
    "fig4a_config_I.png": "Fig. 4a: the 3-segment arm, Table I configuration I, 93 and 33 mm",
    "fig4b_config_II.png": "Fig. 4b: configuration II, 93 and 28 mm",
    "fig4c_trajectory_I.png": "Fig. 4c: configuration I's end-effector path, paper vs exact",
    "fig4d_trajectory_II.png": "Fig. 4d: configuration II's end-effector path, paper vs exact",
    "fig5a_stiffness_case1.png": "Fig. 5a: stiffness control from {0.9, 0.1, ...} to the goal",
    "fig5b_stiffness_case2.png": "Fig. 5b: stiffness control from uniform 0.5 N/mm",
    "fig5c_uniformity.png": "Fig. 5 with the uniformity penalty: both starts end alike",
    "control_trials.png": "Sec. V-B: the error of the 40 random trials and the 20 goal trials",
    "payload_sweep.png": "Beyond the paper: the hardware arm mounted horizontally "
    "with 58 g plates, tip sag against a payload, linear and stiffening springs",
    "stiffness_range.png": "Beyond the paper: the tip stiffness the hardware arm can "
    "present along each horizontal direction while its tip stays at one point",
}


def _figure(three_d: bool = False, size: Tuple[float, float] = (6.4, 5.2)):
    from matplotlib.figure import Figure  # no pyplot: works under any backend

    figure = Figure(figsize=size, dpi=110)
    ax = figure.add_subplot(projection="3d") if three_d else figure.add_subplot()
    return figure, ax


#: How many times larger than true the pose figures draw the bends (labelled on them).
_FIG3_EXAGGERATION = 3.0
_FIG4_EXAGGERATION = 2.0


def _panels(count: int, size: Tuple[float, float]):
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=110)
    for panel in range(count):
        figure.add_subplot(1, count, panel + 1)
    return figure


def _vector(values) -> str:
    """``[0.9, 0.3, 4.5]``: numbers for people (not ``np.float64(0.9)``)."""
    return "[" + ", ".join(f"{float(v):g}" for v in values) + "]"


def _model_paths(axes, arm, stiffness, sweep) -> None:
    """The end-effector path in the paper's model and the exact one, from above and in the
    plane of the bend (where a path that goes out and comes back along one azimuth, as at the
    plate limit, shows its heights)."""
    from . import plotting

    for ax, view, title in zip(axes, ("xy", "bend"), ("from above", "in the plane of the bend")):
        plotting.plot_trajectory(
            arm, stiffness, sweep, ax, view=view, model=PAPER, label="paper model"
        )
        plotting.plot_trajectory(
            arm, stiffness, sweep, ax, view=view, model=Model.exact(),
            label="exact physics", color="tab:green", linestyle=(0, (4, 3)),
        )  # fmt: skip
        ax.set_title(title)


def _save(figure, out: pathlib.Path, name: str) -> None:
    # A temporary name, then a rename: a full or read-only disk never leaves a truncated PNG.
    figure.tight_layout()
    partial = out / f".{name}.partial"
    try:
        figure.savefig(partial, format="png")
        partial.replace(out / name)
    finally:
        partial.unlink(missing_ok=True)


#: The steps of a run, for its progress.
STEPS = 12

#: The paper's figures are of its model; the exact one is drawn beside it where named.
PAPER = Model.paper()


@dataclass
class _Run:
    """One `reproduce` run: where figures go, the comparison rows, and its progress (a line
    per step to ``report``, or a bar)."""

    out: pathlib.Path
    report: Optional[Callable[[str], None]]
    bar: _progress.Bar
    rows: List[Tuple[str, str, str, str]] = field(default_factory=list)
    started: float = field(default_factory=time.perf_counter)
    step: int = 0

    def done(self, message: str) -> None:
        self.step += 1
        self.bar.update()
        self.bar.describe(message)
        if self.report is not None:
            elapsed = time.perf_counter() - self.started
            self.report(f"[{self.step:2d}/{STEPS}] {message} ({elapsed:.1f} s)")


def reproduce(
    out_dir: Union[str, pathlib.Path],
    progress: Union[None, bool, Callable[[str], None]] = None,
) -> List[Tuple[str, str, str, str]]:
    """Regenerate the paper's figures as PNGs in ``out_dir`` and return the comparison table
    ``(quantity, paper reports, stiffarm computes, note)``, also written to ``summary.md``.

    ``progress``: ``None`` draws a tqdm bar over the 12 steps in Jupyter or a terminal when
    tqdm is installed and prints a line per step otherwise; ``True`` a bar, ``False``
    nothing; a callable is called with each step's line (``print`` for the command line's
    log)."""
    if callable(progress):
        report, bar = progress, _progress.Bar(False, STEPS, "reproduce", "step")
    else:
        bar = _progress.Bar(_progress.check(progress), STEPS, "reproduce", "step")
        report = print if progress is None and not bar.shown else None
    with bar:
        run = _Run(pathlib.Path(out_dir), report, bar)
        run.out.mkdir(parents=True, exist_ok=True)
        _fig3(run)
        _fig4(run)
        plain = _fig5(run)
        _control_trials(run, plain)
        _payload_sweep(run)
        _stiffness_range(run)
        write_summary(run.out / "summary.md", run.rows)
        run.done("summary table")
    return run.rows


def _fig3(run: _Run) -> None:
    """Fig. 3a-c: the single segment's poses, energy landscape and trajectory."""
    from . import plotting

    out, rows, done = run.out, run.rows, run.done
    segment = paper.hardware_segment()
    k3 = paper.FIG3_STIFFNESS
    sweep3 = np.linspace(*paper.FIG3_TENDON, 81)

    figure, ax = _figure(three_d=True)
    relaxed, contracted = paper.FIG3_TENDON
    plotting.plot_arm(
        segment, k3, relaxed, ax, model=PAPER, alpha=0.35, label=f"{relaxed:g} mm",
        plates="outline", exaggerate=_FIG3_EXAGGERATION,
    )  # fmt: skip
    plotting.plot_arm(
        segment,
        k3,
        contracted,
        ax,
        model=PAPER,
        label=f"{contracted:g} mm",
        exaggerate=_FIG3_EXAGGERATION,
    )
    ax.set_title(f"Fig. 3a: segment relaxed ({relaxed:g} mm, faint) and contracted")
    ax.legend(loc="upper left", fontsize="small")
    _save(figure, out, "fig3a_segment_poses.png")
    done("Fig. 3a segment poses")

    figure = _panels(2, size=(12.0, 5.0))
    left, right = figure.axes
    plotting.plot_energy_landscape(segment, k3, 14.0, left)
    left.set_title("at one length, d = 14 mm (the tip on its plate limit)")
    plotting.plot_energy_landscape(
        segment, k3, contracted, right, path_lengths=sweep3, plane="trajectory"
    )
    right.set_title("the paper's slice: the plane of the path, 31 -> 11 mm")
    figure.suptitle("Fig. 3b: the segment's energy landscape (Eq. 13)")
    _save(figure, out, "fig3b_energy_landscape.png")
    done("Fig. 3b energy landscape")

    figure = _panels(2, size=(11.0, 4.6))
    _model_paths(figure.axes, segment, k3, sweep3)
    figure.suptitle(
        f"Fig. 3c: end-effector path over the contraction {relaxed:g} -> {contracted:g} mm"
    )
    _save(figure, out, "fig3c_trajectory.png")
    pose = segment.forward(k3, sweep3, model=PAPER)
    first_limit = float(sweep3[np.argmax(pose.at_limit[:, 0])])
    azimuth = float(np.degrees(np.arctan2(pose.position[1, 1], pose.position[1, 0])) % 360.0)
    rows.append(
        (
            "Fig. 3: bends towards the soft (-x) springs, then meets the plate limit",
            "tip to -x; final pose at the collision limit",
            f"x < 0 along the sweep (azimuth {azimuth:.0f} deg); limit active from "
            f"{first_limit:.2f} mm on",
            "spring 1 on +x (the paper's printed theta_v = 2 pi v / N_v would turn the "
            "ring by one spring, to azimuth ~250 deg, mostly -y)",
        )
    )
    rows.append(
        (
            "Fig. 3c: model vs experiment RMSE",
            f"{paper.REPORTED.fig3_rmse_mm} mm",
            "not computable",
            "the paper's motion-capture data are not published",
        )
    )
    done("Fig. 3c trajectory")


def _fig4(run: _Run) -> None:
    """Fig. 4a-d: the three-segment arm in both Table I configurations."""
    from . import plotting

    out, rows, done = run.out, run.rows, run.done
    arm = paper.hardware_arm()
    names = {
        "I": ("fig4a_config_I.png", "fig4c_trajectory_I.png"),
        "II": ("fig4b_config_II.png", "fig4d_trajectory_II.png"),
    }
    for index, (config, (pose_file, path_file)) in enumerate(names.items()):
        k = paper.TABLE1[config]
        relaxed, final = paper.TABLE1_TENDON[config]
        figure, ax = _figure(three_d=True)
        plotting.plot_arm(
            arm, k, relaxed, ax, model=PAPER, alpha=0.3, label=f"{relaxed:g} mm",
            plates="none", exaggerate=_FIG4_EXAGGERATION,
        )  # fmt: skip
        plotting.plot_arm(
            arm, k, final, ax, model=PAPER, label=f"{final:g} mm", plates="outline",
            exaggerate=_FIG4_EXAGGERATION,
        )  # fmt: skip
        ax.set_title(f"Fig. 4{'ab'[index]}: configuration {config}, {relaxed:g} and {final:g} mm")
        ax.legend(loc="upper left", fontsize="small")
        _save(figure, out, pose_file)
        sweep = np.linspace(relaxed, final, 121)
        figure = _panels(2, size=(11.0, 4.6))
        _model_paths(figure.axes, arm, k, sweep)
        figure.suptitle(
            f"Fig. 4{'cd'[index]}: configuration {config}, end-effector path "
            f"{relaxed:g} -> {final:g} mm"
        )
        _save(figure, out, path_file)
        closed_form = arm.forward(k, sweep, model=PAPER).position
        exact = arm.forward(k, sweep, model=Model.exact()).position
        gap = np.linalg.norm(closed_form - exact, axis=1)
        rows.append(
            (
                f"Table I config. {config}: model vs experiment RMSE",
                f"{paper.REPORTED.table1_rmse_mm[index]} mm",
                "not computable",
                "measurements not published; paper model vs exact physics along the "
                f"sweep: RMS {np.sqrt(np.mean(gap**2)):.2f} mm, max {gap.max():.2f} mm",
            )
        )
        done(f"Fig. 4 configuration {config}")


def _fig5(run: _Run) -> StiffnessController:
    """Fig. 5a-c: the two initial rings to the common goal, plain and with uniformity.
    Returns the plain controller, which the trials reuse."""
    from matplotlib.figure import Figure

    from . import plotting

    out, rows, done = run.out, run.rows, run.done
    low, high = paper.CONTROL_BOUNDS
    control = paper.control_segment()
    plain = StiffnessController(control, low, high, method="qp", model=PAPER)
    runs = {}
    for index, case in enumerate(sorted(paper.FIG5_INITIAL)):
        run = simulate(plain, paper.FIG5_INITIAL[case], paper.FIG5_GOAL, progress=False)
        runs[case] = run
        figure, ax = _figure(size=(6.4, 4.2))
        plotting.plot_stiffness_history(run, ax)
        ax.set_title(
            f"Fig. 5{'ab'[index]}: {case}, goal {_vector(paper.FIG5_GOAL)} mm,\n"
            f"converged in {run.time:.2f} s"
        )
        _save(figure, out, f"fig5{'ab'[index]}_stiffness_{case.replace(' ', '')}.png")
        done(f"Fig. 5 {case}")
    uniform = StiffnessController(control, low, high, method="qp", uniformity=3.0, model=PAPER)
    penalised = {
        case: simulate(uniform, paper.FIG5_INITIAL[case], paper.FIG5_GOAL, progress=False)
        for case in sorted(paper.FIG5_INITIAL)
    }
    figure = Figure(figsize=(10.0, 4.0), dpi=110)
    for index, (case, run) in enumerate(penalised.items()):
        ax = figure.add_subplot(1, 2, index + 1)
        plotting.plot_stiffness_history(run, ax)
        ax.set_title(f"{case}, uniformity 3 /s: {run.time:.2f} s")
    _save(figure, out, "fig5c_uniformity.png")

    def final_difference(pair):
        a, b = (r.stiffness[-1, 0] / r.stiffness[-1, 0].mean() for r in pair)
        return float(np.abs(a - b).max())

    def spread(run):
        ring = run.stiffness[:, 0]
        return float((ring.std(axis=1) / ring.mean(axis=1)).min())

    rows.append(
        (
            "Fig. 5: both starts end at similar rings",
            "similar",
            f"plain: differ by {final_difference(list(runs.values())):.2f}; "
            f"uniformity 3/s: {final_difference(list(penalised.values())):.3f}",
            "largest difference of the mean-normalised final rings",
        )
    )
    rows.append(
        (
            "Fig. 5 case 1 passes near uniform stiffness",
            "yes",
            f"plain: min spread {spread(runs['case 1']):.2f}; uniformity 3/s: "
            f"{spread(penalised['case 1']):.2f} (start 0.80)",
            "ring std / mean",
        )
    )
    done("Fig. 5 with the uniformity penalty")

    return plain


def _control_trials(run: _Run, plain: StiffnessController) -> None:
    """The 40 random-goal and 20 fixed-goal trials of Sec. V-B."""
    from matplotlib.figure import Figure

    from . import plotting

    out, rows, done = run.out, run.rows, run.done
    low, high = paper.CONTROL_BOUNDS
    control = plain.arm
    rng = np.random.default_rng(40)
    random_runs = []
    clock = time.perf_counter()
    for _ in range(paper.REPORTED.random_trials):
        goal = control.forward(rng.uniform(low, high, 6), rng.uniform(4.0, 9.5), model=PAPER)
        goal = goal.position
        random_runs.append(simulate(plain, rng.uniform(low, high, 6), goal, progress=False))
    goal_runs = [
        simulate(plain, rng.uniform(low, high, 6), paper.FIG5_GOAL, progress=False)
        for _ in range(paper.REPORTED.goal_trials)
    ]
    elapsed = time.perf_counter() - clock
    steps = sum(len(r.t) for r in random_runs + goal_runs)
    times = np.array([r.time for r in random_runs if r.success])
    figure = Figure(figsize=(10.0, 4.0), dpi=110)
    for index, (title, batch) in enumerate(
        (("40 random goals", random_runs), ("20 trials to the Fig. 5 goal", goal_runs))
    ):
        ax = figure.add_subplot(1, 2, index + 1)
        plotting.plot_control_error(batch, ax, tol=paper.REPORTED.tolerance_mm)
        ax.set_title(title)
    _save(figure, out, "control_trials.png")
    rows.append(
        (
            "40 random trials converge to < 0.05 mm",
            f"{paper.REPORTED.random_trials_converged}/40",
            f"{sum(r.success for r in random_runs)}/40",
            "qp controller, gain 1",
        )
    )
    rows.append(
        (
            "Convergence time of the 40 trials",
            f"{paper.REPORTED.convergence_time_mean_s:g} s "
            f"(sd {paper.REPORTED.convergence_time_sd_s:g} s)",
            f"{times.mean():.2f} s (sd {times.std():.2f} s)",
            "simulated seconds; scales with 1/gain (the paper's gain is not stated)",
        )
    )
    rows.append(
        (
            "20 trials to the goal [0.9, 0.3, 4.5] converge",
            f"{paper.REPORTED.goal_trials_converged}/20",
            f"{sum(r.success for r in goal_runs)}/20",
            "random initial stiffness",
        )
    )
    rows.append(
        (
            "Time of one control action",
            "< 60 ms (MATLAB lsqlin)",
            f"{1e6 * elapsed / steps:.1f} us mean over {steps} steps",
            "whole closed-loop step in Rust, this machine",
        )
    )
    done("control trials")


def _payload_sweep(run: _Run) -> None:
    """The paper's arm on a wall (gravity along -x of its base), its 58 g plates
    and a payload at the tip, with linear springs and a stiffening law."""
    from . import plotting
    from ._arm import Arm
    from ._law import SpringLaw

    figure, ax = _figure(size=(6.4, 4.6))
    payloads = np.linspace(0.0, 1.0, 26)
    stiffness = paper.TABLE1["II"]
    for label, law in (
        ("linear springs", None),
        ("stiffening, f = delta + 0.03 delta^2", SpringLaw.polynomial([0.03])),
    ):
        arm = Arm(3, plate_radius=63.0, plate_mass=paper.PLATE_MASS_KG, spring_law=law)
        plotting.plot_payload_sweep(
            arm, stiffness, 80.0, payloads, ax, gravity=(-9.81, 0.0, 0.0), label=label
        )
    ax.set_title("Mounted horizontally, Table I config. II, tendon 80 mm")
    _save(figure, run.out, "payload_sweep.png")
    run.done("payload sweep")


#: The figure's position: Table I's configuration I (its two springs above the paper's
#: 2 N/mm bound capped) at a 60 mm tendon, and the directions, every 30 degrees.
_RANGE_TENDON = 60.0
_RANGE_ANGLES = np.radians(np.arange(0.0, 180.0, 30.0))


def _range_sweep(arm, target, bounds, hold: str) -> list:
    """The range along each of ``_RANGE_ANGLES``, swept forwards and back: each direction
    also starts from its neighbours' optimal rings, so the sweep follows a family of optima
    instead of whichever local one its own starts find, and keeps each end's best."""
    from .inverse._shaping import stiffness_range

    directions = [[np.cos(a), np.sin(a), 0.0] for a in _RANGE_ANGLES]
    found: list = [None] * len(directions)
    order = list(range(len(directions)))
    for sweep in (order, order[::-1]):
        previous = None
        for i in sweep:
            initial = [
                ring
                for result in (previous, found[i])
                if result is not None
                for ring in (result.least_stiffness, result.greatest_stiffness)
            ]
            here = stiffness_range(
                arm, target, *bounds, directions[i], tendon_length=_RANGE_TENDON, hold=hold,
                n_starts=1 if found[i] is None else 0, initial=initial or None, seed=0,
            )  # fmt: skip
            if found[i] is not None:
                here = _wider(found[i], here)
            found[i] = previous = here
    return found


def _wider(first, second):
    """The range with each end from whichever result reached further."""
    from dataclasses import replace

    least = first if first.least <= second.least else second
    greatest = first if first.greatest >= second.greatest else second
    return replace(
        greatest,
        least=least.least,
        least_stiffness=least.least_stiffness,
        least_tip_stiffness=least.least_tip_stiffness,
        factor=greatest.greatest / least.least,
        residual=np.array([least.residual[0], greatest.residual[1]]),
    )


def _stiffness_range(run: _Run) -> None:
    """The least and greatest tip stiffness along each horizontal direction over the
    rings within the paper's bounds that hold the tip at one point, with the tendon's force
    held and with its length held."""
    from . import plotting

    arm = paper.hardware_arm()
    low, high = paper.CONTROL_BOUNDS
    ring = np.minimum(paper.TABLE1["I"], high)
    target = arm.forward(ring, _RANGE_TENDON, model=Model.exact()).position
    figure = _panels(2, (11.0, 4.4))
    factors = {}
    for ax, hold in zip(figure.axes, ("force", "length")):
        ranges = _range_sweep(arm, target, (low, high), hold)
        reference = arm.tip_stiffness(ring, _RANGE_TENDON, model=Model.exact(), hold=hold)
        plotting.plot_stiffness_range(ranges, ax, reference=reference, label=f"hold={hold}")
        ax.set_title(f"tendon {'force' if hold == 'force' else 'length'} held", fontsize=10)
        factors[hold] = ranges[0]
    figure.suptitle(
        f"Tip held at {_vector(np.round(target, 2))} mm (Table I config. I, tendon 60 mm), "
        f"springs within [{low}, {high}] N/mm",
        fontsize=10,
    )
    _save(figure, run.out, "stiffness_range.png")
    along_x = factors["length"]
    run.rows.append(
        (
            "tip stiffness along x at one tip position",
            "not reported (the paper's motivation: rigidity independent of position)",
            f"{along_x.least:.3g} to {along_x.greatest:.3g} N/mm, factor {along_x.factor:.3g} "
            f"(tendon length held; force held: factor {factors['force'].factor:.3g})",
            "local optima (a sweep over directions, each from its neighbours' optima and 1 "
            "start); the tip within 1e-6 mm",
        )
    )
    run.done("achievable tip stiffness")


def format_table(rows: List[Tuple[str, str, str, str]]) -> str:
    lines = ["| quantity | paper reports | stiffarm computes | note |", "| --- | --- | --- | --- |"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(lines)


def write_summary(path: pathlib.Path, rows: List[Tuple[str, str, str, str]]) -> None:
    files = "\n".join(f"- `{name}`: {what}" for name, what in FIGURES.items())
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(
        "# stiffarm: the paper's results, reproduced\n\n"
        + format_table(rows)
        + "\n\n## Figures\n\n"
        + files
        + "\n"
    )
    partial.replace(path)
