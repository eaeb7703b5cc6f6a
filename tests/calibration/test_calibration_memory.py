"""Calibration's memory: the fit (SciPy's ``trf``, run on the folded normal equations) keeps
an ``(m + 1) x (m + 1)`` triangular factor per point, never a matrix of rows x parameters, so
that a calibration's peak is its data's and a constant."""

import json
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
import stiffarm
from experiment import bending_vectors
from scipy.optimize import least_squares
from stiffarm import paper
from stiffarm.calibration import _search, _trf

SEGMENT = paper.control_segment()
#: A bent ring of the one-segment control arm (N/mm).
RING = np.array([[1.0, 0.8, 0.6, 0.5, 0.6, 0.9]])

# -- the peak ------------------------------------------------------------------------------
_UNDER_A_LIMIT = textwrap.dedent(
    """
    import json, resource, warnings
    import numpy as np, stiffarm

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
    inputs = sum(a.nbytes for a in (large.tendon_length, large.position, large.quaternion))
    options = dict(sigma=sigma, initial=ring * 1.1, n_starts=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # Warm up first: the core's and BLAS's threads, threadpoolctl and the allocator's
        # arenas reserve address space once.
        stiffarm.calibrate(segment, small, 0.05, 2.0, **options)
        status = open("/proc/self/status").read()
        size = int(status.split("VmSize:")[1].split()[0]) * 1024
        limit = size + 2 * inputs + {constant}
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        fit = stiffarm.calibrate(segment, large, 0.05, 2.0, **options)
    names = ["bending_vector[0].x", "bending_vector[0].y"]
    print(json.dumps(dict(
        success=fit.success, rank=fit.rank, rows=len(fit.residuals["position_mm"]),
        bending=[fit.uncertainty.combination(name).value for name in names],
        stderr=[fit.uncertainty.combination(name).stderr for name in names],
    )))
    """
)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS and /proc: Linux")
def test_a_large_calibration_needs_twice_its_data_and_a_constant():
    # 50,000 samples of positions and orientations: 3.05 MiB of data (8 floats a sample),
    # 300,000 residual rows. The fit's address space is capped at twice the data plus a
    # constant. The constant: one 2,048-sample piece of the model's derivatives and
    # Jacobian as the final factor folds it (about 4.5 MiB for this arm), the solver's
    # 1,024-sample pieces within that, and the allocator's slack. The fit needs about 3 MiB
    # of it here; 16 MiB leaves a margin of 5x, and SciPy's least_squares, which held four
    # copies of the whitened Jacobian (14 MiB each), failed even with 64 MiB. What grows
    # with the samples: the whitened residual vector (48 bytes a sample) and the residuals
    # the result keeps (32).
    count, constant = 50_000, 16 << 20
    script = _UNDER_A_LIMIT.format(ring=RING.tolist(), count=count, constant=constant)
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["success"] and out["rank"] == 2 and out["rows"] == count
    # The fit is right, not merely finished: the bending vector A^-1 b within 4 standard
    # errors of the truth's.
    truth = bending_vectors(SEGMENT, RING)[0]
    assert np.all(np.abs(np.array(out["bending"]) - truth) < 4 * np.array(out["stderr"]))


# -- the solver ----------------------------------------------------------------------------
def _curve(seed):
    """A small nonlinear least-squares problem with outliers: residuals and Jacobian."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 3.0, 40)

    def model(x):
        return x[0] * np.exp(x[1] * t) + x[2] * np.sin(3 * x[3] * t)

    y = model(np.array([2.0, -1.3, 0.5, 0.8])) + 0.05 * rng.standard_normal(t.size)
    y[::9] += 3.0

    def fun(x):
        return model(x) - y

    def jac(x):
        grow = np.exp(x[1] * t)
        return np.column_stack(
            [grow, x[0] * t * grow, np.sin(3 * x[3] * t), 3 * x[2] * t * np.cos(3 * x[3] * t)]
        )

    return fun, jac


def _folded_trf(fun, jac, x0, lower, upper, scale, loss, f_scale, ftol=1e-8, max_nfev=None):
    def linearise(x):
        total, f, rows = _trf.robust(loss, fun(x), jac(x), f_scale)
        factor = np.linalg.qr(np.column_stack([rows, f]), mode="r")
        return 0.5 * total, factor[: x.size, : x.size], factor[: x.size, x.size]

    def evaluate(x):
        return 0.5 * _trf.robust(loss, fun(x), None, f_scale)[0]

    return _trf.trf(
        linearise, evaluate, x0, lower, upper, scale, 40, ftol, 1e-8, 1e-8, max_nfev or 400
    )


@pytest.mark.parametrize("loss", ["linear", "soft_l1", "huber", "cauchy", "arctan"])
@pytest.mark.parametrize("bounded", [False, True])
def test_the_solver_is_least_squares_trf_on_the_factor(loss, bounded):
    # Every quantity trf takes from J and f is one of the factor's: the same steps, the same
    # evaluations, the same end (to round-off with the linear loss; a robust loss's weights
    # sqrt(rho' + 2 rho'' f^2) cancel towards eps, huber's exactly, and round-off moves the
    # point where ftol stops a run along a flat valley by up to 1e-6).
    tolerance = 1e-12 if loss == "linear" else 1e-5
    fun, jac = _curve(1)
    lower, upper = np.full(4, -np.inf), np.full(4, np.inf)
    if bounded:  # the first parameter ends on its upper bound
        lower, upper = np.array([0.0, -1.0, 0.0, 0.5]), np.array([1.5, 0.0, 2.0, 1.0])
    x0 = np.clip([1.0, -0.5, 0.1, 0.9], lower, upper)
    scale = np.array([1.0, 0.5, 0.3, 1.0])
    for ftol, max_nfev in ((1e-8, None), (1e-4, 7)):
        reference = least_squares(
            fun, x0, jac=jac, bounds=(lower, upper), x_scale=scale, method="trf", loss=loss,
            f_scale=0.3, ftol=ftol, max_nfev=max_nfev,
        )  # fmt: skip
        ours = _folded_trf(fun, jac, x0, lower, upper, scale, loss, 0.3, ftol, max_nfev)
        assert ours["nfev"] == reference.nfev and ours["success"] == reference.success
        np.testing.assert_allclose(ours["x"], reference.x, rtol=tolerance, atol=tolerance)
        np.testing.assert_allclose(ours["cost"], reference.cost, rtol=tolerance / 100)
        np.testing.assert_array_equal(ours["active_mask"], reference.active_mask)
        if ours["status"] == reference.status:
            assert ours["message"] == reference.message


def _two_settings():
    readings = np.resize(np.linspace(9.9, 7.0, 50), 23)
    out = []
    for seed, count in ((1, 23), (2, 9)):
        pose = SEGMENT.forward(RING, readings[:count], model=stiffarm.Model.exact())
        rng = np.random.default_rng(seed)
        out.append(
            stiffarm.Measurements(
                readings[:count],
                position=pose.position + rng.normal(0, 0.01, pose.position.shape),
                quaternion=pose.quaternion,
                tendon_force=pose.tendon_force + rng.normal(0, 0.01, count),
            )
        )
    return out


@pytest.mark.parametrize("loss", ["linear", "soft_l1"])
def test_the_fold_gives_the_normal_equations_of_the_whole(monkeypatch, loss):
    # Pieces of 4 samples (two settings of 23 and 9: the shorter runs out and stands in):
    # R^T R = J^T J and R^T z = J^T f of the loss-scaled rows, the cost theirs.
    data = _two_settings()
    sigma = {"position": 0.01, "orientation": 0.01, "force": 0.01}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = stiffarm.calibrate(
            SEGMENT, data, 0.05, 2.0, sigma=sigma, free=("stiffness", "registration"),
            initial=RING * 1.1, n_starts=1, max_nfev=1,
        )  # fmt: skip
    model, theta = fit._problem, fit._theta * 1.001
    residual, jacobian = model.linearise(theta)
    total, f, rows = _trf.robust(loss, residual, jacobian, 3.0)
    folded = _search._Fold(theta.size, loss, 3.0, True)
    assert _search._each_piece(model, theta, folded.take, size=4) is None
    r, z = folded.factor[:-1, :-1], folded.factor[:-1, -1]
    np.testing.assert_allclose(r.T @ r, rows.T @ rows, rtol=1e-10, atol=1e-9 * np.abs(rows).max())
    np.testing.assert_allclose(r.T @ z, rows.T @ f, rtol=1e-9, atol=1e-9 * np.abs(rows.T @ f).max())
    np.testing.assert_allclose(folded.sum, total, rtol=1e-12)
    trial = _search._Fold(theta.size, loss, 3.0, False)
    assert _search._each_piece(model, theta, trial.take, jacobian=False, size=4) is None
    np.testing.assert_allclose(trial.sum, total, rtol=1e-12)


def test_how_the_solver_cuts_the_samples_does_not_change_the_fit(monkeypatch):
    data = _two_settings()
    options = dict(
        sigma={"position": 0.01, "orientation": 0.01, "force": 0.01},
        initial=RING * 1.1,
        n_starts=1,
    )
    whole = stiffarm.calibrate(SEGMENT, data, 0.05, 2.0, **options)
    monkeypatch.setattr(_search, "_BLOCK", 4)
    cut = stiffarm.calibrate(SEGMENT, data, 0.05, 2.0, **options)
    assert cut.success and cut.rank == whole.rank
    np.testing.assert_allclose(cut.cost, whole.cost, rtol=1e-12)
    for name in ("bending_vector[0, 0].x", "bending_vector[1, 0].y", "axial_stiffness[1, 0]"):
        a, b = cut.uncertainty.combination(name), whole.uncertainty.combination(name)
        assert abs(a.value - b.value) < 1e-6 * b.stderr
