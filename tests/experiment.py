"""An independent synthetic lab experiment for the calibration tests.

Written from the problem statement, not from the library's calibration code: the arm's pose
comes from ``Arm.forward`` (the physics, tested against the paper and a brute-force
reference elsewhere); everything a tracker adds (its frame, the marker's place on the top
plate, the encoder's zero, noise) is composed here with SciPy's ``Rotation``. Also a writer
of OptiTrack Motive rigid-body CSV exports.
"""

import csv
from dataclasses import dataclass, field

import numpy as np
import stiffarm
from scipy.spatial.transform import Rotation
from stiffarm import paper

EXACT = dict(model=stiffarm.Model.exact())


@dataclass
class Truth:
    """The arm as it really is, and how the tracker sees it."""

    arm: stiffarm.Arm = field(default_factory=paper.hardware_arm)
    stiffness: np.ndarray = field(default_factory=lambda: np.array(paper.TABLE1["II"]))
    #: base frame -> tracker frame: tracker = rotation(base) + shift (mm)
    rotation: Rotation = field(default_factory=lambda: Rotation.from_rotvec([0.3, -0.2, 1.1]))
    shift: np.ndarray = field(default_factory=lambda: np.array([120.0, -40.0, 300.0]))
    #: the tracked point in the top plate's frame, mm
    marker: np.ndarray = field(default_factory=lambda: np.array([6.0, -4.0, 10.0]))
    #: true tendon length = encoder reading + tendon_offset, mm
    tendon_offset: float = 0.0

    def transform(self) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3] = self.rotation.as_matrix()
        out[:3, 3] = self.shift
        return out


def rings(arm, levels, bending):
    """Rings ``k_v = c (1 + u . e_v)``: for six equally spaced springs ``A^-1 b = u`` exactly
    (``sum_v e_v e_v^T = 3 I`` and ``sum_v (u . e_v) e_v e_v^T = 0``), so every segment
    bends visibly and in a direction chosen here."""
    e = np.stack([np.cos(arm.spring_angles), np.sin(arm.spring_angles)], axis=-1)
    return np.asarray(levels)[:, None] * (1 + np.einsum("svi,si->sv", e, np.asarray(bending)))


#: The calibration tests' three-segment truth: each ring's level (N/mm) and bending vector.
TRUE_LEVELS = [1.8, 1.3, 0.9]
TRUE_BENDING = [[0.3, 0.2], [-0.3, 0.3], [0.1, -0.3]]


def bent_truth(**changes):
    """The hardware arm with the rings of ``TRUE_LEVELS`` and ``TRUE_BENDING`` (``changes`` to the
    tracker's side of :class:`Truth`)."""
    arm = paper.hardware_arm()
    return Truth(arm=arm, stiffness=rings(arm, TRUE_LEVELS, TRUE_BENDING), **changes)


def sweep(cycles=3, shortest=40.0, longest=93.0, points=45):
    """Pull-release cycles of the tendon, mm: ``points`` readings per cycle."""
    down = np.linspace(longest, shortest, points // 2 + 1)
    up = np.linspace(shortest, longest, points - points // 2 + 1)[1:-1]
    return np.tile(np.concatenate([down, up]), cycles)


def bending_vectors(arm, stiffness):
    """Each ring's ``A^-1 b`` (Eq. 14-16), ``(n_segments, 2)``, computed here directly."""
    out = []
    for angles, ring in zip(arm.spring_angles, np.asarray(stiffness)):
        e = np.column_stack([np.cos(angles), np.sin(angles)])
        a = np.einsum("v,vi,vj->ij", ring, e, e)
        out.append(np.linalg.solve(a, ring @ e))
    return np.array(out)


def observe(
    truth,
    readings,
    rng,
    position_mm=0.5,
    orientation_deg=0.5,
    force_n=None,
    tip_force=None,
    measure=("position", "orientation"),
):
    """What the lab records: ``stiffarm.Measurements`` in the tracker's frame with Gaussian
    noise (per coordinate; orientation noise a rotation vector per axis). ``tip_force`` is
    known, in the tracker's frame."""
    readings = np.asarray(readings, dtype=float)
    base_force = None if tip_force is None else truth.rotation.inv().apply(tip_force)
    loads = {} if base_force is None else dict(tip_force=base_force)
    pose = truth.arm.forward(truth.stiffness, readings + truth.tendon_offset, **EXACT, **loads)
    plate = Rotation.from_quat(np.asarray(pose.quaternion)[:, [1, 2, 3, 0]])
    point = truth.rotation.apply(pose.position + plate.apply(truth.marker)) + truth.shift
    body = truth.rotation * plate
    n = readings.size
    noisy_point = point + rng.normal(0.0, position_mm, (n, 3))
    turn = Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(orientation_deg), (n, 3)))
    quaternion = (turn * body).as_quat()[:, [3, 0, 1, 2]]
    force = None
    if "force" in measure:
        force = np.asarray(pose.tendon_force) + rng.normal(0.0, force_n or 0.02, n)
    return stiffarm.Measurements(
        readings,
        position=noisy_point if "position" in measure else None,
        quaternion=quaternion if "orientation" in measure else None,
        tendon_force=force,
        tip_force=tip_force,
    )


def write_motive(path, bodies, rotation="Quaternion", units="Meters", label_column=1):
    """A Motive 2.x-style rigid-body export: the format row, a blank line, the Type / Name / ID
    / Rotation-Position / axis header rows (label in column ``label_column``) and one row per
    frame. ``bodies``: {name: (time, position in ``units``, quaternion [x, y, z, w] or None
    rows for untracked frames)}."""
    names = list(bodies)
    n = len(next(iter(bodies.values()))[0])
    format_row = [
        "Format Version", "1.23", "Take Name", "pull_release", "Capture Frame Rate", "120.000000",
        "Rotation Type", rotation, "Length Units", units, "Coordinate Space", "Global",
    ]  # fmt: skip
    headers = [[""] * 2 for _ in range(4)]
    for row, label in zip(headers, ["Type", "Name", "ID", ""]):
        row[label_column] = label
        row[1 - label_column] = ""
    axes = ["Frame", "Time (Seconds)"]
    for body_id, name in enumerate(names):
        columns = [("Rotation", a) for a in "XYZW"] + [("Position", a) for a in "XYZ"]
        columns.append(("Mean Marker Error", ""))
        for quantity, axis in columns:
            headers[0].append("Rigid Body")
            headers[1].append(name)
            headers[2].append(str(body_id + 1))
            headers[3].append(quantity)
            axes.append(axis)
        # A marker column the reader must skip.
        headers[0].append("Rigid Body Marker")
        headers[1].append(f"{name}:Marker1")
        headers[2].append("0")
        headers[3].append("Position")
        axes.append("X")
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(format_row)
        writer.writerow([])
        for row in headers:
            writer.writerow(row)
        writer.writerow(axes)
        for frame in range(n):
            row = [str(frame), f"{bodies[names[0]][0][frame]:.6f}"]
            for name in names:
                _, position, quaternion = bodies[name]
                if quaternion[frame] is None:
                    row += [""] * 8
                else:
                    row += [repr(float(v)) for v in quaternion[frame]]
                    row += [repr(float(v)) for v in position[frame]]
                    row.append("0.0001")
                row.append("0.5")
            writer.writerow(row)
