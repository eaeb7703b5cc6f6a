"""A calibration's measurement model: the core's one batched call against the Python path it
replaced (Arm.jacobian per setting, the tracker's frames in NumPy, and central differences
in every geometry column by rebuilding a Python Arm per column), in this same process.

Run: python benches/calibration.py [--samples N] [--repeat R] [--loaded]
A three-segment arm, two stiffness settings of N samples each (positions and orientations),
the stiffness, registration, marker and geometry (rest length, spring radius, plate
thickness, ring offset) free. Reports medians of R runs after a warm-up of one `linearise`
and of one whole `calibrate` (one start, at most 12 evaluations), as ratios (old / new, so
> 1 means the core's call is faster). Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import warnings
from typing import Any, Iterator, Optional

import numpy as np
import stiffarm
from jacobian import median_seconds as median  # benches/ is the script's folder
from stiffarm import _rotations as rot
from stiffarm._errors import StiffarmError
from stiffarm.calibration import _problem
from stiffarm.calibration._problem import GEOMETRY, FitProblem

# -- the Python path the core's call replaced (as it was, for the comparison) ---------------

_STEP = _problem._STEP  # the same steps as the core's columns
_HALF = np.vstack([np.zeros(3), 0.5 * np.eye(3)])


def old_predict(self, values, stiffness, tendon_reading, tip_force, derivatives):
    arm = self.arm_for(values)
    q_reg, t = self.registration(values)
    rotation = rot.to_matrix(q_reg)
    q_m = self.marker_axes(values)
    marker = values["marker_offset"]
    tendon = tendon_reading + values["tendon_offset"]
    base_force = None if tip_force is None else tip_force @ rotation
    loaded = base_force is not None or self.gravity is not None
    options: dict = dict(model=self.model)
    if loaded:
        options.update(tip_force=base_force, gravity=self.gravity)
    tip: Any = (arm.jacobian if derivatives else arm.forward)(stiffness, tendon, **options)
    p, q = np.atleast_2d(tip.position), np.atleast_2d(tip.quaternion)
    plate = rot.to_matrix(q)
    point = p + plate @ marker
    body = rot.multiply(q, q_m)
    out = {
        "position": point @ rotation.T + t,
        "quaternion": rot.multiply(q_reg, body),
        "tendon_force": np.atleast_1d(tip.tendon_force),
    }
    if not derivatives:
        return out
    n = p.shape[0]
    by_q = rot.rotate_by_quaternion(q, marker)
    point_k = tip.position_by_stiffness.reshape(n, 3, -1) + by_q @ (
        tip.quaternion_by_stiffness.reshape(n, 4, -1)
    )
    point_l = tip.position_by_tendon_length.reshape(n, 3) + np.einsum(
        "nij,nj->ni", by_q, tip.quaternion_by_tendon_length.reshape(n, 4)
    )
    quat_map = rot.left(q_reg) @ rot.right(q_m)
    jl = rot.left_jacobian(values["registration"][:3])
    seen = point @ rotation.T
    position_omega = -rot.skew(seen) @ jl
    quaternion_omega = rot.right(body) @ rot.right(q_reg) @ _HALF @ jl
    force_omega = np.zeros((n, 3))
    if base_force is not None and tip_force is not None:
        turn = rotation.T @ rot.skew(tip_force) @ jl
        point_f = tip.position_by_tip_force.reshape(n, 3, 3) + by_q @ (
            tip.quaternion_by_tip_force.reshape(n, 4, 3)
        )
        position_omega = position_omega + rotation @ point_f @ turn
        quaternion_omega = quaternion_omega + quat_map @ (
            tip.quaternion_by_tip_force.reshape(n, 4, 3) @ turn
        )
        force_omega = np.einsum("ni,nij->nj", tip.tendon_force_by_tip_force.reshape(n, 3), turn)
    out.update(
        position_k=rotation @ point_k,
        position_l=point_l @ rotation.T,
        position_omega=position_omega,
        position_marker=rotation @ plate,
        quaternion_k=quat_map @ tip.quaternion_by_stiffness.reshape(n, 4, -1),
        quaternion_l=tip.quaternion_by_tendon_length.reshape(n, 4) @ quat_map.T,
        quaternion_omega=quaternion_omega,
        quaternion_marker_rotation=rot.left(rot.multiply(q_reg, q))
        @ rot.right(q_m)
        @ _HALF
        @ rot.left_jacobian(values["marker_rotation"]),
        force_k=np.asarray(tip.tendon_force_by_stiffness).reshape(n, -1),
        force_l=np.atleast_1d(tip.tendon_force_by_tendon_length),
        force_omega=force_omega,
    )
    return out


def old_linearise(self, theta):
    try:
        r, analytic = self._analytic(theta, True)
    except StiffarmError as error:
        self.last_error = error
        return np.full(self.size(), _problem.PENALTY), np.zeros((self.size(), theta.size))
    old_difference_geometry(self, theta, lambda t: self._analytic(t, False)[0], r, analytic)
    return r, analytic


def old_difference_geometry(self, theta, evaluate, at_theta, out):
    slices = self._column_slices()
    lower = self.vector("lower")
    for name in GEOMETRY:
        if name not in slices:
            continue
        for column in range(*slices[name]):
            step = _STEP[name] * max(1.0, abs(theta[column]))
            plus, minus = theta.copy(), theta.copy()
            plus[column] += step
            minus[column] -= step
            central = minus[column] >= lower[column]
            if not central:
                minus[column] = theta[column]
            try:
                high = evaluate(plus)
                low = evaluate(minus) if central else at_theta
            except StiffarmError:
                out[..., column] = 0.0
                continue
            out[..., column] = (high - low) / (plus[column] - minus[column])


def old_derivatives(self, kind, measured, seen, jacobian=True):
    n, sigma = measured.shape[0], self.sigma[kind]
    if kind == "position":
        residual = (seen["position"] - measured) / sigma
        if not jacobian:
            return residual, {}
        translation = np.broadcast_to(np.eye(3), (n, 3, 3))
        return residual, {
            "stiffness": seen["position_k"] / sigma,
            "tendon_offset": seen["position_l"][:, :, None] / sigma,
            "registration": np.concatenate([seen["position_omega"], translation], 2) / sigma,
            "marker_offset": seen["position_marker"] / sigma,
        }
    if kind == "orientation":
        error = rot.multiply(rot.conjugate(measured), seen["quaternion"])
        sign = np.where(error[:, 0] < 0, -1.0, 1.0)[:, None]
        residual = 2.0 * sign * error[:, 1:] / sigma
        if not jacobian:
            return residual, {}
        chain = 2.0 * sign[:, :, None] * rot.left(rot.conjugate(measured))[:, 1:, :] / sigma
        return residual, {
            "stiffness": chain @ seen["quaternion_k"],
            "tendon_offset": (chain @ seen["quaternion_l"][:, :, None]),
            "registration": np.concatenate(
                [chain @ seen["quaternion_omega"], np.zeros((n, 3, 3))], 2
            ),
            "marker_rotation": chain @ seen["quaternion_marker_rotation"],
        }
    residual = ((seen["tendon_force"] - measured) / sigma)[:, None]
    if not jacobian:
        return residual, {}
    return residual, {
        "stiffness": seen["force_k"][:, None, :] / sigma,
        "tendon_offset": seen["force_l"][:, None, None] / sigma,
        "registration": np.concatenate([seen["force_omega"], np.zeros((n, 3))], 1)[:, None, :]
        / sigma,
    }


def old_place(self, derivatives, setting, size):
    first = next(iter(derivatives.values()))
    n, width = first.shape[:2]
    block = np.zeros((n, width, size))
    for name, derivative in derivatives.items():
        if name not in self.free:
            continue
        at = self.index(name)
        at = (at[setting] if name == "stiffness" else at).reshape(-1)
        keep = at >= 0
        block[:, :, at[keep]] += derivative[:, :, keep]
    return block.reshape(n * width, size)


def old_position_gradient(self, theta, setting, tendon, tip_force):
    values = self.unpack(theta)
    seen = self.predict(values, values["stiffness"][setting], tendon, tip_force, True)
    sigma = self.sigma["position"]
    parts = self.derivatives("position", np.zeros((tendon.size, 3)), seen)[1]
    gradient = self.place(parts, setting, theta.size).reshape(tendon.size, 3, -1) * sigma

    def positions(t):
        v = self.unpack(t)
        return self.predict(v, v["stiffness"][setting], tendon, tip_force, False)["position"]

    old_difference_geometry(self, theta, positions, seen["position"], gradient)
    return seen, gradient


OLD = dict(
    predict=old_predict,
    position_gradient=old_position_gradient,
    linearise=old_linearise,
    derivatives=old_derivatives,
    place=old_place,
)


@contextlib.contextmanager
def python_path() -> Iterator[None]:
    """FitProblem as it was, for the length of the block."""
    saved = {name: getattr(FitProblem, name) for name in OLD}
    try:
        for name, method in OLD.items():
            setattr(FitProblem, name, method)
        yield
    finally:
        for name, method in saved.items():
            setattr(FitProblem, name, method)


# -- the experiment --------------------------------------------------------------------------

FREE = (
    "stiffness",
    "registration",
    "marker_offset",
    "rest_length",
    "spring_radius",
    "plate_thickness",
    "ring_offset",
)
SIGMA = {"position": 0.5, "orientation": np.deg2rad(0.5)}


def experiment(samples: int, loaded: bool, rng: np.random.Generator):
    """Two settings of a three-segment arm seen through a turned, shifted tracker frame."""
    arm = stiffarm.Arm(
        3, 6, rest_length=31.0, spring_radius=25.0, plate_radius=63.0, plate_thickness=2.0,
        plate_mass=0.05 if loaded else 0.0,
    )  # fmt: skip
    angles = arm.spring_angles
    rings = []
    for levels, bend in (([1.8, 1.3, 0.9], 0.3), ([1.0, 1.6, 1.2], -0.25)):
        e = np.stack([np.cos(angles), np.sin(angles)], -1)
        u = np.array([[bend, 0.2], [-0.2, bend], [0.1, -bend]])
        rings.append(np.asarray(levels)[:, None] * (1 + np.einsum("svi,si->sv", e, u)))
    q_reg = rot.from_rotation_vector(np.array([0.3, -0.2, 1.1]))
    rotation = rot.to_matrix(q_reg)
    shift, marker = np.array([120.0, -40.0, 300.0]), np.array([6.0, -4.0, 10.0])
    gravity = [0.0, 0.0, -9.81] if loaded else None
    data = []
    for ring in rings:
        tendon = rng.uniform(45.0, 90.0, samples)
        force = rng.normal(0.0, 0.3, (samples, 3)) if loaded else None
        base = None if force is None else force @ rotation
        pose = arm.forward(ring, tendon, tip_force=base, gravity=gravity)
        plate = rot.to_matrix(pose.quaternion)
        point = (pose.position + plate @ marker) @ rotation.T + shift
        position = point + rng.normal(0.0, 0.5, point.shape)
        quaternion = rot.multiply(q_reg, pose.quaternion)
        data.append(
            stiffarm.Measurements(tendon, position=position, quaternion=quaternion, tip_force=force)
        )
    initial = {
        "stiffness": np.stack(rings) * 1.1,
        "registration": np.block([[rotation, shift[:, None]], [np.zeros(3), 1.0]]),
        "marker_offset": marker,
    }
    return arm, data, initial, gravity


def fit(arm, data, initial, gravity, max_nfev: Optional[int]):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a few evaluations: far from a fit
        return stiffarm.calibrate(
            arm, data, 0.2, 4.0, free=FREE, sigma=SIGMA, initial=initial, n_starts=1,
            max_nfev=max_nfev, gravity=gravity, progress=False,
        )  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=150, help="samples per setting")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--loaded", action="store_true", help="tip forces and gravity")
    parser.add_argument("--nfev", type=int, default=12, help="max_nfev of the calibration")
    args = parser.parse_args()
    arm, data, initial, gravity = experiment(args.samples, args.loaded, np.random.default_rng(0))
    problem = fit(arm, data, initial, gravity, 1)._problem
    theta = problem.theta() * (1 + 1e-3)
    new_r, new_j = problem.linearise(theta)
    with python_path():
        old_r, old_j = problem.linearise(theta)
    agreement = np.abs(new_j - old_j).max() / np.abs(old_j).max()
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
        f"{stiffarm.get_threads()} stiffarm threads; 3 segments, 2 settings x {args.samples} "
        f"samples, {'tip forces and gravity' if args.loaded else 'unloaded'}; "
        f"{theta.size} parameters ({sum(problem.index(n).size for n in GEOMETRY if n in FREE)}"
        " geometry)"
    )
    print(
        f"residuals equal to {np.abs(new_r - old_r).max():.1e}; Jacobians to "
        f"{agreement:.1e} of the largest entry"
    )
    rows = []
    new = median(lambda: problem.linearise(theta), args.repeat)
    with python_path():
        old = median(lambda: problem.linearise(theta), args.repeat)
    rows.append(("one linearise", old, new))
    new = median(lambda: fit(arm, data, initial, gravity, args.nfev), args.repeat)
    with python_path():
        old = median(lambda: fit(arm, data, initial, gravity, args.nfev), args.repeat)
    rows.append((f"one calibrate (1 start, max_nfev={args.nfev})", old, new))
    print(f"{'case':44} {'python path':>12} {'core call':>12} {'ratio':>7}")
    for name, old, new in rows:
        print(f"{name:44} {old:11.3f}s {new:11.3f}s {old / new:7.2f}")


if __name__ == "__main__":
    main()
