"""Before an experiment: the uncertainty a planned calibration would give, from the Fisher
information at a guess of the arm."""

from __future__ import annotations

from typing import (
    Any,
    Dict,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Union,
)

import numpy as np
from numpy.typing import ArrayLike

from .._arm import DEFAULT_MODEL, Arm, as_arm
from .._arrays import as_float_array
from .._core import Model
from .._errors import StiffarmError, invalid
from ._inputs import _fit_problem, _free, _registration, _sigma, _start, _tip_forces
from ._measurements import Measurements, _unchecked
from ._problem import KINDS, measured_kinds
from ._search import _factor
from ._uncertainty import Uncertainty, analyse


# -- planning ----------------------------------------------------------------------------
def _planned(plan: Any, where: str) -> Tuple[np.ndarray, Optional[np.ndarray], Tuple[str, ...]]:
    """One planned setting's tendon lengths (mm, finite and > 0: the plan has no encoder
    offset), tip forces (N) and measured kinds; errors blame ``plan`` (``where`` says which
    setting of a list)."""
    if isinstance(plan, Measurements):
        tendon, tip_force, measure = plan.tendon_length, plan.tip_force, tuple(measured_kinds(plan))
        if not measure:
            raise invalid(
                "plan", f"{where}measures nothing but the tendon (no position, quaternion or force)"
            )
    elif isinstance(plan, Mapping):
        unknown = set(plan) - {"tendon_length", "tip_force", "measure"}
        if unknown:
            raise invalid(
                "plan",
                f"{where}unknown keys {sorted(unknown, key=str)}; allowed tendon_length, "
                "tip_force, measure",
            )
        if "tendon_length" not in plan:
            raise invalid("plan", f"{where}needs 'tendon_length' (mm, one per planned sample)")
        try:
            tendon = as_float_array("plan", plan["tendon_length"]).reshape(-1)
        except StiffarmError as error:
            reason = str(error).split(": ", 1)[-1]
            raise invalid("plan", f"{where}tendon_length: {reason}") from None
        if tendon.size == 0:
            raise invalid("plan", f"{where}tendon_length: expected at least one sample (mm)")
        tip_force = _tip_forces("plan", f"{where}tip_force: ", plan.get("tip_force"), tendon.size)
        if tip_force is not None and not np.all(np.isfinite(tip_force)):
            raise invalid("plan", f"{where}tip_force: expected finite values (N)")
        measure = plan.get("measure", ("position", "orientation"))
        measure = (measure,) if isinstance(measure, str) else measure
        if (
            not isinstance(measure, (list, tuple))
            or not measure
            or any(kind not in KINDS for kind in measure)
        ):
            raise invalid("plan", f"{where}measure: got {measure!r}, allowed some of {list(KINDS)}")
        measure = tuple(measure)
    else:
        raise invalid(
            "plan", f"{where}expected a Measurements or a dict, got {type(plan).__name__}"
        )
    bad = np.flatnonzero(~(np.isfinite(tendon) & (tendon > 0)))
    if bad.size:
        raise invalid(
            "plan",
            f"{where}tendon_length: sample {bad[0]} is {tendon[bad[0]]:g} mm, allowed finite "
            "and > 0 mm",
        )
    return tendon, tip_force, measure


def expected_uncertainty(
    arm: Arm,
    stiffness: ArrayLike,
    plan: Any,
    sigma: Mapping[str, float],
    *,
    free: Union[str, Sequence[str]] = ("stiffness",),
    model: Model = DEFAULT_MODEL,
    registration: Optional[ArrayLike] = None,
    marker_offset: Optional[ArrayLike] = None,
    gravity: Optional[ArrayLike] = None,
) -> Uncertainty:
    """Before an experiment: the standard errors, rank and identifiable combinations that a
    planned experiment would give, from the Fisher information at a guess of the arm
    (``stiffness``, ``registration``, ``marker_offset``) with noise ``sigma``.

    Args:
        arm: the arm as guessed.
        stiffness: the guess, N/mm: ``(n_segments, n_springs)``, or per setting
            ``(n_settings, n_segments, n_springs)``; finite and > 0.
        plan: a :class:`Measurements` (its tendon lengths, tip forces and which kinds it
            measures; the measured values are not used) or a dict ``{"tendon_length": (n,),
            "tip_force": (n, 3) or None, "measure": ("position", "orientation", "force")}``;
            or a list of them, one per stiffness setting (``stiffness`` then per setting).
            Tendon lengths are mm, finite and > 0 (the plan has no encoder offset).
        sigma: as in :func:`calibrate`, required (each within ``[1e-9, 1e9]`` of its unit).
        free: as in :func:`calibrate`.
        model: as in :func:`calibrate`.
        registration: the guessed 4x4 transform from the base frame to the tracker's (mm),
            or None (the identity).
        marker_offset: the guessed tracked point in the top plate's frame, ``(3,)`` mm, or
            None (the plate's centre).
        gravity: as in :func:`calibrate`.

    Returns:
        the :class:`Uncertainty` :func:`calibrate` would report on such data (to first order:
        the data's noise, not a fit's local minima, limits what it says). Its memory is that
        of the plan and a constant: the Jacobian is folded into its triangular factor a few
        thousand samples at a time.
    """
    plans = list(plan) if isinstance(plan, (list, tuple)) else [plan]
    if not plans:
        raise invalid("plan", "expected at least one planned setting")
    if sigma is None:
        raise invalid("sigma", "expected the planned noise, e.g. {'position': 0.5}")
    planned = [
        _planned(item, f"setting {s}: " if len(plans) > 1 else "") for s, item in enumerate(plans)
    ]
    measured = [k for k in KINDS if any(k in kinds for _, _, kinds in planned)]
    sigma_values, _ = _sigma(sigma, measured)
    free_names = _free(free)
    as_arm(arm)
    k = as_float_array("stiffness", stiffness)
    shape = (len(plans), arm.n_segments, arm.n_springs)
    try:
        k = np.broadcast_to(k, shape).copy()
    except ValueError:
        raise invalid(
            "stiffness", f"expected shape {shape[1:]} or {shape}, got {k.shape}"
        ) from None
    if not np.all(np.isfinite(k) & (k > 0)):
        raise invalid("stiffness", "expected finite values > 0 N/mm")
    initial: Dict[str, Any] = {"stiffness": k}
    if registration is not None:
        _registration(registration, "registration")
        initial["registration"] = registration
    if marker_offset is not None:
        initial["marker_offset"] = _start("marker_offset", marker_offset, (3,), "marker_offset")
    # Placeholders (views, no memory per sample), replaced piece by piece by the model's own
    # values at the guess.
    settings = [
        _unchecked(
            tendon_length=tendon,
            position=np.broadcast_to(np.zeros(3), (tendon.size, 3))
            if "position" in kinds
            else None,
            quaternion=np.broadcast_to(np.array([1.0, 0.0, 0.0, 0.0]), (tendon.size, 4))
            if "orientation" in kinds
            else None,
            tendon_force=np.broadcast_to(0.0, (tendon.size,)) if "force" in kinds else None,
            tip_force=tip_force,
        )
        for tendon, tip_force, kinds in planned
    ]
    flat = k[0].reshape(-1)
    problem = _fit_problem(
        arm,
        settings,
        free_names,
        sigma_values,
        model,
        gravity,
        initial,
        np.zeros_like(flat),
        np.full_like(flat, np.inf),
        k,
    )
    problem.blocks["stiffness"].scale = k.copy()
    theta = problem.theta()
    values = problem.unpack(theta)

    def at_the_guess(pieces: List[Measurements]) -> List[Measurements]:
        # Noise-free data at the guess: the residuals vanish and the Jacobian is the
        # Fisher information's square root (the orientation residual's chain needs the
        # measured orientation to equal the model's).
        out = []
        for s, data in enumerate(pieces):
            try:
                seen = problem.predict(values, k[s], data.tendon_length, data.tip_force, False)
            except StiffarmError as error:
                raise invalid(
                    "plan", f"the guess has no pose at a planned sample: {error}"
                ) from error
            out.append(
                _unchecked(
                    tendon_length=data.tendon_length,
                    position=None if data.position is None else seen["position"],
                    quaternion=None if data.quaternion is None else seen["quaternion"],
                    tendon_force=None if data.tendon_force is None else seen["tendon_force"],
                    tip_force=data.tip_force,
                )
            )
        return out

    _, factor, failure = _factor(problem, theta, at_the_guess, residuals=False)
    if failure is not None:
        raise invalid("plan", f"the guess has no derivatives at a planned sample: {failure}")
    return analyse(problem, theta, factor)
