"""L1, L2 and L-infinity norms of discrete systems, for scaling and error bounds.

For x[k+1] = A x + B u, y = C x + D u the impulse response is h[0] = D,
h[k] = C A^(k-1) B. Its L1 norm sum_k |h_ij[k]| bounds |y_i| for any input with
|u_j| <= 1 (and is the smallest such bound), its L2 norm gives the variance a white
input of unit variance produces, and its L-infinity norm max_w |H_ij(e^jw)| bounds
the amplitude of a sinusoidal response.

:func:`impulse_norms` runs the impulse response until each element's tail, two
consecutive windows of ``window`` samples, has fallen below ``rtol`` of its sum so far
(then the remainder of a geometrically decaying tail is below that too), up to
``max_steps``. A response still decaying then, geometrically (the last windows' sums
falling by one ratio below 1, steady to 2 %), gets its remaining tail extrapolated from
the larger of the last two ratios (a slow but damped mode: an estimate, not a proof);
one that is not (an integrator, an undamped pole) is reported as not converged and its
L1 norm as infinite. It iterates
the smaller of the system and its dual (A^T from the outputs), so many inputs and few
outputs cost what few inputs do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class ImpulseNorms:
    """Norms of each element h_ij (outputs x inputs)."""

    l1: np.ndarray
    l2: np.ndarray
    converged: np.ndarray
    steps: int
    #: The norms of the first ``horizon`` samples h[0..horizon-1] (what a run of that
    #: many samples from rest can accumulate); equal to l1, l2 without a horizon.
    l1_horizon: np.ndarray
    l2_horizon: np.ndarray


@njit(cache=True)
def _norms(A, B, C, D, max_steps, window, rtol, horizon):  # pragma: no cover - compiled
    p, m = D.shape
    l1 = np.abs(D).copy()
    l2 = D * D
    l1_h = l1.copy()
    l2_h = l2.copy()
    tail = np.zeros((p, m))
    previous = np.full((p, m), np.inf)
    ratio = np.full((p, m), np.inf)
    earlier = np.full((p, m), np.inf)
    quiet = np.zeros((p, m), dtype=np.int64)
    X = B.copy()
    n_done = 0
    step = 0
    for step in range(1, max_steps + 1):
        H = C @ X
        for i in range(p):
            for j in range(m):
                a = abs(H[i, j])
                l1[i, j] += a
                l2[i, j] += a * a
                tail[i, j] += a
                if step < horizon:
                    l1_h[i, j] += a
                    l2_h[i, j] += a * a
        X = A @ X
        if step % window == 0:
            n_done = 0
            for i in range(p):
                for j in range(m):
                    if tail[i, j] <= rtol * l1[i, j]:
                        quiet[i, j] += 1
                    else:
                        quiet[i, j] = 0
                    if quiet[i, j] >= 2:
                        n_done += 1
                    earlier[i, j] = ratio[i, j]
                    if previous[i, j] < np.inf:
                        ratio[i, j] = tail[i, j] / previous[i, j] if previous[i, j] > 0 else 0.0
                    previous[i, j] = tail[i, j]
                    tail[i, j] = 0.0
            if n_done == p * m and step >= horizon:
                break
    converged = quiet >= 2
    # A response still decaying at max_steps, geometrically by the ratio r per window
    # (the last two windows' ratios agree): its remaining sum is about previous r / (1 - r)
    # (and the squares' with r^2).
    for i in range(p):
        for j in range(m):
            r = max(ratio[i, j], earlier[i, j])
            steady = abs(ratio[i, j] - earlier[i, j]) <= 0.02 * max(r, 1e-300)
            if not converged[i, j] and r < 0.9999 and steady and previous[i, j] < np.inf:
                l1[i, j] += previous[i, j] * r / (1.0 - r)
                l2[i, j] += previous[i, j] ** 2 / window * r * r / (1.0 - r * r)
                converged[i, j] = True
    return l1, l2, converged, step, l1_h, l2_h


def impulse_norms(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  max_steps: int = 1 << 20, window: int = 2048, rtol: float = 1e-12,
                  horizon: int | None = None) -> ImpulseNorms:
    """L1 and L2 norms of every element of a discrete system's impulse response.

    Parameters
    ----------
    A, B, C, D : ndarray
    max_steps : int
        The longest response run.
    window : int
        Samples per convergence check.
    rtol : float
        A window whose sum is below ``rtol`` of the total so far counts as decayed.
    horizon : int, optional
        Also the norms of the first ``horizon`` samples (at most ``max_steps``).

    Returns
    -------
    ImpulseNorms
        ``l1`` is inf where the response did not decay within ``max_steps``.
    """
    A, B, C, D = (np.ascontiguousarray(M, dtype=np.float64) for M in (A, B, C, D))
    limit = 0 if horizon is None else min(int(horizon), max_steps + 1)
    if C.shape[0] < B.shape[1]:  # the dual: h^T of (A^T, C^T, B^T, D^T)
        l1, l2, ok, steps, l1_h, l2_h = _norms(A.T.copy(), C.T.copy(), B.T.copy(),
                                               D.T.copy(), max_steps, window, rtol, limit)
        l1, l2, ok, l1_h, l2_h = l1.T, l2.T, ok.T, l1_h.T, l2_h.T
    else:
        l1, l2, ok, steps, l1_h, l2_h = _norms(A, B, C, D, max_steps, window, rtol, limit)
    l1 = np.where(ok, l1, np.inf)
    if horizon is None:
        l1_h, l2_h = l1, l2
    return ImpulseNorms(l1, np.sqrt(l2), ok, int(steps), l1_h, np.sqrt(l2_h))


def peak_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, points: int = 4096
              ) -> np.ndarray:
    """max over the unit circle of |H_ij(e^jw)| (outputs x inputs), on a grid of
    ``points`` log-spaced frequencies from 1e-7 rad/sample plus, just beside, every
    pole's angle (where a light damping puts the peak). A pole on the circle gives a
    large finite value there (about 1e7 for an integrator), not inf: tell such
    elements by :func:`impulse_norms`' convergence flags."""
    return peak_gain_at(A, B, C, D, points)[0]


def peak_gain_at(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                 points: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """:func:`peak_gain` and where each element peaks, rad/sample (0 for a static
    element, whose gain D is the same everywhere).

    Returns
    -------
    (ndarray, ndarray)
        The peaks and their angles, both outputs x inputs; an infinite peak (a singular
        zI - A on the grid) has angle nan.
    """
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    angles = np.abs(np.angle(poles))
    # Beside each pole's angle, not on it: a pole on the circle (D's integrator) makes
    # zI - A singular there, and only the elements that see it are unbounded.
    near = angles[angles > 1e-7] * (1.0 + 1e-9)
    grid = np.concatenate([np.geomspace(1e-7, np.pi, points), near])
    z = np.exp(1j * grid)
    n = A.shape[0]
    peak = np.abs(D).astype(float)
    where = np.zeros(peak.shape)
    for chunk, w in zip(np.array_split(z, max(1, z.size // 512)),
                        np.array_split(grid, max(1, z.size // 512)), strict=True):
        M = chunk[:, None, None] * np.eye(n) - A
        try:
            H = C @ np.linalg.solve(M, np.broadcast_to(B, (chunk.size,) + B.shape)) + D
        except np.linalg.LinAlgError:
            return np.full(peak.shape, np.inf), np.full(peak.shape, np.nan)
        gains = np.abs(H)
        best = np.argmax(gains, axis=0)
        higher = np.max(gains, axis=0) > peak
        peak = np.where(higher, np.max(gains, axis=0), peak)
        where = np.where(higher, w[best], where)
    return peak, where
