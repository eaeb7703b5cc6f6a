"""A lab's calibration take, generated independently of the library's calibration code.

Several stiffness settings of the three-segment hardware arm, each a pull-release sweep of
the tendon, three of them bending far enough to reach the plate limit; stiffening springs
(a polynomial law) and thick, heavy plates under gravity; a tracker frame, a rigid body
whose origin and axes are not the top plate's, an encoder zero; Gaussian noise, dropped
frames and a few mislabelled ones. The arm's pose comes from ``Arm.forward`` (the physics,
tested against the paper and a brute-force reference elsewhere); everything the tracker
adds is composed here with SciPy's ``Rotation``, as in ``experiment.py``.
"""

from dataclasses import dataclass
from typing import List, Optional

import numpy as np
import stiffarm
from experiment import rings
from scipy.spatial.transform import Rotation
from stiffarm import paper

#: The law of the springs (``f = d + c d^2``, c in 1/mm): 10% stiffer at 5 mm compression.
LAW = (0.02,)
#: What a lab calibrates with its rings: the tracker frame, the rigid body's origin and axes,
#: and the encoder's zero.
FREE = ("stiffness", "registration", "marker_offset", "marker_rotation", "tendon_offset")


def lab_arm(law: Optional[tuple] = LAW, heavy: bool = True) -> stiffarm.Arm:
    """The hardware arm with stiffening springs and 4 mm / 58 g plates (or the paper's)."""
    base = paper.hardware_arm()
    return stiffarm.Arm(
        base.n_segments,
        base.n_springs,
        rest_length=base.rest_length,
        spring_radius=base.spring_radius,
        plate_radius=base.plate_radius,
        plate_thickness=4.0 if heavy else 0.0,
        plate_mass=0.058 if heavy else 0.0,
        spring_law=None if law is None else stiffarm.SpringLaw.polynomial(law),
    )


def settings_for(arm: stiffarm.Arm, rng: np.random.Generator, count: int = 4) -> np.ndarray:
    """``count`` random rings within 0.5-2 N/mm, ``(count, n_segments, n_springs)``: the
    first ``count - 1`` bend hard (``|u|`` 0.55-0.8, the plate limit within the sweep), the
    last gently (0.15-0.35, off the limit)."""
    out = []
    for s in range(count):
        strength = (0.55, 0.8) if s < count - 1 else (0.15, 0.35)
        radius = rng.uniform(*strength, arm.n_segments)
        turn = rng.uniform(0, 2 * np.pi, arm.n_segments)
        u = np.stack([radius * np.cos(turn), radius * np.sin(turn)], axis=-1)
        levels = rng.uniform(0.9, 1.1, arm.n_segments)
        out.append(np.clip(rings(arm, levels, u), 0.5, 2.0))
    return np.array(out)


@dataclass
class Take:
    """One lab take: the truth and what the tracker recorded."""

    arm: stiffarm.Arm
    stiffness: np.ndarray  # (settings, segments, springs), N/mm
    data: List[stiffarm.Measurements]
    gravity: Optional[np.ndarray]  # base frame, m/s^2
    rotation: Rotation  # base -> tracker
    shift: np.ndarray  # mm
    marker: np.ndarray  # the body's origin in the top plate's frame, mm
    marker_rotation: Rotation  # the body's axes in the top plate's frame
    tendon_offset: float  # true tendon length = reading + offset, mm
    sigma: dict

    def truth(self) -> dict:
        """The true parameters as ``calibrate(initial=...)`` takes them."""
        registration = np.eye(4)
        registration[:3, :3] = self.rotation.as_matrix()
        registration[:3, 3] = self.shift
        return {
            "stiffness": self.stiffness,
            "registration": registration,
            "marker_offset": self.marker,
            "marker_rotation": self.marker_rotation.as_quat()[[3, 0, 1, 2]],
            "tendon_offset": self.tendon_offset,
        }


def lab_take(
    seed: int,
    *,
    law: Optional[tuple] = LAW,
    heavy: bool = True,
    settings: int = 4,
    readings_per_setting: int = 150,
    position_mm: float = 0.3,
    orientation_deg: float = 0.3,
    dropped: float = 0.03,
    mislabelled: float = 0.01,
    force_n: Optional[float] = None,
) -> Take:
    """The take of seed ``seed``: ``settings`` sweeps of 92 -> 45 -> 92 mm, noise, about
    ``dropped`` of the frames missing and ``mislabelled`` of them another body's pose;
    with ``force_n`` the tendon force too, with that noise (N): without loads or a law it
    is what fixes the rings' scale."""
    rng = np.random.default_rng(seed)
    arm = lab_arm(law, heavy)
    stiffness = settings_for(arm, rng, settings)
    gravity = np.array([0.0, 0.0, -9.81]) if heavy else None
    rotation = Rotation.from_rotvec(rng.normal(0.0, 0.8, 3))
    shift = rng.uniform(-300.0, 300.0, 3)
    marker = np.array([rng.uniform(-15, 15), rng.uniform(-15, 15), rng.uniform(5, 20)])
    marker_rotation = Rotation.from_rotvec(rng.normal(0.0, 0.4, 3))
    tendon_offset = float(rng.uniform(-2.0, 2.0))
    half = readings_per_setting // 2
    sweep = np.concatenate([np.linspace(92.0, 45.0, half), np.linspace(45.0, 92.0, half)])
    data = []
    for ring in stiffness:
        keep = rng.uniform(size=sweep.size) >= dropped
        readings = sweep[keep]
        loads = {} if gravity is None else dict(gravity=gravity)
        pose = arm.forward(ring, readings + tendon_offset, model=stiffarm.Model.exact(), **loads)
        plate = Rotation.from_quat(np.asarray(pose.quaternion)[:, [1, 2, 3, 0]])
        point = rotation.apply(np.asarray(pose.position) + plate.apply(marker)) + shift
        body = rotation * plate * marker_rotation
        n = readings.size
        point = point + rng.normal(0.0, position_mm, (n, 3))
        body = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(orientation_deg), (n, 3))) * body
        quaternion = body.as_quat()[:, [3, 0, 1, 2]]
        wrong = np.flatnonzero(rng.uniform(size=n) < mislabelled)
        # A mislabelled frame: two markers swapped, the body a few mm and degrees off.
        point[wrong] += rng.normal(0.0, 3.0, (wrong.size, 3))
        swap = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(3.0), (wrong.size, 3)))
        quaternion[wrong] = (
            swap * Rotation.from_quat(quaternion[wrong][:, [1, 2, 3, 0]])
        ).as_quat()[:, [3, 0, 1, 2]]
        force = None
        if force_n is not None:
            force = np.asarray(pose.tendon_force) + rng.normal(0.0, force_n, n)
        data.append(
            stiffarm.Measurements(
                readings, position=point, quaternion=quaternion, tendon_force=force
            )
        )
    return Take(
        arm=arm,
        stiffness=stiffness,
        data=data,
        gravity=gravity,
        rotation=rotation,
        shift=shift,
        marker=marker,
        marker_rotation=marker_rotation,
        tendon_offset=tendon_offset,
        sigma={
            "position": position_mm,
            "orientation": np.deg2rad(orientation_deg),
            **({} if force_n is None else {"force": force_n}),
        },
    )
