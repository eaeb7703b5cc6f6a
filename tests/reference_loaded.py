"""An independent reference for springs that are not linear and for loads: the
minimum of the arm's total potential, found by SciPy, with nothing from stiffarm.

Total potential = spring energy - work of the loads. Each spring's length is the Eq. 2 spring
vector measured along the segment axis (``reference.signed_spring_lengths``, full vector norms,
no closed form), its energy ``k_v W(l0 - l)`` with ``W`` the law's integral (NumPy polynomials;
SciPy's ``PchipInterpolator`` antiderivative for tables, extended linearly with the end
slopes). Loads: a tip force (N) at the end effector and gravity (m/s^2) on each segment's top
plate (kg), at the plate's centre, both in the base frame: work ``F . P + sum m g . c`` in
N mm. Constraints: the tendon is one-sided (``sum d <= l_t``: a load may slacken it), each
segment's plate cone ``|s| <= d / (2 R_o)`` (Eq. 3), ``d >= 0``. Solved by SLSQP: energies
and lengths compare; positions to ~1e-5 mm on flat minima.
"""

from __future__ import annotations

import numpy as np
import reference
from scipy.interpolate import PchipInterpolator
from scipy.optimize import minimize


def law_energy(delta, law=None):
    """``W(delta)`` per unit stiffness, mm^2. ``law``: None or ``("linear",)``,
    ``("polynomial", c)``, ``("table", compression, force)``."""
    delta = np.asarray(delta, float)
    if law is None or law[0] == "linear":
        return 0.5 * delta**2
    if law[0] == "polynomial":
        c = np.asarray(law[1], float)
        return 0.5 * delta**2 + sum(cj * delta ** (j + 3) / (j + 3) for j, cj in enumerate(c))
    x, y = np.asarray(law[1], float), np.asarray(law[2], float)
    curve = PchipInterpolator(x, y)
    slope = curve.derivative()
    integral = curve.antiderivative()
    inside = np.clip(delta, x[0], x[-1])
    energy = integral(inside) - integral(0.0)
    # Linear beyond the ends: W grows by f_end step + f'_end step^2 / 2.
    for end in (x[0], x[-1]):
        beyond = (
            np.where(delta < x[0], delta - x[0], 0.0)
            if end == x[0]
            else np.maximum(delta - x[-1], 0.0)
        )
        energy = energy + curve(end) * beyond + 0.5 * slope(end) * beyond**2
    return energy


def potential_parts(z, arm_data, loads):
    """(spring energy N mm, work of the loads N mm, tip position mm, lengths) at ``z`` =
    (d_1..d_n, s_1x, s_1y, ..., s_nx, s_ny)."""
    stiffness, rest, radius, thickness, law = arm_data
    tip_force, gravity, mass = loads
    n = stiffness.shape[0]
    lengths, bending = z[:n], z[n:].reshape(n, 2)
    tips = [reference.tip_from_s(bending[i], max(lengths[i], 1e-12)) for i in range(n)]
    energy = 0.0
    for i in range(n):
        springs = reference.signed_spring_lengths(tips[i], stiffness.shape[1], radius[i])
        energy += float(np.sum(stiffness[i] * law_energy(rest[i] - springs, law)))
    frames = reference.compose(tips, thickness)
    position = frames[-1][:3, 3]
    work = float(np.dot(tip_force, position))
    for i in range(n):
        # The top plate's centre: its outer face less half its thickness along its normal.
        centre = frames[i + 1][:3, 3] - frames[i + 1][:3, 2] * thickness[i] / 2.0
        work += float(mass[i] * np.dot(gravity, centre))
    return energy, work, position, lengths


def brute_force_loaded(
    stiffness,
    rest_length,
    spring_radius,
    plate_radius,
    tendon_length,
    law=None,
    tip_force=(0.0, 0.0, 0.0),
    gravity=(0.0, 0.0, 0.0),
    plate_mass=0.0,
    thickness=0.0,
    start_lengths=None,
):
    """The total potential's minimum. Returns (tip position mm, segment lengths mm, spring
    energy N mm, total potential N mm)."""
    stiffness = np.atleast_2d(np.asarray(stiffness, float))
    n = stiffness.shape[0]

    def per_segment(value):
        return np.broadcast_to(np.asarray(value, float), (n,)).copy()

    rest, radius = per_segment(rest_length), per_segment(spring_radius)
    plate, thick, mass = per_segment(plate_radius), per_segment(thickness), per_segment(plate_mass)
    arm_data = (stiffness, rest, radius, thick, law)
    loads = (np.asarray(tip_force, float), np.asarray(gravity, float), mass)

    def total(z):
        energy, work, _, _ = potential_parts(z, arm_data, loads)
        return energy - work

    constraints = [{"type": "ineq", "fun": lambda z: tendon_length - np.sum(z[:n])}]
    for i in range(n):
        constraints.append(
            {
                "type": "ineq",
                "fun": lambda z, i=i: (
                    (z[i] / (2 * plate[i])) ** 2 - z[n + 2 * i] ** 2 - z[n + 2 * i + 1] ** 2
                ),
            }
        )
    if start_lengths is None:
        start_lengths = np.minimum(rest, tendon_length / n) * 0.99
    z0 = np.concatenate([np.asarray(start_lengths, float), np.full(2 * n, 1e-4)])
    fit = minimize(
        total,
        z0,
        method="SLSQP",
        constraints=constraints,
        bounds=[(1e-9, None)] * n + [(-1, 1)] * (2 * n),
        options={"ftol": 1e-16, "maxiter": 3000},
    )
    # A second pass from the first's answer on the potential less its value there: SLSQP's
    # stopping test is relative to |f| and its forward-difference gradient is good to ~1e-8:
    # together they stop it ~1e-6 mm short on flat minima (central differences here).
    first = fit.x.copy()
    offset = total(first)
    fit = minimize(
        lambda z: total(z) - offset,
        first,
        method="SLSQP",
        jac="3-point",
        constraints=constraints,
        bounds=[(1e-9, None)] * n + [(-1, 1)] * (2 * n),
        options={"ftol": 1e-16, "maxiter": 3000},
    )
    z = fit.x
    # Land on the feasible set (SLSQP meets constraints to a tolerance): lengths within the
    # tendon, bending within the cones.
    lengths = np.maximum(z[:n], 0.0)
    if lengths.sum() > tendon_length:
        lengths *= tendon_length / lengths.sum()
    bending = z[n:].reshape(n, 2).copy()
    for i in range(n):
        limit = min(lengths[i] / (2 * plate[i]), 1.0)
        norm = np.hypot(*bending[i])
        if norm > limit:
            bending[i] *= limit / norm
    z = np.concatenate([lengths, bending.ravel()])
    energy, work, position, lengths = potential_parts(z, arm_data, loads)
    return position, lengths, energy, energy - work
