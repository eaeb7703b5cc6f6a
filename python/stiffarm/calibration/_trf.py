"""A trust-region reflective least-squares solver on the folded normal equations: SciPy's
``least_squares(method="trf")`` (BSD licence; Branch, Coleman and Li's reflective trust
region, More's exact trust-region step) ported to work on the triangular factor ``R`` of
``[J | r]`` alone, so that a fit of any number of samples holds ``(m + 1)^2`` numbers of its
Jacobian, never ``rows x m`` (:func:`stiffarm.calibrate` uses it; pure NumPy)."""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Tuple

import numpy as np

_EPS = float(np.finfo(float).eps)
#: ``least_squares``' default tolerances and its words for each status.
TOLERANCE = 1e-8
_STATUS = {
    0: "The maximum number of function evaluations is exceeded.",
    1: "`gtol` termination condition is satisfied.",
    2: "`ftol` termination condition is satisfied.",
    3: "`xtol` termination condition is satisfied.",
    4: "Both `ftol` and `xtol` termination conditions are satisfied.",
}


def rho(loss: str, f: np.ndarray, f_scale: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robust loss ``rho(f^2)`` of each residual and its first two derivatives in ``f^2``,
    with ``least_squares``' ``f_scale`` ``C``: ``rho(s) = C^2 rho_1(s / C^2)``."""
    z = (f / f_scale) ** 2
    if loss == "soft_l1":
        t = 1 + z
        r0, r1, r2 = 2 * (t**0.5 - 1), t**-0.5, -0.5 * t**-1.5
    elif loss == "huber":
        inside = z <= 1
        outer = np.where(inside, 1.0, z)
        r0 = np.where(inside, z, 2 * outer**0.5 - 1)
        r1 = np.where(inside, 1.0, outer**-0.5)
        r2 = np.where(inside, 0.0, -0.5 * outer**-1.5)
    elif loss == "cauchy":
        t = 1 + z
        r0, r1, r2 = np.log1p(z), 1 / t, -1 / t**2
    else:  # arctan
        t = 1 + z**2
        r0, r1, r2 = np.arctan(z), 1 / t, -2 * z / t**2
    return r0 * f_scale**2, r1, r2 / f_scale**2


def robust(
    loss: str, f: np.ndarray, jacobian: Optional[np.ndarray], f_scale: float
) -> Tuple[float, np.ndarray, Optional[np.ndarray]]:
    """Rows as ``least_squares`` weighs them for ``loss``: ``sum rho(f^2)`` (twice their
    cost), the residuals and the Jacobian rows scaled so that the Gauss-Newton model of the
    loss is that of the scaled least squares (``sqrt(rho' + 2 rho'' f^2)``, at least eps)."""
    if loss == "linear":
        return float(f @ f), f, jacobian
    r0, r1, r2 = rho(loss, f, f_scale)
    weight = r1 + 2 * r2 * f**2
    weight[weight < _EPS] = _EPS
    weight **= 0.5
    scaled = None if jacobian is None else jacobian * weight[:, None]
    return float(np.sum(r0)), f * (r1 / weight), scaled


def trf(
    linearise: Callable[[np.ndarray], Tuple[float, np.ndarray, np.ndarray]],
    evaluate: Callable[[np.ndarray], Optional[float]],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    scale: np.ndarray,
    rows: int,
    ftol: float,
    xtol: float,
    gtol: float,
    max_nfev: int,
) -> Dict[str, Any]:
    """SciPy's ``trf`` (``least_squares``; BSD licence; Branch, Coleman and Li's reflective
    trust region, More's exact trust-region step) on the triangular factor: ``linearise(x)``
    gives the cost, ``R`` and ``z`` (``J = Q R``, ``Q^T f = z``), ``evaluate(x)`` a trial's
    cost. Every quantity ``trf`` takes from ``J`` and ``f`` is one of ``R``'s: the SVD of
    ``J D`` (or of ``[J D; diag]``) has the singular values and right vectors of ``R D``'s,
    ``U^T f`` is ``U_R^T z``, the gradient ``R^T z``, and the model's quadratic forms norms
    of ``R D s``. ``rows`` is the count of residuals (the rank test's)."""
    bounded = bool(np.any(np.isfinite(lower)) or np.any(np.isfinite(upper)))
    x = strictly_feasible(x0, lower, upper, 1e-10)
    n = x.size
    cost, r, z = linearise(x)
    nfev = njev = 1
    g = r.T @ z
    scale_inv = 1 / scale
    if bounded:
        v, dv = _coleman_li(x, g, lower, upper)
        v[dv != 0] *= scale_inv[dv != 0]
        delta = float(np.linalg.norm(x * scale_inv / v**0.5))
    else:
        delta = float(np.linalg.norm(x * scale_inv))
    if delta == 0:
        delta = 1.0
    alpha = 0.0  # the Levenberg-Marquardt parameter
    status: Optional[int] = None
    g_norm = float(np.linalg.norm(g, ord=np.inf))
    while True:
        if bounded:
            v, dv = _coleman_li(x, g, lower, upper)
            g_norm = float(np.linalg.norm(g * v, ord=np.inf))
        else:
            g_norm = float(np.linalg.norm(g, ord=np.inf))
        if g_norm < gtol:
            status = 1
        if status is not None or nfev == max_nfev:
            break
        diag_h: Optional[np.ndarray] = None
        if bounded:
            v[dv != 0] *= scale_inv[dv != 0]
            d = v**0.5 * scale
            diag_h = g * dv * scale
        else:
            d = scale
        g_h = d * g
        j_h = r * d
        system = j_h if diag_h is None else np.vstack([j_h, np.diag(diag_h**0.5)])
        u, s, vt = np.linalg.svd(system, full_matrices=False)
        uf = u[:n].T @ z
        back = max(0.995, 1 - g_norm)
        reduction = -1.0
        while reduction <= 0 and nfev < max_nfev:
            p_h, alpha = _trust_region(n, rows, uf, s, vt.T, delta, alpha)
            if diag_h is None:
                step_h, step = p_h, d * p_h
                predicted = -_quadratic(j_h, g_h, step_h)
                x_new = x + step
            else:
                step, step_h, predicted = _select_step(
                    x, j_h, diag_h, g_h, d * p_h, p_h, d, delta, lower, upper, back
                )
                x_new = strictly_feasible(x + step, lower, upper, 0.0)
            cost_new = evaluate(x_new)
            nfev += 1
            step_h_norm = float(np.linalg.norm(step_h))
            if cost_new is None:
                delta = 0.25 * step_h_norm
                continue
            reduction = cost - cost_new
            delta_new, ratio = _update_radius(
                delta, reduction, predicted, step_h_norm, step_h_norm > 0.95 * delta
            )
            status = _termination(
                reduction,
                cost,
                float(np.linalg.norm(step)),
                float(np.linalg.norm(x)),
                ratio,
                ftol,
                xtol,
            )
            if status is not None:
                break
            with np.errstate(divide="ignore", invalid="ignore"):
                alpha *= delta / delta_new
            delta = delta_new
        if reduction > 0:
            assert cost_new is not None  # (a trial without a cost reduces nothing)
            x, cost = x_new, cost_new
            if status is not None:
                break  # (``trf`` linearises here once more, for ``grad`` alone)
            _, r, z = linearise(x)
            njev += 1
            g = r.T @ z
    if status is None:
        status = 0
    active = _active(x, lower, upper, xtol) if bounded else np.zeros(n, dtype=int)
    return dict(
        x=x,
        cost=cost,
        grad=g,
        optimality=g_norm,
        active_mask=active,
        nfev=nfev,
        njev=njev,
        status=status,
        message=_STATUS[status],
        success=status > 0,
    )


def _quadratic(
    j_h: np.ndarray, g: np.ndarray, s: np.ndarray, diag: Optional[np.ndarray] = None
) -> float:
    """``0.5 s^T (J^T J + diag) s + g^T s`` (``least_squares``' ``evaluate_quadratic``)."""
    js = j_h @ s
    q = js @ js
    if diag is not None:
        q += (s * diag) @ s
    return float(0.5 * q + s @ g)


def _line(
    j_h: np.ndarray,
    g: np.ndarray,
    s: np.ndarray,
    diag: Optional[np.ndarray] = None,
    s0: Optional[np.ndarray] = None,
) -> Tuple[float, float, float]:
    """That quadratic along ``s0 + t s``: ``a t^2 + b t + c`` (``build_quadratic_1d``)."""
    v = j_h @ s
    a = v @ v
    if diag is not None:
        a += (s * diag) @ s
    a *= 0.5
    b = g @ s
    c = 0.0
    if s0 is not None:
        u = j_h @ s0
        b += u @ v
        c = 0.5 * (u @ u) + g @ s0
        if diag is not None:
            b += (s0 * diag) @ s
            c += 0.5 * (s0 * diag) @ s0
    return float(a), float(b), float(c)


def _line_minimum(
    a: float, b: float, low: float, high: float, c: float = 0.0
) -> Tuple[float, float]:
    """The minimum of ``a t^2 + b t + c`` over ``[low, high]`` (``minimize_quadratic_1d``)."""
    points = [low, high]
    if a != 0:
        extremum = -0.5 * b / a
        if low < extremum < high:
            points.append(extremum)
    t = np.asarray(points)
    y = t * (a * t + b) + c
    best = int(np.argmin(y))
    return float(t[best]), float(y[best])


def _to_bound(
    x: np.ndarray, s: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> Tuple[float, np.ndarray]:
    """How far along ``s`` the first bound is, and which entries reach it (-1 lower, 1 upper)
    (``step_size_to_bound``)."""
    moving = np.nonzero(s)
    steps = np.full_like(x, np.inf)
    with np.errstate(over="ignore"):
        steps[moving] = np.maximum((lower - x)[moving] / s[moving], (upper - x)[moving] / s[moving])
    least = float(np.min(steps))
    return least, np.equal(steps, least) * np.sign(s).astype(int)


def _active(x: np.ndarray, lower: np.ndarray, upper: np.ndarray, rtol: float) -> np.ndarray:
    """-1 / 1 where ``x`` is on its lower / upper bound to ``rtol`` (of the bound, at least
    1), else 0 (``find_active_constraints``)."""
    active = np.zeros_like(x, dtype=int)
    if rtol == 0:
        active[x <= lower] = -1
        active[x >= upper] = 1
        return active
    below, above = x - lower, upper - x
    with np.errstate(invalid="ignore"):
        low = np.isfinite(lower) & (below <= np.minimum(above, rtol * np.maximum(1, np.abs(lower))))
        high = np.isfinite(upper) & (
            above <= np.minimum(below, rtol * np.maximum(1, np.abs(upper)))
        )
    active[low] = -1
    active[high] = 1
    return active


def strictly_feasible(
    x: np.ndarray, lower: np.ndarray, upper: np.ndarray, rstep: float
) -> np.ndarray:
    """``x`` moved off its bounds: by ``rstep`` (relative, at least absolute), or to the next
    float inside for ``rstep=0`` (``make_strictly_feasible``)."""
    out = x.copy()
    active = _active(x, lower, upper, rstep)
    low, high = active == -1, active == 1
    if rstep == 0:
        out[low] = np.nextafter(lower[low], upper[low])
        out[high] = np.nextafter(upper[high], lower[high])
    else:
        out[low] = lower[low] + rstep * np.maximum(1, np.abs(lower[low]))
        out[high] = upper[high] - rstep * np.maximum(1, np.abs(upper[high]))
    tight = (out < lower) | (out > upper)
    out[tight] = 0.5 * (lower[tight] + upper[tight])
    return out


def _coleman_li(
    x: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> Tuple[np.ndarray, np.ndarray]:
    """Coleman and Li's scaling ``v`` (the distance to the bound the descent points at, else
    1) and its derivative ``dv`` (``CL_scaling_vector``)."""
    v, dv = np.ones_like(x), np.zeros_like(x)
    towards = (g < 0) & np.isfinite(upper)
    v[towards], dv[towards] = upper[towards] - x[towards], -1
    towards = (g > 0) & np.isfinite(lower)
    v[towards], dv[towards] = x[towards] - lower[towards], 1
    return v, dv


def _crossing(x: np.ndarray, s: np.ndarray, delta: float) -> Tuple[float, float]:
    """The roots ``t`` of ``|x + t s| = delta`` (``intersect_trust_region``)."""
    a = s @ s
    if a == 0:
        raise ValueError("`s` is zero.")
    b = x @ s
    c = x @ x - delta**2
    if c > 0:
        raise ValueError("`x` is not within the trust region.")
    root = np.sqrt(b * b - a * c)
    q = -(b + np.copysign(root, b))
    t1, t2 = q / a, c / q
    return (float(t1), float(t2)) if t1 < t2 else (float(t2), float(t1))


def _trust_region(
    n: int,
    m: int,
    uf: np.ndarray,
    s: np.ndarray,
    v: np.ndarray,
    delta: float,
    initial_alpha: float,
    rtol: float = 0.01,
    max_iter: int = 10,
) -> Tuple[np.ndarray, float]:
    """More's trust-region step from the SVD ``J = U S V^T`` (``uf = U^T f``): the
    Gauss-Newton step where it fits in ``delta``, else the damped one on the boundary and
    its Levenberg-Marquardt parameter (``solve_lsq_trust_region``)."""

    def phi_and_derivative(alpha: float) -> Tuple[float, float]:
        denom = s**2 + alpha
        p_norm = np.linalg.norm(suf / denom)
        return p_norm - delta, -np.sum(suf**2 / denom**3) / p_norm

    suf = s * uf
    full_rank = bool(m >= n and s[-1] > _EPS * m * s[0])
    if full_rank:
        p = -v @ (uf / s)
        if np.linalg.norm(p) <= delta:
            return p, 0.0
    alpha_upper = np.linalg.norm(suf) / delta
    if full_rank:
        phi, phi_prime = phi_and_derivative(0.0)
        alpha_lower = -phi / phi_prime
    else:
        alpha_lower = 0.0
    if not full_rank and initial_alpha == 0:
        alpha = max(0.001 * alpha_upper, (alpha_lower * alpha_upper) ** 0.5)
    else:
        alpha = initial_alpha
    for _ in range(max_iter):
        if alpha < alpha_lower or alpha > alpha_upper:
            alpha = max(0.001 * alpha_upper, (alpha_lower * alpha_upper) ** 0.5)
        phi, phi_prime = phi_and_derivative(alpha)
        if phi < 0:
            alpha_upper = alpha
        ratio = phi / phi_prime
        alpha_lower = max(alpha_lower, alpha - ratio)
        alpha -= (phi + delta) * ratio / delta
        if np.abs(phi) < rtol * delta:
            break
    p = -v @ (suf / (s**2 + alpha))
    p *= delta / np.linalg.norm(p)
    return p, float(alpha)


def _update_radius(
    delta: float, reduction: float, predicted: float, step_norm: float, bound_hit: bool
) -> Tuple[float, float]:
    """The trust region's next radius and the ratio of the actual to the predicted cost
    reduction (``update_tr_radius``)."""
    if predicted > 0:
        ratio = reduction / predicted
    elif predicted == reduction == 0:
        ratio = 1.0
    else:
        ratio = 0.0
    if ratio < 0.25:
        delta = 0.25 * step_norm
    elif ratio > 0.75 and bound_hit:
        delta *= 2.0
    return delta, ratio


def _termination(
    reduction: float,
    cost: float,
    step_norm: float,
    x_norm: float,
    ratio: float,
    ftol: float,
    xtol: float,
) -> Optional[int]:
    """``least_squares``' status: 2 for ``ftol``, 3 for ``xtol``, 4 for both, else None."""
    f_met = reduction < ftol * cost and ratio > 0.25
    x_met = step_norm < xtol * (xtol + x_norm)
    if f_met and x_met:
        return 4
    if f_met:
        return 2
    if x_met:
        return 3
    return None


def _select_step(
    x: np.ndarray,
    j_h: np.ndarray,
    diag_h: np.ndarray,
    g_h: np.ndarray,
    p: np.ndarray,
    p_h: np.ndarray,
    d: np.ndarray,
    delta: float,
    lower: np.ndarray,
    upper: np.ndarray,
    back: float,
) -> Tuple[np.ndarray, np.ndarray, float]:
    """The best of the trust-region step (cut at the first bound and stepped back by
    ``back``), its reflection off that bound and the bounded Cauchy step, with the predicted
    cost reduction (``trf``'s ``select_step``)."""
    if np.all((x + p >= lower) & (x + p <= upper)):
        return p, p_h, -_quadratic(j_h, g_h, p_h, diag_h)
    p_stride, hits = _to_bound(x, p, lower, upper)
    r_h = p_h.copy()
    r_h[hits.astype(bool)] *= -1
    r = d * r_h
    p = p * p_stride
    p_h = p_h * p_stride
    on_bound = x + p
    _, to_tr = _crossing(p_h, r_h, delta)
    to_bound, _ = _to_bound(on_bound, r, lower, upper)
    r_stride = min(to_bound, to_tr)
    if r_stride > 0:
        r_low = (1 - back) * p_stride / r_stride
        r_high = back * to_bound if r_stride == to_bound else to_tr
    else:
        r_low, r_high = 0.0, -1.0
    if r_low <= r_high:
        a, b, c = _line(j_h, g_h, r_h, diag_h, p_h)
        r_stride, r_value = _line_minimum(a, b, r_low, r_high, c)
        r_h = r_h * r_stride + p_h
        r = r_h * d
    else:
        r_value = np.inf
    p = p * back
    p_h = p_h * back
    p_value = _quadratic(j_h, g_h, p_h, diag_h)
    ag_h = -g_h
    ag = d * ag_h
    to_tr = delta / np.linalg.norm(ag_h)
    to_bound, _ = _to_bound(x, ag, lower, upper)
    ag_stride = back * to_bound if to_bound < to_tr else to_tr
    a, b, _ = _line(j_h, g_h, ag_h, diag_h)
    ag_stride, ag_value = _line_minimum(a, b, 0.0, ag_stride)
    ag_h = ag_h * ag_stride
    ag = ag * ag_stride
    if p_value < r_value and p_value < ag_value:
        return p, p_h, -p_value
    if r_value < p_value and r_value < ag_value:
        return r, r_h, -r_value
    return ag, ag_h, -ag_value
