"""Levenberg–Marquardt for small dense nonlinear least squares (a few parameters, many
residuals), with a forward-difference Jacobian.

Why not ``scipy.optimize.least_squares``: importing ``scipy.optimize`` costs every
``threedarm process`` about 0.12 s (a third of the time the command spends on its own work
for a minute of data), and the one fit on that path (the aligned refinement's hinge fit,
``core.aligned_refinement``) is a plain unbounded problem with a linear loss. It converges
to the same minimum as scipy's default (trust-region reflective) to within the same
tolerances: ``tests/core/test_small_least_squares.py`` compares the two.

Minimises ``½‖f(x)‖²`` in the scaled variables ``z = x / x_scale`` (the ``x_scale`` of
scipy's ``least_squares``: the size of a step that matters for each parameter). Steps solve
``[J_z; √λ I] δ = [−f; 0]`` by least squares (no normal equations: the Jacobians here are
ill-conditioned when a parameter is barely observed); ``λ`` follows Nielsen's rule. Stops as
scipy's does: the cost changed by less than ``ftol`` relative and the model predicted no more,
the step was below ``xtol`` relative, or the scaled gradient below ``gtol``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: The forward-difference step relative to max(1, |x|) (scipy's '2-point' default).
REL_STEP = float(np.sqrt(np.finfo(np.float64).eps))


@dataclass
class LeastSquaresResult:
    """``x`` (n,) the solution, ``fun`` (m,) the residuals there, ``jac`` (m, n) their
    Jacobian there (in ``x``, not scaled), ``cost`` ½‖fun‖², ``nfev`` residual evaluations
    (the Jacobian's included), ``status`` 1 gtol, 2 ftol, 3 xtol, 0 evaluations used up."""

    x: Array
    fun: Array
    jac: Array
    cost: float
    nfev: int
    status: int


def forward_jacobian(fun: Callable[[Array], Array], x: Array, f: Array) -> tuple[Array, int]:
    """(m, n) forward differences of ``fun`` at ``x`` (where it is ``f``), and the number of
    evaluations (n). Step ``REL_STEP·max(1, |x_j|)`` with the sign of ``x_j`` (+ at 0)."""
    sign = np.where(x >= 0.0, 1.0, -1.0)
    h = REL_STEP * sign * np.maximum(1.0, np.abs(x))
    jac = np.empty((len(f), len(x)))
    for j in range(len(x)):
        xj = x.copy()
        xj[j] += h[j]
        jac[:, j] = (fun(xj) - f) / (xj[j] - x[j])  # the step as represented
    return jac, len(x)


def least_squares_lm(
    fun: Callable[[Array], ArrayLike],
    x0: ArrayLike,
    x_scale: ArrayLike = 1.0,
    *,
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: float = 1e-8,
    max_nfev: int | None = None,
) -> LeastSquaresResult:
    """Minimise ``½‖fun(x)‖²`` from ``x0`` (n,); ``fun`` returns the (m,) residuals.
    ``max_nfev`` default ``100·n`` (scipy's for this method family). Raises ``ValueError``
    when the residuals at ``x0`` are not finite."""

    def f_of(x: Array) -> Array:
        return np.asarray(fun(x), dtype=np.float64).ravel()

    x = np.array(x0, dtype=np.float64, copy=True).ravel()
    n = len(x)
    scale = np.broadcast_to(np.asarray(x_scale, dtype=np.float64), (n,)).copy()
    limit = max_nfev if max_nfev is not None else 100 * n
    f = f_of(x)
    if not np.all(np.isfinite(f)):
        raise ValueError("residuals are not finite at the starting point")
    cost = 0.5 * float(f @ f)
    jac, nfev = forward_jacobian(f_of, x, f)
    nfev += 1
    lam = -1.0  # set from the first Jacobian
    nu = 2.0
    status = 0
    while nfev < limit:
        jz = jac * scale  # d f / d z
        g = jz.T @ f
        if float(np.max(np.abs(g), initial=0.0)) < gtol:
            status = 1
            break
        if lam < 0.0:
            lam = 1e-3 * float(np.max(np.sum(jz * jz, axis=0), initial=0.0)) or 1e-3
        a = np.vstack([jz, np.sqrt(lam) * np.eye(n)])
        b = np.concatenate([-f, np.zeros(n)])
        dz = np.linalg.lstsq(a, b, rcond=None)[0]
        dx = dz * scale
        x_new = x + dx
        f_new = f_of(x_new)
        nfev += 1
        cost_new = 0.5 * float(f_new @ f_new) if np.all(np.isfinite(f_new)) else np.inf
        # Predicted reduction of the linear model: −gᵀδ − ½‖J δ‖².
        jd = jz @ dz
        predicted = -float(g @ dz) - 0.5 * float(jd @ jd)
        actual = cost - cost_new
        rho = actual / predicted if predicted > 0.0 else -1.0
        z_norm = float(np.linalg.norm(x / scale))
        small_step = float(np.linalg.norm(dz)) <= xtol * (xtol + z_norm)
        if rho > 0.0:
            small_change = abs(actual) <= ftol * cost and predicted <= ftol * cost
            x, f, cost = x_new, f_new, cost_new
            jac, k = forward_jacobian(f_of, x, f)
            nfev += k
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            if small_change:
                status = 2
                break
            if small_step:
                status = 3
                break
        else:
            lam *= nu
            nu *= 2.0
            if small_step:  # even a step this small does not reduce the cost
                status = 3
                break
    return LeastSquaresResult(x, f, jac, cost, nfev, status)
