"""Calibration under hostile input: memory that grows with the samples,
not their square; the range of ``sigma`` and noise-free data; the no-pose test; argument
errors that name the argument (``plan``, ``seed``, ``frame``, ``registration``, ...)."""

import json
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
import stiffarm
from experiment import EXACT, bending_vectors
from scipy.spatial.transform import Rotation
from stiffarm import paper
from stiffarm.calibration import _inputs, _search, _uncertainty

SEGMENT = paper.control_segment()
#: A bent ring of the one-segment control arm (N/mm).
RING = np.array([[1.0, 0.8, 0.6, 0.5, 0.6, 0.9]])
SIGMA = {"position": 0.01, "orientation": 0.01}


def _segment_data(count, noise=0.01, seed=0, **measure):
    """``count`` samples of a tendon sweep of the control segment (9.9 -> 7 mm): positions
    and orientations (unless ``measure`` names the fields) with Gaussian noise ``noise`` per
    coordinate (mm; rad per axis composed with SciPy's ``Rotation``; N)."""
    readings = np.resize(np.linspace(9.9, 7.0, 50), count)
    pose = SEGMENT.forward(RING, readings, **EXACT)
    rng = np.random.default_rng(seed)
    kinds = measure or dict(position=True, quaternion=True)
    fields = {}
    if kinds.get("position"):
        fields["position"] = pose.position + rng.normal(0, noise, pose.position.shape)
    if kinds.get("quaternion"):
        plate = Rotation.from_quat(np.asarray(pose.quaternion)[:, [1, 2, 3, 0]])
        turned = plate * Rotation.from_rotvec(rng.normal(0, noise, (count, 3)))
        fields["quaternion"] = turned.as_quat()[:, [3, 0, 1, 2]]
    if kinds.get("tendon_force"):
        fields["tendon_force"] = pose.tendon_force + rng.normal(0, noise, count)
    return stiffarm.Measurements(readings, **fields)


# -- memory --------------------------------------------------------------------------------
_UNDER_A_LIMIT = textwrap.dedent(
    """
    import json, resource, warnings
    import numpy as np, scipy.optimize, stiffarm

    segment, ring = stiffarm.paper.control_segment(), np.array({ring})
    sigma = {{"position": 0.01, "orientation": 0.01}}

    def data(count):
        readings = np.resize(np.linspace(9.9, 7.0, 50), count)
        pose = segment.forward(ring, readings, model=stiffarm.Model.exact())
        noise = np.random.default_rng(0).normal(0, 0.01, pose.position.shape)
        return stiffarm.Measurements(
            readings, position=pose.position + noise, quaternion=pose.quaternion
        )

    small, large = data(50), data({count})
    plan = {{"tendon_length": large.tendon_length}}
    options = dict(sigma=sigma, initial=ring * 1.1, n_starts=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # Warm up first: the core's and BLAS's threads and the allocator's arenas reserve
        # address space once.
        stiffarm.calibrate(segment, small, 0.05, 2.0, **options)
        stiffarm.expected_uncertainty(segment, ring, plan, sigma)
        status = open("/proc/self/status").read()
        size = int(status.split("VmSize:")[1].split()[0]) * 1024
        resource.setrlimit(resource.RLIMIT_AS, (size + {headroom}, size + {headroom}))
        fit = stiffarm.calibrate(segment, large, 0.05, 2.0, **options)
        planned = stiffarm.expected_uncertainty(segment, ring, plan, sigma)
    names = ["bending_vector[0].x", "bending_vector[0].y"]
    print(json.dumps(dict(
        success=fit.success, rank=fit.rank, planned_rank=planned.rank,
        bending=[fit.uncertainty.combination(name).value for name in names],
        stderr=[fit.uncertainty.combination(name).stderr for name in names],
        planned_stderr=[planned.combination(name).stderr for name in names],
    )))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
def test_memory_grows_with_the_samples_not_their_square():
    # 4,000 samples of positions and orientations are 24,000 residual rows: a rows x rows
    # matrix (a full SVD's U) is 4.6 GB, past the 1 GiB of address space left here; what the
    # fit needs grows by a few KB per sample (about 10 MB).
    count, headroom = 4000, 1 << 30
    script = _UNDER_A_LIMIT.format(ring=RING.tolist(), count=count, headroom=headroom)
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["success"] and out["rank"] == 2 and out["planned_rank"] == 2
    # The fit is right, not merely finished: the bending vector A^-1 b within 4 standard
    # errors of the truth's, computed here from the ring.
    truth = bending_vectors(SEGMENT, RING)[0]
    assert np.all(np.abs(np.array(out["bending"]) - truth) < 4 * np.array(out["stderr"]))
    # And the plan at the truth predicts those standard errors (the same design).
    np.testing.assert_allclose(out["planned_stderr"], out["stderr"], rtol=0.2)


def test_the_folded_factor_has_the_jacobians_singular_values_and_directions(monkeypatch):
    # Folded a few rows at a time (as a long experiment is), against NumPy's SVD of the whole:
    # tall and wide (fewer rows than columns: the null directions completed), column scales
    # far apart.
    monkeypatch.setattr(_uncertainty, "_CHUNK", 5)
    rng = np.random.default_rng(4)
    for rows, columns, rank in ((53, 7, 5), (4, 9, 4)):
        jacobian = rng.normal(size=(rows, rank)) @ rng.normal(size=(rank, columns))
        scale = 10.0 ** rng.uniform(-3, 3, columns)
        singular, vt = _uncertainty._right_singular(jacobian, scale)
        reference = np.linalg.svd(jacobian * scale, compute_uv=False)
        np.testing.assert_allclose(singular[:rank], reference[:rank], rtol=1e-10)
        assert vt.shape == (columns, columns)
        np.testing.assert_allclose(vt @ vt.T, np.eye(columns), atol=1e-12)
        # The kept directions span the row space, the rest its complement.
        kept = vt[:rank].T
        scaled = jacobian * scale
        assert np.linalg.norm(scaled @ vt[rank:].T) < 1e-9 * np.linalg.norm(scaled)
        np.testing.assert_allclose(scaled @ kept @ kept.T, scaled, atol=1e-9 * reference[0])
    with pytest.raises(stiffarm.SolverError, match="not finite"):
        _uncertainty.fold(np.zeros((0, 2)), np.array([[1.0, np.inf]]))


def test_a_jacobian_assembled_in_pieces_gives_the_same_calibration(monkeypatch):
    # Two settings of different lengths (the shorter runs out of samples: its stand-in rows
    # are dropped), positions, orientations and tendon forces: the pieces' fit and plan are
    # the whole's.
    first = _segment_data(23, seed=1, position=True, quaternion=True, tendon_force=True)
    second = _segment_data(9, seed=2, position=True, quaternion=True, tendon_force=True)
    options = dict(sigma=dict(SIGMA, force=0.01), initial=RING * 1.1, n_starts=1)
    plan = [first, second]

    def run():
        fit = stiffarm.calibrate(SEGMENT, [first, second], 0.05, 2.0, **options)
        planned = stiffarm.expected_uncertainty(SEGMENT, RING, plan, options["sigma"])
        return fit, planned

    whole, whole_plan = run()
    monkeypatch.setattr(_search, "_PIECE", 4)
    assert len(_search._pieces(whole._problem)) == 6
    pieces, pieces_plan = run()
    np.testing.assert_allclose(pieces.stiffness, whole.stiffness, rtol=1e-9)
    np.testing.assert_allclose(pieces.cov, whole.cov, rtol=1e-7, atol=1e-14)
    assert pieces.rank == whole.rank and pieces_plan.rank == whole_plan.rank
    np.testing.assert_allclose(pieces_plan.cov, whole_plan.cov, rtol=1e-7, atol=1e-14)
    np.testing.assert_array_equal(pieces.residuals["position_mm"], whole.residuals["position_mm"])


# -- sigma ---------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [1e-300, 1e-150, 1e-12, 0.0, -1.0, 1e12, 1e300, np.inf, np.nan])
def test_a_sigma_outside_its_range_is_refused_by_name(value):
    data = _segment_data(30)
    for call in (
        lambda: stiffarm.calibrate(SEGMENT, data, 0.05, 2.0, sigma=dict(SIGMA, position=value)),
        lambda: stiffarm.expected_uncertainty(SEGMENT, RING, data, dict(SIGMA, orientation=value)),
    ):
        with pytest.raises(stiffarm.StiffarmError) as info:
            call()
        assert info.value.argument == "sigma"
        assert "1e-09" in str(info.value) and "1e+09" in str(info.value)
        assert "position" in str(info.value) or "orientation" in str(info.value)


@pytest.mark.parametrize("value", [1e-9, 1e9])
def test_at_the_ends_of_the_range_the_fit_reports_finite_errors(value):
    # The ends are taken, and every standard error is a number: inf where the data do not fix
    # an entry alone, finite otherwise, never NaN beside success (1e300 gave NaN). At 1e-9 mm
    # the 0.01 mm noise is 1e7 sigma, beyond the model's no-pose penalty of 1e6 whitened:
    # the fit must still end, and say the residuals are far above sigma, not that no start
    # had a pose.
    data = _segment_data(60)
    sigma = {"position": value, "orientation": value}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # residuals far above a 1e-9 sigma
        warnings.simplefilter("error", RuntimeWarning)
        fit = stiffarm.calibrate(SEGMENT, data, 0.05, 2.0, sigma=sigma, initial=RING, n_starts=1)
    assert fit.success and fit.rank == 2
    assert np.all(np.isfinite(fit.cov))
    assert not np.any(np.isnan(fit.stderr["stiffness"]))
    for axis in "xy":
        stderr = fit.uncertainty.combination(f"bending_vector[0].{axis}").stderr
        assert np.isfinite(stderr) and stderr > 0


def test_a_small_sigma_does_not_make_a_pose_look_lost():
    # The paper's lengths over 90 -> 21 mm with bounds 0.3-3: some starts have no pose at the
    # short end. With sigma 1e-8 mm real whitened residuals reach 1e8, past a penalty of 1e6
    # after whitening: the search must still reject the starts without a pose (their
    # penalty is 1e6 mm, whitened) and fit.
    arm = paper.hardware_arm()
    readings = np.linspace(90.0, 21.0, 12)
    clean = arm.forward(paper.TABLE1["II"], readings, model=stiffarm.Model.paper())
    data = stiffarm.Measurements(readings, position=clean.position)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # round-off is many 1e-8 mm sigmas
        fit = stiffarm.calibrate(
            arm,
            data,
            0.3,
            3.0,
            sigma={"position": 1e-8},
            model=stiffarm.Model.paper(),
            seed=2,
            n_starts=8,
        )
    assert fit.rms["position_mm"] < 0.5


def test_a_fit_without_a_pose_at_its_end_says_so_with_the_models_error():
    # One start, a ring without a pose at the shortest reading in the paper's lengths (Eq. 18
    # needs a negative segment there): the fit cannot leave it, and the error says so with
    # the model's own reason, at any sigma (the test is whether the model has a pose, not
    # how large the whitened residuals are).
    arm = paper.hardware_arm()
    readings = np.linspace(90.0, 12.0, 8)
    start = np.random.default_rng(0).uniform(0.3, 3.0, (2, 3, 6))[1]
    with pytest.raises(stiffarm.TendonTooShortError):
        arm.forward(start, readings, model=stiffarm.Model.paper())
    data = stiffarm.Measurements(readings, position=np.zeros((8, 3)) + [1.0, 2.0, 50.0])
    for sigma in (1.0, 1e-8):
        with pytest.raises(stiffarm.StiffarmError, match="no start found .* a pose") as info:
            stiffarm.calibrate(
                arm,
                data,
                0.3,
                3.0,
                sigma={"position": sigma},
                model=stiffarm.Model.paper(),
                initial=start,
                n_starts=1,
            )
        assert info.value.argument == "data"
        assert "Eq. 18" in str(info.value).split("at the fit's end: ")[1]


def test_noise_free_data_fit_and_say_so():
    # Samples made by the model itself, a start at the truth: the residuals are exactly 0 and
    # an estimated sigma was 0 (divide-by-zero warnings, then SciPy's "Residuals are not
    # finite"). It is held at the range's floor, with a warning and a note.
    readings = np.linspace(9.9, 7.0, 30)
    pose = SEGMENT.forward(RING, readings, **EXACT)
    data = stiffarm.Measurements(
        readings, position=pose.position, quaternion=pose.quaternion, tendon_force=pose.tendon_force
    )
    for options in (dict(initial=RING, n_starts=1), dict(seed=0, n_starts=2)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit = stiffarm.calibrate(SEGMENT, data, 0.05, 2.0, **options)
        assert not [w for w in caught if issubclass(w.category, RuntimeWarning)]
        said = [str(w.message) for w in caught if "noise-free" in str(w.message)]
        assert {text.split(":")[0] for text in said} == {"position", "orientation", "force"}
        assert fit.success and fit.sigma_estimated and "noise-free" in fit.message
        assert set(fit.sigma.values()) == {_inputs.SIGMA_RANGE[0]}
        np.testing.assert_allclose(
            bending_vectors(SEGMENT, fit.stiffness), bending_vectors(SEGMENT, RING), atol=1e-7
        )
        assert np.all(np.isfinite(fit.cov))


# -- arguments -----------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [-1, "1", 1.5, True, np.float64(2.0)])
def test_a_seed_is_an_integer_of_at_least_zero(seed):
    with pytest.raises(stiffarm.StiffarmError) as info:
        stiffarm.calibrate(SEGMENT, _segment_data(10), 0.05, 2.0, seed=seed, n_starts=2)
    assert info.value.argument == "seed" and ">= 0" in str(info.value)


def test_measurements_from_a_frame_name_the_frame_or_the_columns():
    pandas = pytest.importorskip("pandas")
    good = {"tendon_length": [9.0, 8.0], "x": [0.0, 0.1], "y": [0.0, 0.0], "z": [9.0, 8.0]}
    for frame, columns, argument, needle in (
        (None, None, "frame", "got NoneType"),
        ([1.0, 2.0], None, "frame", "got list"),
        (pandas.DataFrame({"tendon_length": ["a", "b"]}), None, "frame", "'tendon_length'"),
        (pandas.DataFrame({**good, "x": ["0.0", "0.1"]}), None, "frame", "column 'x': holds text"),
        ({"tendon_length": [9.0, None]}, None, "frame", "None"),
        ({**good, "y": [0.0]}, None, "frame", "column 'y' has 1 rows"),
        ({"tendon_length": [[9.0, 8.0]]}, None, "frame", "one number per row"),
        (good, ("tendon_length",), "columns", "expected a dict"),
        (good, {"position": ("x", "y")}, "columns", "position: expected 3 column names"),
        (good, {"tendon_length": ["t"]}, "columns", "expected one column name"),
        (good, {"colour": "c"}, "columns", "unknown fields"),
    ):
        with pytest.raises(stiffarm.StiffarmError) as info:
            stiffarm.Measurements.from_frame(frame, columns)
        assert info.value.argument == argument and needle in str(info.value), info.value
    back = stiffarm.Measurements.from_frame(pandas.DataFrame(good))
    np.testing.assert_array_equal(back.position, np.column_stack([good[a] for a in "xyz"]))


def test_expected_uncertainty_names_each_argument():
    plan = {"tendon_length": [9.0, 8.0]}
    for keywords, argument, needle in (
        (dict(plan={"tendon_length": [-5.0]}), "plan", "sample 0 is -5 mm"),
        (dict(plan={"tendon_length": [9.0, np.nan]}), "plan", "sample 1 is nan"),
        (dict(plan={"tendon_length": []}), "plan", "at least one sample"),
        (dict(plan={"tendon_length": "nine"}), "plan", "tendon_length: expected real numbers"),
        (dict(plan={"tendon_length": [9.0], "tip_force": [np.nan, 0, 0]}), "plan", "finite"),
        (dict(plan={"tendon_length": [9.0], "measure": 3}), "plan", "measure"),
        (dict(plan=stiffarm.Measurements([-1.0], position=[[0, 0, 1.0]])), "plan", "-1 mm"),
        (dict(plan=[plan, {"tendon_length": [0.0]}]), "plan", "setting 1: tendon_length"),
        (dict(plan=[plan, 5]), "plan", "setting 1: expected a Measurements"),
        (dict(registration=np.eye(3)), "registration", "4x4"),
        (dict(registration=2 * np.eye(4)), "registration", "not a rotation"),
        (dict(marker_offset=[1.0, 2.0]), "marker_offset", "shape (3,)"),
        (dict(marker_offset=[1.0, 2.0, np.nan]), "marker_offset", "finite"),
        (dict(gravity=[1.0]), "gravity", "three finite"),
        (dict(model="approx"), "model", "approx"),
        (dict(free="colour"), "free", "colour"),
        (dict(stiffness=-RING), "stiffness", "> 0"),
        (dict(arm="arm"), "arm", "stiffarm.Arm"),
        (dict(sigma={"position": 1e300, "orientation": 0.01}), "sigma", "1e+09"),
    ):
        call = {**dict(arm=SEGMENT, stiffness=RING, plan=plan, sigma=SIGMA), **keywords}
        with pytest.raises(stiffarm.StiffarmError) as info:
            stiffarm.expected_uncertainty(**call)
        assert info.value.argument == argument and needle in str(info.value), info.value
    # Given right, the same arguments plan an experiment.
    planned = stiffarm.expected_uncertainty(
        SEGMENT, RING, plan, SIGMA, registration=np.eye(4), marker_offset=[0.0, 0.0, 1.0]
    )
    assert planned.rank == 2
