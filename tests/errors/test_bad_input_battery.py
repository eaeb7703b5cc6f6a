"""The bad-input battery: one case per row of the documentation's table ("Bad input", in
docs/pages/errors.md). Each raises a ValueError (or the documented subclass) naming the
argument and the allowed range."""

import pathlib
import re
import tempfile

import numpy as np
import pytest
import stiffarm
from stiffarm import paper

ARM = paper.hardware_arm()
K = paper.TABLE1["I"]
SEGMENT = paper.control_segment()
CTRL = stiffarm.StiffnessController(SEGMENT, 0.05, 2.0, model=stiffarm.Model.paper())


_MOTIVE_ROW = "0,0.0,0,0,0,1,0.1,0.2,0.3"  # frame 0, on line 8 of the file


def _motive(*data, names=("tip",), name_row=None):
    """A small Motive rigid-body export in a fresh temporary file; its path: the format row,
    a blank line, the Type / Name / ID / Rotation-Position / axis rows for one rigid body per
    ``names`` entry (``name_row`` replaces the Name row), then the ``data`` rows (the first on
    line 8)."""
    n = len(names)
    head = [
        "Format Version,1.23,Rotation Type,Quaternion,Length Units,Meters",
        "",
        ",Type" + ",Rigid Body" * 7 * n,
        name_row or ",Name" + "".join(f",{name}" * 7 for name in names),
        ",ID" + "".join(f",{i + 1}" * 7 for i in range(n)),
        ",," + ",".join((["Rotation"] * 4 + ["Position"] * 3) * n),
        "Frame,Time (Seconds)" + ",X,Y,Z,W,X,Y,Z" * n,
    ]
    path = pathlib.Path(tempfile.mkdtemp()) / "take.csv"
    path.write_text("\n".join([*head, *data, ""]))
    return path


def _samples():
    return stiffarm.Measurements([9.0, 8.0], position=[[0.0, 0.0, 9.0], [0.1, 0.0, 8.0]])


def _with(index, value, base=K):
    k = np.array(base, dtype=float)
    k[index] = value
    return k


BATTERY = [
    (
        "NaN in stiffness",
        lambda: ARM.forward(_with((1, 2), np.nan), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness at segment 2, spring 3: got NaN, allowed: finite, within",
    ),
    (
        "inf in stiffness",
        lambda: ARM.jacobian(_with((0, 0), np.inf), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness at segment 1, spring 1: got inf",
    ),
    (
        "NaN or inf tendon length",
        lambda: ARM.forward(K, [50.0, np.nan], model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"tendon_length at batch index \(1,\): got NaN, allowed: finite and > 0 mm",
    ),
    (
        "NaN or inf in the geometry",
        lambda: stiffarm.Arm(3, 6, [31.0, np.inf, 31.0], 25.0),
        stiffarm.StiffarmError,
        r"rest_length at segment 2: got inf, allowed: finite and > 0 mm",
    ),
    (
        "NaN or inf in a target",
        lambda: stiffarm.solve_stiffness(
            SEGMENT, [np.nan, 0, 5], 0.1, 1, model=stiffarm.Model.paper(), seed=0
        ),
        stiffarm.StiffarmError,
        r"target: expected a finite position",
    ),
    (
        "negative stiffness",
        lambda: ARM.forward(_with((2, 5), -1.0), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness at segment 3, spring 6: got -1",
    ),
    (
        "zero stiffness",
        lambda: ARM.forward(_with((0, 3), 0.0), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness at segment 1, spring 4: got 0",
    ),
    (
        "all-zero ring",
        lambda: ARM.forward(_with(1, 0.0), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness at segment 2, spring 1: got 0",
    ),
    (
        "stiffness outside [1e-100, 1e100] N/mm",
        lambda: ARM.forward(_with((0, 0), 1e-200), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"within \[1e-100, 1e100\] N/mm",
    ),
    (
        "a ring with A numerically singular",
        lambda: stiffarm.Arm(1, 4).forward(
            [1.0, 1e-15, 1.0, 1e-15], 20.0, model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"condition number <= 1e13",
    ),
    (
        "n_springs < 3",
        lambda: stiffarm.Arm(1, 2),
        stiffarm.StiffarmError,
        r"n_springs: got 2, allowed",
    ),
    (
        "non-positive geometry",
        lambda: stiffarm.Arm(1, 6, 31.0, 0.0),
        stiffarm.StiffarmError,
        r"spring_radius at segment 1: got 0, allowed: finite and > 0 mm",
    ),
    (
        "plate_radius < spring_radius",
        lambda: stiffarm.Arm(1, 6, 31.0, 25.0, 20.0),
        stiffarm.StiffarmError,
        r"plate_radius at segment 1: got 20, allowed: >= spring_radius \(25 mm\)",
    ),
    (
        "wrong trailing shape",
        lambda: ARM.forward(np.ones((3, 5)), 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness: got shape \(3, 5\), expected \(\.\.\., 3, 6\)",
    ),
    (
        "mismatched batch shapes",
        lambda: ARM.forward(np.stack([K] * 4), np.full(3, 50.0), model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"batch shapes do not broadcast",
    ),
    (
        "object dtype",
        lambda: ARM.forward(
            np.array([["x"] * 6] * 3, dtype=object), 50.0, model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"stiffness: expected real numbers, got an array of dtype object",
    ),
    (
        "complex dtype",
        lambda: ARM.forward(K + 1j, 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness: expected real numbers.*complex",
    ),
    (
        "negative tendon length",
        lambda: ARM.forward(K, -1.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"tendon_length: got -1, allowed: finite and > 0 mm",
    ),
    (
        "zero tendon length",
        lambda: ARM.forward(K, 0.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"tendon_length: got 0, allowed: finite and > 0 mm",
    ),
    (
        "tendon too short for Eq. 18",
        lambda: ARM.forward(paper.TABLE1["II"], 15.0, model=stiffarm.Model.paper()),
        stiffarm.TendonTooShortError,
        r"tendon_length: got 15 mm, .*only for tendon_length > [0-9.]+ mm",
    ),
    (
        "unknown option",
        lambda: ARM.forward(K, 50.0, model=stiffarm.Model(lengths="approx", collisions="project")),
        stiffarm.InvalidOptionError,
        r"lengths: got 'approx', allowed: 'paper', 'exact'",
    ),
    (
        "k_min > k_max",
        lambda: stiffarm.StiffnessController(SEGMENT, 1.0, 0.5, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"k_max at segment 1, spring 1: got 0.5, allowed: finite and >= k_min \(1 N/mm\)",
    ),
    (
        "initial stiffness outside the bounds",
        lambda: stiffarm.simulate(CTRL, [3.0, 1, 1, 1, 1, 1], paper.FIG5_GOAL),
        stiffarm.StiffarmError,
        r"initial_stiffness at segment 1, spring 1: got 3, allowed: within \[k_min, k_max\]",
    ),
    (
        "dt <= 0",
        lambda: stiffarm.simulate(CTRL, np.full(6, 0.5), paper.FIG5_GOAL, dt=-0.01),
        stiffarm.StiffarmError,
        r"dt: got -0.01, allowed: finite and > 0 s",
    ),
    (
        "unreachable target",
        # Inclined 53 degrees at |target| = 5 mm, where Eq. 3 allows asin(5 / 16) = 18.2.
        lambda: stiffarm.solve_stiffness(
            SEGMENT, [4.0, 0.0, 3.0], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
        ),
        stiffarm.UnreachableError,
        r"inclined 53.13\d* degrees, beyond the plate-collision limit \(Eq. 3\) of 18.21 degrees",
    ),
    (
        "spring_angles of the wrong shape",
        lambda: stiffarm.Arm(3, 6, spring_angles=np.zeros(5)),
        stiffarm.StiffarmError,
        r"spring_angles: expected radians of shape \(6,\) .* or \(3, 6\)",
    ),
    (
        "NaN or inf in spring_angles",
        lambda: stiffarm.Arm(1, 3, spring_angles=[0, 1, np.nan]),
        stiffarm.StiffarmError,
        r"spring_angles at spring 3: got NaN, allowed: finite \(rad\)",
    ),
    (
        "two springs at one angle",
        lambda: stiffarm.Arm(2, 3, spring_angles=[[0, 1, 2], [0, 2, 2 + 2 * np.pi]]),
        stiffarm.StiffarmError,
        r"spring_angles: at segment 2, spring 2: springs 2 and 3 sit at the same angle",
    ),
    (
        "springs on one line through the centre",
        lambda: stiffarm.Arm(1, 4, spring_angles=[0, 1e-6, np.pi, np.pi + 1e-6]),
        stiffarm.StiffarmError,
        r"spring_angles: the springs lie \(nearly\) on one line through the centre",
    ),
    (
        "NaN or inf ring_offset",
        lambda: stiffarm.Arm(2, 6, ring_offset=[0.0, np.inf]),
        stiffarm.StiffarmError,
        r"ring_offset at segment 2: got inf, allowed: finite \(rad\)",
    ),
    (
        "negative plate_thickness",
        lambda: stiffarm.Arm(2, 6, plate_thickness=[4.0, -1.0]),
        stiffarm.StiffarmError,
        r"plate_thickness at segment 2: got -1, allowed: finite and >= 0 mm",
    ),
    (
        "plate_thickness per plate of the wrong length",
        lambda: stiffarm.Arm(3, 6, plate_thickness=[4.0, 4.0]),
        stiffarm.StiffarmError,
        r"plate_thickness: expected a scalar or one value per segment \(shape \(3,\)\)",
    ),
    (
        "None as an argument",
        lambda: ARM.forward(None, 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness: got None",
    ),
    (
        "a masked array",
        lambda: ARM.forward(
            K, np.ma.masked_array([50.0, 60.0], mask=[0, 1]), model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"tendon_length: got a masked array",
    ),
    (
        "outputs beyond NumPy's 32 dimensions",
        lambda: ARM.forward(K, np.full((1,) * 32, 50.0), model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"tendon_length: 32 batch axes make outputs of 34 dimensions",
    ),
    (
        "a call too large for memory",
        lambda: ARM.forward(K, np.broadcast_to(50.0, (2**40,)), model=stiffarm.Model.paper()),
        MemoryError,
        r"out of memory: could not allocate",
    ),
    (
        "a spring through its plate (collisions='none')",
        lambda: ARM.forward(
            paper.TABLE1["II"], 40.0, model=stiffarm.Model(lengths="exact", collisions="none")
        ),
        stiffarm.NoPoseError,
        r"segment 1 needs spring 4 at length -3.1",
    ),
    (
        "stiffness bounds wider than 1e8",
        lambda: stiffarm.StiffnessController(SEGMENT, 1e-5, 1e5, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"k_max at segment 1, spring 1: got 100000, allowed: at most 1e8 times",
    ),
    (
        "more than 1e8 simulation steps",
        # The caller passed dt, not t_max: the step is named, with its floor t_max / 1e8.
        lambda: stiffarm.simulate(CTRL, np.full(6, 0.5), paper.FIG5_GOAL, dt=1e-9),
        stiffarm.StiffarmError,
        r"dt: got 1e-9, allowed: at least t_max / 1e8 = 6e-6 s \(at most 1e8 steps of t_max",
    ),
    (
        "threads outside 1 to 256",
        lambda: stiffarm.set_threads(10000),
        stiffarm.StiffarmError,
        r"threads: got 10000, allowed: an integer from 1 to 256",
    ),
    (
        "a count that is not an integer",
        lambda: stiffarm.reachable(
            SEGMENT, 0.05, 2.0, 5.0, n_directions=1.5, model=stiffarm.Model.paper(), seed=0
        ),
        stiffarm.StiffarmError,
        r"n_directions: expected an integer >= 3, got 1.5",
    ),
    (
        "a calibration freeing an unknown parameter",
        lambda: stiffarm.calibrate(
            SEGMENT,
            stiffarm.Measurements([5.0], position=[[0.0, 0.0, 5.0]]),
            0.05,
            2.0,
            free=("stiffness", "colour"),
        ),
        stiffarm.StiffarmError,
        r"free: unknown parameters \['colour'\]",
    ),
    (
        "a tip-stiffness goal that is no stiffness",
        lambda: stiffarm.solve_stiffness(
            ARM, [4.0, 0.0, 59.0], 0.05, 2.0, tendon_length=60.0, stiffness_goal=-np.eye(3), seed=0
        ),
        stiffarm.StiffarmError,
        r"stiffness_goal: expected a positive definite matrix",
    ),
    (
        "a zero direction for the stiffness range",
        lambda: stiffarm.stiffness_range(
            ARM, [4.0, 0.0, 59.0], 0.05, 2.0, [0, 0, 0], tendon_length=60.0, seed=0
        ),
        stiffarm.StiffarmError,
        r"direction: expected a finite nonzero \(3,\) vector",
    ),
    (
        "a stiffness target with the paper's lengths",
        lambda: stiffarm.StiffnessController(
            ARM, 0.05, 2.0, model=stiffarm.Model.paper(), stiffness_goal=([1, 0, 0], [1.0])
        ),
        stiffarm.InvalidOptionError,
        r"model: tip_stiffness is the stiffness of the energy minimum.* needs lengths='exact'",
    ),
    (
        "a polynomial law of more than 32 coefficients",
        lambda: stiffarm.SpringLaw.polynomial(np.full(100_000, 1e-12)),
        stiffarm.StiffarmError,
        r"coefficients: has 100000 values, allowed: at most 32",
    ),
    (
        "a polynomial law that overflows within 1000 mm",
        lambda: stiffarm.SpringLaw.polynomial([1e300]),
        stiffarm.StiffarmError,
        r"coefficients: the law's force, slope or energy overflows float64",
    ),
    (
        "a law evaluated where it has no finite value",
        lambda: stiffarm.SpringLaw.polynomial([0.01]).energy([1.0, 1e300]),
        stiffarm.StiffarmError,
        r"delta at batch index \(1,\): got 1e300, allowed: a compression where",
    ),
    (
        "a one-segment target beyond the rest length",
        lambda: stiffarm.solve_stiffness(
            SEGMENT, [0.0, 0.0, 200.0], 0.05, 2.0, model=stiffarm.Model.paper(), seed=0
        ),
        stiffarm.UnreachableError,
        r"\|target\| = 200.0 mm is beyond the rest length 10.0 mm",
    ),
    (
        "a count of segments or springs that is no integer",
        lambda: stiffarm.Arm(3.0, 6),
        stiffarm.StiffarmError,
        r"n_segments: expected an integer >= 1 and <= 4,096, got 3.0",
    ),
    (
        "threads that are no integer",
        lambda: stiffarm.set_threads(True),
        stiffarm.StiffarmError,
        r"threads: got True, allowed: an integer from 1 to 256",
    ),
    (
        "an option that is no string",
        lambda: stiffarm.StiffnessController(
            SEGMENT, 0.05, 2.0, method=None, model=stiffarm.Model.paper()
        ),
        stiffarm.InvalidOptionError,
        r"method: got None, allowed: 'qp', 'pinv', 'lyapunov'",
    ),
    (
        "a model that is no `Model`",
        lambda: ARM.forward(K, 50.0, model="paper"),
        stiffarm.InvalidOptionError,
        r"model: expected a stiffarm.Model, got 'paper' \(the options are a Model's now",
    ),
    (
        "a ragged list",
        lambda: ARM.forward([[1.0, 2.0], [3.0]], 50.0, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"stiffness: expected a rectangular array of real numbers",
    ),
    (
        "an integer beyond float64's range",
        lambda: ARM.forward(K, 10**400, model=stiffarm.Model.paper()),
        stiffarm.StiffarmError,
        r"tendon_length: got an integer beyond float64's range",
    ),
    (
        "a shaping rate out of range without a goal",
        lambda: stiffarm.StiffnessController(
            ARM, 0.05, 2.0, stiffness_gain=np.nan, model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"stiffness_gain: got nan, allowed: one finite number > 0 1/s",
    ),
    (
        "a controller target at the base",
        lambda: CTRL.rate(np.full(6, 0.5), [0.0, 0.0, 0.0]),
        stiffarm.StiffarmError,
        r"target: got \[0.0, 0.0, 0.0\] mm, the base itself",
    ),
    (
        "a nonlinear plant under the paper's model",
        lambda: stiffarm.simulate(
            CTRL,
            np.full(6, 0.5),
            paper.FIG5_GOAL,
            plant=stiffarm.Arm(1, 6, 10.0, 8.0, spring_law=stiffarm.SpringLaw.polynomial([0.01])),
        ),
        stiffarm.StiffarmError,
        r"plant: its springs are not linear",
    ),
    (
        "out= a masked array or matrix",
        lambda: ARM.forward(
            K, 50.0, out={"position": np.ma.masked_array(np.zeros(3))}, model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"out\['position'\]: expected a plain numpy.ndarray, got a MaskedArray",
    ),
    (
        "a sigma outside 1e-9 to 1e9 of its unit",
        lambda: stiffarm.calibrate(SEGMENT, _samples(), 0.05, 2.0, sigma={"position": 1e-300}),
        stiffarm.StiffarmError,
        r"sigma: position: got 1e-300, allowed: one finite number >= 1e-09 and <= 1e\+09 mm",
    ),
    (
        "a planned tendon length that is no length",
        lambda: stiffarm.expected_uncertainty(
            SEGMENT,
            np.full(6, 0.5),
            {"tendon_length": [-5.0]},
            {"position": 0.5, "orientation": 0.01},
        ),
        stiffarm.StiffarmError,
        r"plan: tendon_length: sample 0 is -5 mm, allowed finite and > 0 mm",
    ),
    (
        "a seed that is no integer >= 0",
        lambda: stiffarm.calibrate(SEGMENT, _samples(), 0.05, 2.0, seed=-1),
        stiffarm.StiffarmError,
        r"seed: got -1, allowed: an integer >= 0",
    ),
    (
        "measurements from no table, or text columns",
        lambda: stiffarm.Measurements.from_frame({"tendon_length": ["9.0", "8.0"]}),
        stiffarm.StiffarmError,
        r"frame: column 'tendon_length': holds text",
    ),
    (
        "a Motive cell that is no number (frame, time, rotation, position)",
        lambda: stiffarm.io.read_motive_csv(_motive("inf,0.0,0,0,0,1,0.1,0.2,0.3")),
        stiffarm.StiffarmError,
        r"path: .*line 8, column 1 \(Frame\): got 'inf', allowed: a finite number",
    ),
    (
        "a Motive position beyond float64 once in mm",
        lambda: stiffarm.io.read_motive_csv(_motive("0,0.0,0,0,0,1,1e308,0.2,0.3")),
        stiffarm.StiffarmError,
        r"path: .*line 8, column 7 \(Position X\): 1e308 Meters is beyond float64's range",
    ),
    (
        "two Motive rigid bodies of the chosen name",
        lambda: stiffarm.io.read_motive_csv(
            _motive(_MOTIVE_ROW + ",0,0,0,1,0.1,0.2,0.3", names=("tip", "tip"))
        ),
        stiffarm.StiffarmError,
        r"path: .*2 rigid bodies are named 'tip'.*rename one in Motive",
    ),
    (
        "a Motive take with no tracked frame",
        lambda: stiffarm.io.read_motive_csv(_motive("0,0.0,,,,,,,"), missing="drop"),
        stiffarm.StiffarmError,
        r"path: .*rigid body 'tip' is not tracked in any of the file's 1 frames",
    ),
    (
        "a Motive header row shorter than the Type row",
        lambda: stiffarm.io.read_motive_csv(_motive(_MOTIVE_ROW, name_row=",Name,tip")),
        stiffarm.StiffarmError,
        r"path: .*line 4: the Name row has 3 cells but the Type row \(line 3\)",
    ),
    (
        "a Motive path that is no path (an integer, None, bytes)",
        lambda: stiffarm.io.read_motive_csv(0),
        stiffarm.StiffarmError,
        r"path: expected a file path \(str or os.PathLike\[str\]\), got int",
    ),
    (
        "an explorer argument out of range",
        lambda: __import__("stiffarm.widgets").widgets.explore(
            ARM, K, 60.0, k_min="a", model=stiffarm.Model.paper()
        ),
        stiffarm.StiffarmError,
        r"k_min: got 'a', allowed: one finite number >= 1e-100 N/mm",
    ),
    (
        "a tolerance below float64's resolution of a position",
        lambda: stiffarm.solve_stiffness(
            SEGMENT, [0.5, 0.0, 5.0], 0.05, 2.0, tol=1e-300, model=stiffarm.Model.paper(), seed=0
        ),
        stiffarm.StiffarmError,
        r"tol: got 1e-300, allowed: one finite number >= 1e-12 mm",
    ),
    (
        "a spring-law table beyond float64",
        lambda: stiffarm.SpringLaw.table([0.0, 1.0, 2.0], [0.0, 1e308, 1.7e308]),
        stiffarm.StiffarmError,
        r"force at point 0: .*interpolated slope is finite and > 0",
    ),
    (
        "a Motive row longer than its header",
        lambda: stiffarm.io.read_motive_csv(_motive("0,0.0,0,0,0,1,0,1,5,0.2,0.3")),
        stiffarm.StiffarmError,
        r"path: .*line 8: 11 cells, more than the 9 of the axis header row",
    ),
    (
        "a marker error that is no distance",
        lambda: stiffarm.Measurements([9.0, 8.0], marker_error=[0.2, -0.1]),
        stiffarm.StiffarmError,
        r"marker_error: sample 1 is -0.1 mm, allowed: a distance >= 0 mm",
    ),
    (
        "clock-alignment times that do not increase",
        lambda: stiffarm.io.align_clock(
            [0.0, 1.0, 1.0, 2.0], np.ones(4), np.arange(6.0), np.zeros((6, 3))
        ),
        stiffarm.StiffarmError,
        r"log_time: sample 2 is not after the one before it: times must increase",
    ),
    (
        "an interval of a quantity the calibration does not name",
        lambda: _small_calibration().interval("bending_vector[7].x"),
        stiffarm.StiffarmError,
        r"name: got 'bending_vector\[7\].x'; allowed: a quantity the data fix \(bending_vector",
    ),
    (
        "a confidence level outside (0, 0.9999]",
        lambda: _small_calibration().bootstrap(10, level=1.0),
        stiffarm.StiffarmError,
        r"level: got 1.0, allowed: one finite number > 0 and <= 0.9999",
    ),
    (
        "a prior on a parameter the calibration holds",
        lambda: stiffarm.calibrate(
            SEGMENT,
            _samples(),
            0.05,
            2.0,
            sigma={"position": 0.1},
            prior={"tendon_offset": stiffarm.Prior(0.0, sd=1.0)},
        ),  # fmt: skip
        stiffarm.StiffarmError,
        r"prior: a prior on 'tendon_offset', which is held \(not in free\)",
    ),
    (
        "a prior whose standard deviation is not > 0",
        lambda: stiffarm.calibrate(
            SEGMENT,
            _samples(),
            0.05,
            2.0,
            sigma={"position": 0.1},
            free=("stiffness", "tendon_offset"),
            prior={"tendon_offset": stiffarm.Prior(0.0, sd=0.0)},
        ),  # fmt: skip
        stiffarm.StiffarmError,
        r"prior: tendon_offset: sd 0.0, allowed: finite, within \[1e-09, 1e\+09\] mm",
    ),
]


def _small_calibration():
    """A one-segment calibration of a short sweep (for the interval cases)."""
    lengths = np.linspace(9.0, 5.0, 6)
    stiffness = np.array([0.9, 0.1, 0.9, 0.1, 0.9, 0.1])
    pose = SEGMENT.forward(stiffness, lengths, model=stiffarm.Model.paper())
    data = stiffarm.Measurements(lengths, position=pose.position)
    return stiffarm.calibrate(
        SEGMENT, data, 0.05, 2.0, sigma={"position": 0.01}, n_starts=1, initial=stiffness,
        model=stiffarm.Model.paper(),
    )  # fmt: skip


@pytest.mark.parametrize("label, call, error, pattern", BATTERY, ids=[row[0] for row in BATTERY])
def test_bad_input_raises_a_clear_error(label, call, error, pattern):
    with pytest.raises(error) as info:
        call()
    # One hierarchy: every bad input is a StiffarmError, hence a ValueError (a
    # call too large for memory is Python's MemoryError).
    if error is not MemoryError:
        assert isinstance(info.value, stiffarm.StiffarmError) and isinstance(info.value, ValueError)
    assert re.search(pattern, str(info.value)), str(info.value)


def test_the_documented_table_lists_exactly_these_cases():
    page = pathlib.Path(__file__).resolve().parents[2] / "docs" / "pages" / "errors.md"
    section = page.read_text().split("## Bad input")[1].split("\n## ")[0]
    rows = [
        line.split("|")[1].strip()
        for line in section.splitlines()
        if line.startswith("| ") and not line.startswith("| case") and "---" not in line
    ]
    assert rows == [row[0] for row in BATTERY]


def test_an_unreachable_simulation_is_reported_not_raised():
    run = stiffarm.simulate(CTRL, np.full(6, 0.5), [4.0, 0.0, 3.0])
    assert run.status == "unreachable" and not run.success
