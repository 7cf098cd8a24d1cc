"""Many independent local maximisations in a box, batched: a projected BFGS per problem.

The eq. 51 search refines the best points of many ``rho`` at once (:mod:`.majorant`). Its
problems are independent, but stacking them into one problem for a scalar optimiser (as
scipy's L-BFGS-B needs) gives them one line search and one stopping test: a problem whose
step fails stops the others, and one far from its optimum keeps the converged ones
iterating. :func:`maximize_batched` gives every problem its own quasi-Newton matrix, step
length and stop, while each step evaluates the functions of all the unfinished problems in
one call (the expensive part: a batched FMU probe).

Each iteration of a problem, with ``g`` the forward-difference gradient (stepping inwards at
the upper bound, as for L-BFGS-B before):

1. the free variables are those not held at a bound by the gradient;
2. the direction is ``H g`` on them (``H``: BFGS inverse Hessian of ``-f``, started at the
   identity and rescaled by ``s^T y / y^T y`` at the first update), or ``g`` when that is no
   ascent direction;
3. a line search along the projected path ``clip(x + alpha p)`` in three stages of steps
   (longer and shorter than the first, then ever shorter ones), each stage one call for every
   problem still searching: the best step that meets Armijo's condition is taken (a call
   costs as much as many points: on the joint-space robot of Application 3, 0.75 ms for one
   point, 2.2 ms for 64, so several steps at once cost less than one after another);
4. BFGS update of ``H`` when the curvature ``y^T s`` is positive; when the line search along
   ``H g`` finds no increase, ``H`` is reset and the next step goes along ``g``.

A problem stops when its projected gradient is below ``gtol``, when a step improves ``f`` by
less than ``ftol`` relative (the tests and defaults of L-BFGS-B), when its line search finds
no increase, or after ``maxiter`` iterations.

Example
-------
>>> import numpy as np
>>> def value(x, rows):   # -(x - c_k)^2 for two problems, the second held by its bound
...     c = np.array([[0.5], [3.0]])[rows]
...     return -np.sum((x - c) ** 2, axis=1)
>>> x, f = maximize_batched(value, np.zeros((2, 1)), np.array([-1.0]), np.array([2.0]))
>>> np.round(x[:, 0], 6).tolist()
[0.5, 2.0]
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["maximize_batched"]

#: The stages of a line search, steps in units of the first: each stage's steps are tried
#: in one call (all problems together), the best that meets Armijo is kept; a problem goes to
#: the next stage only when none does, and is done when the last stage fails.
_STAGES = (np.array([4.0, 2.0, 1.0, 0.5, 0.25]), np.array([0.1, 0.03, 0.01]),
           np.array([3e-3, 1e-3, 3e-4, 1e-4]))
_ARMIJO = 1e-4


def _gradient(value, x: np.ndarray, rows: np.ndarray, upper: np.ndarray,
              step: float) -> tuple[np.ndarray, np.ndarray]:
    """``f`` and its forward-difference gradient at ``x (n, D)``: one call of ``n (D + 1)``
    points."""
    n, D = x.shape
    h = step * (1.0 + np.abs(x))
    h = np.where(x + h > upper, -h, h)
    points = np.concatenate([x[None], x[None] + h[None] * np.eye(D)[:, None, :]])
    f = value(points.reshape(-1, D), np.tile(rows, D + 1)).reshape(D + 1, n)
    return f[0], ((f[1:] - f[0]).T / h)


def maximize_batched(
    value: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    maxiter: int = 200,
    gtol: float = 1e-5,
    ftol: float = 2.220446049250313e-09,
    step: float = 1e-7,
) -> tuple[np.ndarray, np.ndarray]:
    """Maximise ``K`` independent functions, each over the box ``[lower, upper]``.

    Parameters
    ----------
    value : callable
        ``value(x, rows) -> (n,)``: problem ``rows[i]``'s function at ``x[i]`` (``x (n, D)``);
        called with the points of many problems at once.
    x0 : array (K, D)
        Starts (clipped into the box).
    lower, upper : array (D,)
        Bounds (``-inf``/``inf`` for a free variable).
    maxiter, gtol, ftol : int, float, float
        Iterations per problem; tolerance on the projected gradient and on the relative
        increase of a step (see the module docstring).
    step : float
        Relative forward-difference step of the gradient.

    Returns
    -------
    x : array (K, D)
        The maximisers found.
    f : array (K,)
        The functions there.
    """
    x = np.clip(np.array(x0, dtype=float), lower, upper)
    K, D = x.shape
    eye = np.eye(D)
    f, g = _gradient(value, x, np.arange(K), upper, step)
    H = np.repeat(eye[None], K, axis=0)
    fresh = np.ones(K, bool)  # H is the identity: scale the first step, rescale at update
    active = np.arange(K)
    for _ in range(maxiter):
        xa, fa, ga = x[active], f[active], g[active]
        free = ~(((xa <= lower) & (ga < 0)) | ((xa >= upper) & (ga > 0)))
        gf = np.where(free, ga, 0.0)
        keep = np.abs(gf).max(axis=1) > gtol
        p = np.where(free, np.einsum("kij,kj->ki", H[active], gf), 0.0)
        uphill = np.einsum("ki,ki->k", gf, p) > 0
        p[~uphill] = gf[~uphill]
        H[active[~uphill]] = eye
        fresh[active[~uphill]] = True
        alpha = np.where(fresh[active], np.minimum(1.0, 1.0 / np.maximum(
            np.linalg.norm(p, axis=1), 1e-300)), 1.0)
        # line search in stages, each one call for all the problems still searching: the
        # best of a stage's steps that meets Armijo is taken, else the next, shorter stage
        x_new = xa.copy()
        accepted = np.zeros(len(active), bool)
        pending = np.flatnonzero(keep)
        for stage in _STAGES:
            if not pending.size:
                break
            n, S = pending.size, stage.size
            steps = alpha[pending, None] * stage  # (n, S)
            trial = np.clip(xa[pending, None, :] + steps[:, :, None] * p[pending, None, :],
                            lower, upper)
            ft = value(trial.reshape(-1, D), np.repeat(active[pending], S)).reshape(n, S)
            slope = np.einsum("ki,kji->kj", ga[pending], trial - xa[pending, None, :])
            ok = (ft >= fa[pending, None] + _ARMIJO * slope) & (ft > fa[pending, None])
            best = np.argmax(np.where(ok, ft, -np.inf), axis=1)
            found = ok[np.arange(n), best]
            done = pending[found]
            x_new[done] = trial[found, best[found]]
            accepted[done] = True
            pending = pending[~found]
        # a quasi-Newton direction that failed: once more along the gradient, H reset
        retry = active[keep & ~accepted & ~fresh[active]]
        H[retry], fresh[retry] = eye, True
        moved = np.flatnonzero(accepted)
        if not moved.size and not retry.size:
            break
        rows = active[moved]
        if not moved.size:
            active = retry
            continue
        f_moved, g_moved = _gradient(value, x_new[moved], rows, upper, step)
        s = x_new[moved] - xa[moved]
        y = ga[moved] - g_moved  # the change of the gradient of -f
        sy = np.einsum("ki,ki->k", s, y)
        update = sy > 1e-12 * np.linalg.norm(s, axis=1) * np.linalg.norm(y, axis=1)
        if update.any():
            u, su, yu, syu = rows[update], s[update], y[update], sy[update]
            Hu = H[u]
            scale = np.einsum("ki,ki->k", yu, yu)
            first = fresh[u]
            Hu[first] = eye * (syu[first] / scale[first])[:, None, None]
            r = 1.0 / syu
            A = eye - r[:, None, None] * su[:, :, None] * yu[:, None, :]
            H[u] = A @ Hu @ np.swapaxes(A, 1, 2) + r[:, None, None] * su[:, :, None] \
                * su[:, None, :]
            fresh[u] = False
        gain = f_moved - fa[moved]
        x[rows], f[rows], g[rows] = x_new[moved], f_moved, g_moved
        small = gain <= ftol * np.maximum(np.maximum(np.abs(fa[moved]), np.abs(f_moved)), 1.0)
        active = np.union1d(rows[~small], retry)
        if not active.size:
            break
    return x, f
