"""The named quantities of a calibration: each ring's bending vector ``A^-1 b`` (Eq. 14),
its axial stiffness and the segments' ratios of it, ``A`` and ``b`` themselves (Eq. 15-16),
and every free parameter by its label, each as a value and its gradient in the parameter
vector (what the covariance, the profile intervals and the bootstrap read)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Tuple

import numpy as np

from ._problem import UNITS, FitProblem


@dataclass(frozen=True)
class Quantity:
    """A function of the parameters at one point: its value, gradient (over ``theta``) and
    unit."""

    name: str
    value: float
    gradient: np.ndarray
    unit: str


def ring_quantities(
    problem: FitProblem, values: Dict[str, np.ndarray]
) -> List[Tuple[int, int, dict]]:
    """Per setting and segment: the ring's ``A``, ``b``, ``u = A^-1 b``, axial stiffness and
    the gradients of each in the ring's stiffnesses, and its harmonic matrix."""
    angles = problem.arm_for(values).spring_angles
    out = []
    for s in range(values["stiffness"].shape[0]):
        for i in range(problem.arm.n_segments):
            k = values["stiffness"][s, i]
            e = np.column_stack([np.cos(angles[i]), np.sin(angles[i])])
            a = (k[:, None, None] * e[:, :, None] * e[:, None, :]).sum(axis=0)
            b = k @ e
            u = np.linalg.solve(a, b)
            along = e @ u  # e_v . u
            # du/dk_v = A^-1 e_v (1 - e_v.u);  d(sum k - b.u)/dk_v = (1 - e_v.u)^2
            bending_grad = np.linalg.solve(a, (e * (1 - along)[:, None]).T)
            exact = problem.model.lengths == "exact"
            axial = float(k.sum() - b @ u) if exact else float(k.sum())
            axial_grad = (1 - along) ** 2 if exact else np.ones_like(k)
            harmonics = np.array(
                [
                    np.ones_like(k),
                    e[:, 0],
                    e[:, 1],
                    np.cos(2 * angles[i]),
                    np.sin(2 * angles[i]),
                ]
            )
            ring = dict(
                a=a,
                b=b,
                u=u,
                bending_grad=bending_grad,
                axial=axial,
                axial_grad=axial_grad,
                e=e,
                harmonics=harmonics,
            )
            out.append((s, i, ring))
    return out


def parameter_units(problem: FitProblem) -> List[str]:
    """The unit of every entry of ``theta``."""
    out = []
    for name in problem.free:
        block = problem.blocks[name]
        for label, keep in zip(block.labels, block.free.reshape(-1)):
            if not keep:
                continue
            if name == "registration":
                out.append("rad" if "rotation" in label else "mm")
            else:
                out.append(UNITS[name])
    return out


def named_quantities(
    problem: FitProblem, theta: np.ndarray, rings: List[Tuple[int, int, dict]]
) -> List[Quantity]:
    """Every named quantity at ``theta`` (``rings`` from :func:`ring_quantities` there, empty
    when the stiffness is held), identifiable or not, in the order the uncertainty lists
    them: bending vectors, axial ratios, then per ring its axial stiffness, ``A`` and ``b``,
    then the parameters by label."""
    single = len(problem.settings) == 1
    index = problem.index("stiffness")
    out: List[Quantity] = []

    def lift(s: int, i: int, ring_gradient: np.ndarray) -> np.ndarray:
        g = np.zeros(theta.size)
        at = index[s, i]
        keep = at >= 0
        g[at[keep]] = ring_gradient[keep]
        return g

    def where(s: int, i: int) -> str:
        return f"[{i}]" if single else f"[{s}, {i}]"

    axial_by_setting: Dict[int, List[Tuple[float, np.ndarray]]] = {}
    for s, i, ring in rings:
        for axis, label in enumerate("xy"):
            gradient = lift(s, i, ring["bending_grad"][axis])
            out.append(
                Quantity(f"bending_vector{where(s, i)}.{label}", ring["u"][axis], gradient, "")
            )
        axial_by_setting.setdefault(s, []).append((ring["axial"], lift(s, i, ring["axial_grad"])))
    for s, entries in axial_by_setting.items():
        first, first_grad = entries[0]
        for i, (value, gradient) in enumerate(entries[1:], start=1):
            ratio_grad = (gradient * first - value * first_grad) / first**2
            out.append(Quantity(f"axial_ratio{where(s, i)}", value / first, ratio_grad, ""))
    for s, i, ring in rings:
        e = ring["e"]
        out.append(
            Quantity(
                f"axial_stiffness{where(s, i)}",
                ring["axial"],
                lift(s, i, ring["axial_grad"]),
                "N/mm",
            )
        )
        for label, (r, c) in (("xx", (0, 0)), ("xy", (0, 1)), ("yy", (1, 1))):
            # dA_rc/dk_v = e_v,r e_v,c (Eq. 15)
            gradient = lift(s, i, e[:, r] * e[:, c])
            out.append(Quantity(f"A{where(s, i)}.{label}", ring["a"][r, c], gradient, "N/mm"))
        for axis, label in enumerate("xy"):
            gradient = lift(s, i, e[:, axis])
            out.append(Quantity(f"b{where(s, i)}.{label}", ring["b"][axis], gradient, "N/mm"))
    for column, (name, unit) in enumerate(zip(problem.labels(), parameter_units(problem))):
        out.append(Quantity(name, float(theta[column]), np.eye(theta.size)[column], unit))
    return out


def quantities_at(problem: FitProblem, theta: np.ndarray) -> List[Quantity]:
    """:func:`named_quantities` at ``theta``, its rings computed there."""
    values = problem.unpack(theta)
    rings = ring_quantities(problem, values) if "stiffness" in problem.free else []
    return named_quantities(problem, theta, rings)


def quantity_at(problem: FitProblem, theta: np.ndarray, name: str) -> Quantity:
    """The quantity called ``name`` at ``theta`` (``KeyError`` for a name none has)."""
    for quantity in quantities_at(problem, theta):
        if quantity.name == name:
            return quantity
    raise KeyError(name)
