"""What a calibration's data determine: Gauss-Newton covariance on the
identifiable subspace, the physical combinations it fixes, and the directions it cannot see,
in words.

The whitened Jacobian ``J`` (rows: data over sigma; columns: parameters, each scaled by its
typical size) is split by its singular values (those of the triangular factor of its QR
decomposition, folded in a few thousand rows at a time: the memory does not grow with the
square of the rows): directions with ``s`` above the Jacobian's noise
floor (``1e-10 s_max``, ``1e-7 s_max`` with differenced geometry columns) are identifiable,
the rest form the null space (held only by the fit's weak pull towards its start).
``cov = V_r S_r^-2 V_r^T`` (scaled back) is the covariance of the identifiable part. A
quantity ``c(theta)`` is identifiable when its gradient has no component in the null space;
its standard error is ``sqrt(g^T cov g)``, and ``inf`` otherwise.
"""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from typing import Dict, List, Tuple

import numpy as np

from .. import _display
from .. import _rotations as rot
from .._errors import SolverError
from .._results import Result
from ._problem import GEOMETRY, FitProblem
from ._quantities import named_quantities, ring_quantities

#: The fit's pull towards its start, per typical parameter size, in units of one sigma: it
#: holds what the data cannot see and shifts what they can by less than ``PULL^2 / s^2``.
PULL = 1e-6
#: A gradient whose null-space share exceeds this is not identifiable.
_IDENTIFIABLE = 1e-4


@dataclass(frozen=True, eq=False)
class Combination(Result):
    """A quantity the data determine: its value, standard error and unit."""

    name: str
    value: float
    stderr: float
    unit: str

    def __repr__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.name} = {self.value:.6g} +- {self.stderr:.2g}{unit}"

    def _repr_html_(self) -> str:
        return _display.html_table("Combination", repr(self), _display.field_items(self))


@dataclass(frozen=True, repr=False, eq=False)
class Uncertainty(Result):
    """What a set of measurements determines about the free parameters.

    Attributes:
        parameter_names: the name of each row and column of ``cov``.
        cov: the Gauss-Newton covariance of the free parameters on the identifiable subspace
            (units of the parameters; pseudo-inverse of the whitened normal matrix).
        stderr: by parameter name, arrays shaped like the parameter: the standard error of
            each entry, ``inf`` where the data do not fix it alone, 0 for a held entry.
        rank: how many independent combinations of the parameters the data fix.
        n_parameters: how many free parameters there are.
        identifiable: the physical combinations the data fix (:class:`Combination`: each
            ring's bending vector ``A^-1 b`` (Eq. 14), its axial stiffness and their ratios,
            ``A`` and ``b`` themselves (Eq. 15-16) where tip loads reveal them, and every
            parameter that is fixed alone).
        unidentifiable: the directions the data cannot see, in words.
    """

    parameter_names: List[str]
    cov: np.ndarray
    stderr: Dict[str, np.ndarray]
    rank: int
    n_parameters: int
    identifiable: List[Combination]
    unidentifiable: List[str] = field(default_factory=list)
    _null: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    _scale: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def null_share(self, gradients: np.ndarray) -> np.ndarray:
        """The share (0-1) of each gradient (last axis over the parameters) that lies in the
        unidentified directions: 0 for a quantity the data fix."""
        scaled = gradients * self._scale
        size = np.linalg.norm(scaled, axis=-1)
        inside = np.linalg.norm(scaled @ self._null, axis=-1)
        return np.where(size > 0, inside / np.where(size > 0, size, 1.0), 0.0)

    def __repr__(self) -> str:
        return (
            f"Uncertainty(rank {self.rank} of {self.n_parameters}, "
            f"{len(self.identifiable)} identifiable combinations, "
            f"{len(self.unidentifiable)} unidentifiable groups)"
        )

    def _repr_html_(self) -> str:
        return _display.html_of(self) + f"<pre>{html.escape(self.summary())}</pre>"

    def combination(self, name: str) -> Combination:
        """The identifiable combination called ``name`` (``KeyError`` if the data do not fix
        it)."""
        for item in self.identifiable:
            if item.name == name:
                return item
        raise KeyError(f"{name!r} is not among the identifiable combinations")

    def summary(self) -> str:
        lines = [f"rank {self.rank} of {self.n_parameters} free parameters", "identifiable:"]
        lines += [f"  {item!r}" for item in self.identifiable]
        lines.append("not identifiable:" if self.unidentifiable else "nothing unidentifiable")
        lines += [f"  - {text}" for text in self.unidentifiable]
        return "\n".join(lines)


def _orthonormal(vectors: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    if vectors.size == 0:
        return vectors.reshape(vectors.shape[0], 0)
    u, s, _ = np.linalg.svd(vectors, full_matrices=False)
    return u[:, s > tolerance * max(1.0, s.max(initial=0.0))]


#: Rows of the Jacobian folded into its triangular factor at a time (a few MB for tens of
#: columns).
_CHUNK = 4096


def fold(r: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The triangular factor ``R`` of a QR decomposition of ``[r; rows]`` (at most ``m x m``
    for ``m`` columns), ``_CHUNK`` rows at a time: for ``r`` the factor of earlier rows, the
    factor of all of them (``R^T R = J^T J``; orthogonal steps, as stable as one QR of the
    whole). A matrix of rows x rows is never built. Raises ``SolverError`` for rows that are
    not finite (no covariance can be computed from them)."""
    for start in range(0, rows.shape[0], _CHUNK):
        chunk = rows[start : start + _CHUNK]
        if not np.all(np.isfinite(chunk)):
            raise SolverError(
                "the whitened Jacobian is not finite: no covariance can be computed from it"
            )
        r = np.linalg.qr(np.vstack([r, chunk]), mode="r")
    return r


def _right_singular(jacobian: np.ndarray, scale: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The singular values (descending) and the full square ``V^T`` (``m x m``) of ``jacobian
    * scale``, in memory independent of the rows: those of its triangular factor ``R`` (from
    :func:`fold`; ``R(J D) = R(J) D`` for the diagonal column scaling ``D``). A full SVD of
    the Jacobian built a matrix of rows x rows (5 GB at 3,000 samples)."""
    size = scale.size
    if jacobian.size == 0:
        return np.zeros(0), np.eye(size)
    r = fold(np.zeros((0, size)), jacobian) * scale
    # ``full_matrices`` adds the null directions when there are fewer rows than columns (U is
    # then rows x rows, with rows < m).
    _, singular, vt = np.linalg.svd(r, full_matrices=True)
    return singular, vt


def analyse(problem: FitProblem, theta: np.ndarray, jacobian: np.ndarray) -> Uncertainty:
    """The :class:`Uncertainty` of ``problem`` at ``theta`` from the data rows of its whitened
    Jacobian, or from any matrix with the same ``J^T J`` (its triangular factor from
    :func:`fold`, which a Jacobian assembled piece by piece gives). Raises ``SolverError``
    where the Jacobian or the covariance is not finite."""
    scale = problem.vector("scale")
    names = problem.labels()
    singular, vt = _right_singular(jacobian, scale)
    top = float(singular.max(initial=0.0))
    # The Jacobian's own noise floor: round-off, or the central differences' error where
    # geometry columns are differenced. Weakly determined directions above it stay
    # identifiable, with the large standard errors they deserve.
    differenced = any(name in problem.free for name in GEOMETRY)
    threshold = (1e-7 if differenced else 1e-10) * top
    rank = int(np.sum(singular > threshold))
    kept, null = vt[:rank].T, vt[rank:].T
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        cov_scaled = (kept / singular[:rank] ** 2) @ kept.T
        cov = scale[:, None] * cov_scaled * scale[None, :]
    if not np.all(np.isfinite(cov)):
        # Singular values whose squares leave float64 (a sigma far outside any instrument's):
        # no covariance, rather than NaN standard errors beside a converged fit.
        raise SolverError(
            f"the covariance is not finite (singular values {singular.min(initial=0.0):.3g} to "
            f"{top:.3g} of the whitened Jacobian, whose squares leave float64's range)"
        )

    def fixes(gradient: np.ndarray) -> bool:
        g = gradient * scale
        size = np.linalg.norm(g)
        return bool(size > 0 and np.linalg.norm(null.T @ g) <= _IDENTIFIABLE * size)

    def error(gradient: np.ndarray) -> float:
        return float(np.sqrt(max(gradient @ cov @ gradient, 0.0)))

    values = problem.unpack(theta)
    single = len(problem.settings) == 1
    rings = ring_quantities(problem, values) if "stiffness" in problem.free else []
    index = problem.index("stiffness")
    identifiable = [
        Combination(quantity.name, float(quantity.value), error(quantity.gradient), quantity.unit)
        for quantity in named_quantities(problem, theta, rings)
        if fixes(quantity.gradient)
    ]

    stderr: Dict[str, np.ndarray] = {}
    for name in problem.free:
        columns = problem.index(name)
        out = np.zeros(columns.shape)
        flat_out, flat_at = out.reshape(-1), columns.reshape(-1)
        for entry, position in enumerate(flat_at):
            column = int(position)
            if column < 0:
                continue
            unit = np.eye(theta.size)[column]
            flat_out[entry] = error(unit) if fixes(unit) else np.inf
        stderr[name] = out[0] if name == "stiffness" and single else out

    return Uncertainty(
        parameter_names=names,
        cov=cov,
        stderr=stderr,
        rank=rank,
        n_parameters=int(theta.size),
        identifiable=identifiable,
        unidentifiable=_describe(problem, values, rings, index, null, scale, names, single),
        _null=null,
        _scale=scale,
    )


def _describe(
    problem: FitProblem,
    values: Dict[str, np.ndarray],
    rings: list,
    index: np.ndarray,
    null: np.ndarray,
    scale: np.ndarray,
    names: List[str],
    single: bool,
) -> List[str]:
    """The null space in words: named structural directions first (each checked to lie in
    the null space), then whatever is left, by the parameters it moves most."""
    size = null.shape[0]
    removed = np.zeros((size, 0))
    words: List[str] = []

    def setting(s: int) -> str:
        return "" if single else f" (setting {s})"

    def try_name(directions: np.ndarray, text: str) -> None:
        nonlocal removed
        if directions.shape[1] == 0:
            return
        q = _orthonormal(directions / scale[:, None])
        inside = null @ (null.T @ q)
        if np.linalg.norm(inside - q) > 1e-3 * np.sqrt(q.shape[1]):
            return
        fresh = _orthonormal(q - removed @ (removed.T @ q))
        if fresh.shape[1] == 0:
            return
        removed = _orthonormal(np.hstack([removed, fresh]))
        count = fresh.shape[1]
        words.append(text.replace("{count}", str(count)).replace("{s}", "" if count == 1 else "s"))

    def ring_vectors(s: int, i: int, ring_directions: np.ndarray) -> np.ndarray:
        out = np.zeros((size, ring_directions.shape[1]))
        at = index[s, i]
        keep = at >= 0
        out[at[keep]] = ring_directions[keep]
        return out

    for s, i, ring in rings:
        h = ring["harmonics"]
        _, sv, vt = np.linalg.svd(h)
        high = vt[int(np.sum(sv > 1e-9 * sv[0])) :].T
        try_name(
            ring_vectors(s, i, high),
            f"segment {i}'s ring{setting(s)}: its angular harmonics above the 2nd "
            "({count} direction{s}); only the 0th-2nd (sum k, b, A of Eq. 15-16) enter the "
            "model",
        )
    for s in range(values["stiffness"].shape[0]) if rings else []:
        direction = np.zeros((size, 1))
        at = index[s].reshape(-1)
        keep = at >= 0
        direction[at[keep], 0] = values["stiffness"][s].reshape(-1)[keep]
        try_name(
            direction,
            f"the overall stiffness scale{setting(s)}: the poses depend only on stiffness "
            "ratios; tendon forces, known tip loads or gravity on known plate masses fix it",
        )
    for s, i, ring in rings:
        h = ring["harmonics"]
        seen = np.vstack([ring["bending_grad"], ring["axial_grad"]]) @ h.T
        _, sv, vt = np.linalg.svd(seen)
        hidden = vt[int(np.sum(sv > 1e-9 * sv[0])) :].T
        try_name(
            ring_vectors(s, i, h.T @ hidden),
            f"segment {i}'s ring{setting(s)}: A and b beyond its bending vector A^-1 b and "
            "its axial stiffness ({count} direction{s}); known tip loads reveal them",
        )
    for direction, text in _frame_symmetries(problem, values, rings, index, size):
        try_name(direction, text)
    frame = [j for j, name in enumerate(names) if name.startswith(("registration", "marker"))]
    tracked = any(kind != "force" for kinds in problem.kinds for kind in kinds)
    if frame and not tracked:
        try_name(
            np.eye(size)[:, frame] * scale[:, None],
            "the registration and the marker ({count} direction{s}): nothing the tracker sees "
            "was measured",
        )
    # The named directions lie in the null space to 1e-3 (try_name's test): what is left of
    # them after the projection is that small, far below the unit of a fresh direction.
    left = _orthonormal(null - removed @ (removed.T @ null), tolerance=0.1)
    if left.shape[1]:
        count = left.shape[1]
        plural = "s" if count > 1 else ""
        weight = np.sum(left**2, axis=1)
        where, advice = _where(rings, index, names, left, single)
        in_frame = float(weight[frame].sum()) if frame else 0.0
        if 0.05 < in_frame < count - 0.05:
            # Part tracker frame or marker, part arm: the data cannot tell them apart.
            words.append(
                f"{count} direction{plural} that {'trade' if plural else 'trades'} the "
                "registration and marker against the arm (a turned tracker frame with a moved "
                f"marker looks like a bend here), in {where}: fixed by "
                + "; ".join([_ADVICE["frame"]] + [a for a in advice if a != _ADVICE["frame"]])
            )
        else:
            words.append(
                f"{count} further direction{plural} the data see too faintly to fix (below the "
                f"Jacobian's noise floor), in {where}: fixed by " + "; ".join(advice)
            )
    return words


def _frame_symmetries(
    problem: FitProblem,
    values: Dict[str, np.ndarray],
    rings: list,
    index: np.ndarray,
    size: int,
) -> List[Tuple[np.ndarray, str]]:
    """The tracker frame's exact symmetries as directions in ``theta`` with their words
    (:func:`_describe` keeps those that lie in the null space). Turning the registration by
    ``-a`` about the base's z axis while every ring's pattern (its harmonics 0-2, all that
    linear springs feel), the marker offset and the marker axes turn by ``a`` about it leaves
    every prediction as it was: the arm's pose turns by ``a`` (``p -> Rz p``, the plate's axes
    ``Q -> Rz Q Rz^T``: the springs sit still while their stiffnesses turn) and the tracker
    frame turns it back. Gravity along the base's z keeps it; a stiffening law breaks it only
    through a ring's 3rd harmonic."""
    if "registration" not in problem.free:
        return []
    q_reg, _ = problem.registration(values)
    axis = rot.to_matrix(q_reg)[:, 2]  # the base's z in the tracker's frame
    turn = np.zeros(size)
    turn[problem.index("registration")[:3]] = -axis
    for s, i, ring in rings:
        h = ring["harmonics"]
        c = np.linalg.lstsq(h.T, values["stiffness"][s, i], rcond=None)[0]
        angles = problem.arm_for(values).spring_angles[i]
        # -dk/dphi of the ring's harmonics 0-2: the pattern turned by +a.
        slope = (
            -c[1] * np.sin(angles) + c[2] * np.cos(angles)
            - 2 * c[3] * np.sin(2 * angles) + 2 * c[4] * np.cos(2 * angles)
        )  # fmt: skip
        at = index[s, i]
        keep = at >= 0
        turn[at[keep]] = -slope[keep]
    m = values["marker_offset"]
    moved = []
    marker = problem.index("marker_offset")
    if "marker_offset" in problem.free and np.hypot(m[0], m[1]) > 1e-9:
        turn[marker[:2]] = [-m[1], m[0]]
        moved.append("the marker offset")
    seen_axes = any("orientation" in kinds for kinds in problem.kinds)
    axes_free = "marker_rotation" in problem.free and seen_axes
    if axes_free:
        turn[problem.index("marker_rotation")[2]] = 1.0
        moved.append("the marker axes")
    cures = [
        "the registration (a base-plate rigid body: prior={'registration': "
        "stiffarm.io.registration_from_body(...)})"
    ]
    if axes_free:
        cures.append("the marker axes (prior={'marker_rotation': ...})")
    if moved and moved[0] == "the marker offset":
        cures.append("the marker offset (prior={'marker_offset': ...}; it lies off the axis)")
    with_axes = ", with the marker axes free" if axes_free else ""
    turning = " and ".join([", ".join(["the rings"] + moved[:-1])] + moved[-1:])
    out = [
        (
            turn[:, None],
            f"turning the tracker frame about the arm's base z axis{with_axes} ({{count}} "
            f"direction{{s}}): {turning} turn with it and every pose looks the same; give "
            + " or ".join(cures),
        )
    ]
    # A still top plate (an unbent sweep): a shift of the registration along the base's z
    # axis against the marker's z, or against the tendon's zero (the height follows the
    # tendon one for one).
    shift = np.zeros(size)
    shift[problem.index("registration")[3:]] = axis
    if "marker_offset" in problem.free:
        along = shift.copy()
        along[marker[2]] = -1.0
        out.append(
            (
                along[:, None],
                "shifting the tracker frame along the arm's base z axis against the marker "
                "offset's z ({count} direction{s}): the top plate never turns in the sweep; "
                "bend the arm in it, or give the marker offset (prior={'marker_offset': ...})",
            )
        )
    if "tendon_offset" in problem.free:
        along = shift.copy()
        along[problem.index("tendon_offset").reshape(-1)[0]] = -1.0
        out.append(
            (
                along[:, None],
                "shifting the tracker frame along the arm's base z axis against the tendon "
                "offset ({count} direction{s}): the arm stays straight and its height follows "
                "the tendon; bend the arm in the sweep, or give the encoder's zero "
                "(prior={'tendon_offset': ...})",
            )
        )
    return out


#: What fixes each kind of leftover direction, in a user's words.
_ADVICE = {
    "bending": "a sweep that bends {segments} further (to the plate limits) or known tip loads",
    "level": "the tendon force or known tip loads (the stiffness scale)",
    "harmonics": "larger spring compressions (only a stiffening law tells a ring's harmonics "
    "above the 2nd apart, and faintly)",
    "frame": "a prior on the registration or the marker (prior=)",
    "tendon_offset": "the encoder's zero (prior={'tendon_offset': ...})",
    "spring_law": "a bench test of a spring (prior={'spring_law': ...})",
    "geometry": "measuring it (leave it out of free, initial= the measured value)",
    "stiffness": "a sweep that bends that segment further, or known tip loads",
}


def _where(
    rings: list, index: np.ndarray, names: List[str], left: np.ndarray, single: bool
) -> Tuple[str, List[str]]:
    """Where the orthonormal directions ``left`` (columns, scaled parameters) lie, by what a
    lab would change: each ring's level, bending (its harmonics 1-2: ``b`` and ``A``) and
    harmonics above the 2nd, the frames, the tendon offset, the law, the geometry: the
    largest shares in words, and what would fix each."""
    total = float(np.sum(left**2)) or 1.0
    shares: Dict[Tuple[str, str], float] = {}

    def add(kind: str, label: str, share: float) -> None:
        shares[kind, label] = shares.get((kind, label), 0.0) + share

    for s, i, ring in rings:
        at = index[s, i]
        if not np.all(at >= 0):
            continue  # a ring with a held spring: its springs are counted one by one below
        block = left[at]
        label = f"segment {i}" + ("" if single else f" (setting {s})")
        basis = _orthonormal(ring["harmonics"].T)  # the ring's harmonics 0-2
        level = basis[:, :1]
        bending = _orthonormal(basis - level @ (level.T @ basis))
        seen = [float(np.sum((part.T @ block) ** 2)) for part in (level, bending)]
        add("level", label, seen[0])
        add("bending", label, seen[1])
        add("harmonics", label, max(float(np.sum(block**2)) - sum(seen), 0.0))
    counted = {int(j) for _, _, ring_at in [(s, i, index[s, i]) for s, i, _ in rings]
               if np.all(ring_at >= 0) for j in ring_at}  # fmt: skip
    for j, name in enumerate(names):
        if j in counted:
            continue
        kind = name.split(".")[0].split("[")[0]
        weight = float(np.sum(left[j] ** 2))
        if kind in ("registration", "marker_offset", "marker_rotation"):
            add("frame", kind.replace("_", " "), weight)
        elif kind in ("tendon_offset", "spring_law"):
            add(kind, kind.replace("_", " "), weight)
        else:
            add("stiffness" if kind == "stiffness" else "geometry", name, weight)
    ranked = [item for item in sorted(shares.items(), key=lambda item: -item[1])[:4]]
    ranked = [item for item in ranked if item[1] / total >= 0.05] or ranked[:1]
    bent = ", ".join(label for (kind, label), _ in ranked if kind == "bending")
    parts, advice = [], []
    for (kind, label), share in ranked:
        noun = {
            "level": f"{label}'s ring level",
            "bending": f"{label}'s ring bending (b, A)",
            "harmonics": f"{label}'s ring harmonics above the 2nd",
        }.get(kind, label)
        parts.append(f"{noun} {share / total:.0%}")
        text = _ADVICE[kind].replace("{segments}", bent)
        if text not in advice:
            advice.append(text)
    return ", ".join(parts), advice
