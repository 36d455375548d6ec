"""Gain and phase margins at the DAC of a batch of samples, in one compiled call.

The loop is broken at the torquer command (``dac``, the break point of
:mod:`mesg.margins` every torque passes through: its margins are the honest ones for
torquer and amplifier gain drift). Its return ratio is L = -K P, with K the DSP from the
ADC to the DAC command (Gc D plus the stiffness term; fixed: the design's) and P the
analog plant from the DAC to the ADC (per sample): continuous P(s) = C (sI - A)^-1 B;
digital P(z) = C (zI - Phi)^-1 (G_new + G_old z^-1) z^-w (zero-order hold, the DAC
update a fraction of a sample late, w whole samples of delay), as
:func:`mesg.tolerance.evaluate.digital_closed` builds the loop. P is solved per point
(a small LU with partial pivoting); K through the DSP's Hessenberg form (an orthogonal
similarity, computed once: no eigenvectors, which two identical axes' controllers make
ill-conditioned), and on the scan grid once by dense solves.

Four SISO loops are scanned per sample: each axis's loop-at-a-time ratio with the other
axis closed, l_x = L_xx - L_xy L_yx / (1 + L_yy) (and l_y), and the two characteristic
loci, the eigenvalues of L (followed by continuity along the grid): a gain or phase
change common to both axes (a torquer or amplifier drift on both) reaches instability
where a locus does. For an isotropic loop the loci are the forward and backward whirl
loops p +- i q of :class:`mesg.margins.BreakPointMargins`; for an anisotropic one they
add what loop-at-a-time misses. Each loop is scanned on a log grid
(:data:`GRID_POINTS`, an interval subdivided where the loop turns fast, as around the
lightly damped nutation), and every crossing found is refined by regula falsi
(Illinois) on the exact function:

* a phase crossing (Im l = 0, Re l < 0; and 0 Hz and the DSP's Nyquist frequency, where
  l is real, when finite) gives the critical gain k = -1/l: an increase margin
  20 log10 k when k > 1, a decrease margin -20 log10 k when k < 1;
* a gain crossing (|l| = 1) gives the phase margin 180 deg + arg l, wrapped to
  [-180, 180).

The sample's margins are the smallest over the four loops and all crossings (inf where
there is none; NaN when the loop is not finite somewhere on the grid). The tests
compare them with :func:`mesg.margins.break_point_margins`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from mesg.tolerance.evaluate import Design, analog_plants, sampled_plants
from mesg.tolerance.sampling import Plants

#: Log-spaced points per scan, from :data:`F_MIN_HZ` to Nyquist (digital) or 50 x the
#: sample rate (continuous); intervals where l turns by more than :data:`_TURN_RAD` or
#: changes its magnitude by more than a factor e^:data:`_TURN_LOG` are subdivided.
GRID_POINTS = 800
F_MIN_HZ = 1e-2
_SUBDIVIDE = 24
_TURN_RAD = 0.35
_TURN_LOG = 0.5
_BISECTIONS = 80
_COS_TURN = math.cos(_TURN_RAD)
_GROW2 = math.exp(2.0 * _TURN_LOG)


@dataclass(frozen=True)
class BatchMargins:
    """Margins at the DAC of each sample, one domain.

    Attributes
    ----------
    domain : str
    gain_down_db, gain_up_db : ndarray, shape (n,)
        The smallest gain decrease / increase that destabilises either axis's loop, dB
        (>= 0; inf when none does).
    phase_deg : ndarray, shape (n,)
        The smallest |phase margin| over the gain crossings, deg (inf when none).
    """

    domain: str
    gain_down_db: np.ndarray
    gain_up_db: np.ndarray
    phase_deg: np.ndarray

    @property
    def gain_db(self) -> np.ndarray:
        """min(decrease, increase): the gain margin both ways."""
        return np.minimum(self.gain_down_db, self.gain_up_db)


@njit(cache=True, inline="always")
def _abs2(z):  # pragma: no cover - compiled
    return z.real * z.real + z.imag * z.imag


@njit(cache=True)
def _plant(x, inv_x, scale, M, G_new, G_old, C, work):  # pragma: no cover - compiled
    """P = C (xI - M)^-1 (G_new + G_old / x) scale, by Gaussian elimination with partial
    pivoting in ``work`` (m, m + 2)."""
    m = M.shape[0]
    for r in range(m):
        for c in range(m):
            work[r, c] = -M[r, c] + (x if r == c else 0j)
        work[r, m] = (G_new[r, 0] + G_old[r, 0] * inv_x) * scale
        work[r, m + 1] = (G_new[r, 1] + G_old[r, 1] * inv_x) * scale
    for k in range(m):
        pivot = k
        for r in range(k + 1, m):
            if _abs2(work[r, k]) > _abs2(work[pivot, k]):
                pivot = r
        if pivot != k:
            for c in range(k, m + 2):
                work[k, c], work[pivot, c] = work[pivot, c], work[k, c]
        d = work[k, k]
        if d == 0:
            return np.nan + 0j, np.nan + 0j, np.nan + 0j, np.nan + 0j
        for r in range(k + 1, m):
            f = work[r, k] / d
            if f != 0:
                for c in range(k, m + 2):
                    work[r, c] -= f * work[k, c]
    for k in range(m - 1, -1, -1):
        for col in range(m, m + 2):
            acc = work[k, col]
            for c in range(k + 1, m):
                acc -= work[k, c] * work[c, col]
            work[k, col] = acc / work[k, k]
    p00 = p01 = p10 = p11 = 0j
    for j in range(m):
        p00 += C[0, j] * work[j, m]
        p01 += C[0, j] * work[j, m + 1]
        p10 += C[1, j] * work[j, m]
        p11 += C[1, j] * work[j, m + 1]
    return p00, p01, p10, p11


@njit(cache=True)
def _controller(x, H, Bq, Cq, Dk, work):  # pragma: no cover - compiled
    """K = Cq (xI - H)^-1 Bq + Dk with H upper Hessenberg (the DSP's form), by
    elimination with pivoting between neighbouring rows in ``work`` (n, n + 2)."""
    n = H.shape[0]
    if n == 0:
        return Dk[0, 0] + 0j, Dk[0, 1] + 0j, Dk[1, 0] + 0j, Dk[1, 1] + 0j
    for r in range(n):
        for c in range(n):
            work[r, c] = -H[r, c] + (x if r == c else 0j)
        work[r, n] = Bq[r, 0]
        work[r, n + 1] = Bq[r, 1]
    for k in range(n - 1):
        if _abs2(work[k + 1, k]) > _abs2(work[k, k]):
            for c in range(k, n + 2):
                work[k, c], work[k + 1, c] = work[k + 1, c], work[k, c]
        d = work[k, k]
        if d == 0:
            return np.nan + 0j, np.nan + 0j, np.nan + 0j, np.nan + 0j
        f = work[k + 1, k] / d
        if f != 0:
            for c in range(k, n + 2):
                work[k + 1, c] -= f * work[k, c]
    for k in range(n - 1, -1, -1):
        for col in range(n, n + 2):
            acc = work[k, col]
            for c in range(k + 1, n):
                acc -= work[k, c] * work[c, col]
            work[k, col] = acc / work[k, k]
    k00, k01, k10, k11 = Dk[0, 0] + 0j, Dk[0, 1] + 0j, Dk[1, 0] + 0j, Dk[1, 1] + 0j
    for j in range(n):
        k00 += Cq[0, j] * work[j, n]
        k01 += Cq[0, j] * work[j, n + 1]
        k10 += Cq[1, j] * work[j, n]
        k11 += Cq[1, j] * work[j, n + 1]
    return k00, k01, k10, k11


@njit(cache=True, inline="always")
def _point(f, digital, period, whole):  # pragma: no cover - compiled
    """(x, 1/x, x^-whole) at frequency f: z on the unit circle, or s = j w."""
    if not digital:
        return complex(0.0, 2.0 * math.pi * f), 0j, 1.0 + 0j
    if f == 0.0:
        return 1.0 + 0j, 1.0 + 0j, 1.0 + 0j
    w = 2.0 * math.pi * f * period
    x = complex(math.cos(w), math.sin(w))
    inv = x.conjugate()
    return x, inv, inv ** whole


@njit(cache=True)
def _loops(k, p):  # pragma: no cover - compiled
    """The four SISO loops of L = -K P: l_x, l_y (loop-at-a-time) and the eigenvalues
    of L (unordered)."""
    k00, k01, k10, k11 = k
    p00, p01, p10, p11 = p
    l00 = -(k00 * p00 + k01 * p10)
    l01 = -(k00 * p01 + k01 * p11)
    l10 = -(k10 * p00 + k11 * p10)
    l11 = -(k10 * p01 + k11 * p11)
    half = 0.5 * (l00 + l11)
    root = (0.25 * (l00 - l11) ** 2 + l01 * l10) ** 0.5
    return (l00 - l01 * l10 / (1.0 + l11), l11 - l10 * l01 / (1.0 + l00),
            half + root, half - root)


@njit(cache=True)
def _at(f, which, reference, digital, period, whole, M, G_new, G_old, C, H, Bq, Cq, Dk,
        pwork, kwork):  # pragma: no cover - compiled
    """Loop ``which`` (0, 1: axes; 2, 3: loci) at f; a locus is the eigenvalue nearer
    ``reference``."""
    x, inv, scale = _point(f, digital, period, whole)
    lx, ly, e1, e2 = _loops(_controller(x, H, Bq, Cq, Dk, kwork),
                            _plant(x, inv, scale, M, G_new, G_old, C, pwork))
    if which == 0:
        return lx
    if which == 1:
        return ly
    return e1 if _abs2(e1 - reference) <= _abs2(e2 - reference) else e2


@njit(cache=True)
def _value(kind, value):  # pragma: no cover - compiled
    return value.imag if kind == 0 else math.log(abs(value))


@njit(cache=True)
def _refine(kind, fa, fb, la, lb, which, digital, period, whole, M, G_new, G_old, C, H, Bq,
            Cq, Dk, pwork, kwork):  # pragma: no cover - compiled
    """The zero of Im l (kind 0) or ln|l| (kind 1) between fa and fb, by the Illinois
    variant of regula falsi in log f on the exact function; l there."""
    xa, xb = math.log(fa), math.log(fb)
    ga, gb = _value(kind, la), _value(kind, lb)
    lm = la if abs(ga) < abs(gb) else lb
    side = 0
    last = math.inf
    for _ in range(_BISECTIONS):
        xm = xb - gb * (xb - xa) / (gb - ga) if gb != ga else 0.5 * (xa + xb)
        if not xa < xm < xb:
            xm = 0.5 * (xa + xb)
        if abs(xm - last) <= 1e-14 * max(abs(xm), 1.0) or xb - xa <= 1e-15 * max(abs(xa), 1.0):
            break
        last = xm
        t = (xm - math.log(fa)) / (math.log(fb) - math.log(fa))
        lm = _at(math.exp(xm), which, la + t * (lb - la), digital, period, whole, M, G_new,
                 G_old, C, H, Bq, Cq, Dk, pwork, kwork)
        gm = _value(kind, lm)
        if gm == 0.0:
            break
        if (gm > 0) == (gb > 0):
            xb, gb = xm, gm
            if side == 1:
                ga *= 0.5
            side = 1
        else:
            xa, ga = xm, gm
            if side == -1:
                gb *= 0.5
            side = -1
    return lm


@njit(cache=True, inline="always")
def _record(value, gain_down, gain_up):  # pragma: no cover - compiled
    """A phase crossing where l = ``value`` (real negative): the critical gain -1/l."""
    r = abs(value.real)
    db = 20.0 * math.log10(r) if r > 0 else -math.inf
    if db > 0.0:  # k = 1/r < 1: a decrease destabilises
        gain_down = min(gain_down, db)
    else:
        gain_up = min(gain_up, -db)
    return gain_down, gain_up


@njit(cache=True, parallel=True)
def _margin_kernel(grid, k_grid, digital, period, whole, M, G_new, G_old, C, H, Bq, Cq, Dk,
                   down, up, phase):  # pragma: no cover - compiled
    n, points = M.shape[0], grid.size
    m, nk = M.shape[1], H.shape[0]
    for i in prange(n):
        Mi, Gn, Go, Ci = M[i], G_new[i], G_old[i], C[i]
        pwork = np.empty((m, m + 2), dtype=np.complex128)
        kwork = np.empty((max(nk, 1), nk + 2), dtype=np.complex128)
        values = np.empty((4, points), dtype=np.complex128)
        finite = True
        for g in range(points):
            x, inv, scale = _point(grid[g], digital, period, whole)
            kg = k_grid[g]
            lx, ly, e1, e2 = _loops((kg[0, 0], kg[0, 1], kg[1, 0], kg[1, 1]),
                                    _plant(x, inv, scale, Mi, Gn, Go, Ci, pwork))
            if g > 0 and (_abs2(e1 - values[3, g - 1]) + _abs2(e2 - values[2, g - 1])
                          < _abs2(e1 - values[2, g - 1]) + _abs2(e2 - values[3, g - 1])):
                e1, e2 = e2, e1  # follow each locus by continuity
            values[0, g], values[1, g], values[2, g], values[3, g] = lx, ly, e1, e2
            if not (math.isfinite(lx.real) and math.isfinite(lx.imag)
                    and math.isfinite(ly.real) and math.isfinite(ly.imag)
                    and math.isfinite(e1.real) and math.isfinite(e2.real)):
                finite = False
        if not finite:
            down[i], up[i], phase[i] = np.nan, np.nan, np.nan
            continue
        g_down, g_up, pm = math.inf, math.inf, math.inf
        # 0 Hz: a real, finite l there is a phase crossing (no integrator in K P).
        x0, inv0, scale0 = _point(0.0, digital, period, whole)
        at0 = _loops(_controller(x0, H, Bq, Cq, Dk, kwork),
                     _plant(x0, inv0, scale0, Mi, Gn, Go, Ci, pwork))
        for which in range(4):
            v0 = at0[which]
            if math.isfinite(v0.real) and math.isfinite(v0.imag) and v0.real < 0 \
                    and abs(v0.imag) <= 1e-9 * abs(v0.real):
                g_down, g_up = _record(v0, g_down, g_up)
        for which in range(4):
            for g in range(1, points):
                prev_f, f_end = grid[g - 1], grid[g]
                prev, end = values[which, g - 1], values[which, g]
                # The turn of l over the interval and its growth, without atan2 or log:
                # c = end conj(prev) turns by more than _TURN_RAD when its real part is
                # below cos(_TURN_RAD) |c|; |end|^2/|prev|^2 outside e^(+-2 _TURN_LOG).
                c = end * prev.conjugate()
                e2_, p2_ = _abs2(end), _abs2(prev)
                fast = (c.real < _COS_TURN * math.sqrt(_abs2(c))
                        or e2_ > _GROW2 * p2_ or p2_ > _GROW2 * e2_)
                steps = _SUBDIVIDE if fast else 1
                ratio = (f_end / prev_f) ** (1.0 / steps)
                fa, la = prev_f, prev
                for k in range(1, steps + 1):
                    fb = f_end if k == steps else fa * ratio
                    if k == steps:
                        lb = end
                    else:
                        t = k / steps
                        lb = _at(fb, which, prev + t * (end - prev), digital, period, whole,
                                 Mi, Gn, Go, Ci, H, Bq, Cq, Dk, pwork, kwork)
                    if (la.imag > 0) != (lb.imag > 0) and (la.real < 0 or lb.real < 0):
                        lc = _refine(0, fa, fb, la, lb, which, digital, period, whole, Mi,
                                     Gn, Go, Ci, H, Bq, Cq, Dk, pwork, kwork)
                        if lc.real < 0:
                            g_down, g_up = _record(lc, g_down, g_up)
                    a2, b2 = _abs2(la), _abs2(lb)
                    if a2 > 0 and b2 > 0 and (a2 > 1.0) != (b2 > 1.0):
                        lc = _refine(1, fa, fb, la, lb, which, digital, period, whole, Mi,
                                     Gn, Go, Ci, H, Bq, Cq, Dk, pwork, kwork)
                        angle = math.degrees(math.atan2(lc.imag, lc.real))
                        margin = (180.0 + angle + 180.0) % 360.0 - 180.0
                        pm = min(pm, abs(margin))
                    fa, la = fb, lb
            last = values[which, points - 1]
            if digital and last.real < 0:  # the Nyquist frequency: l is real there
                g_down, g_up = _record(last, g_down, g_up)
        down[i], up[i], phase[i] = g_down, g_up, pm


def margins_batch(design: Design, plants: Plants, domain: str = "digital") -> BatchMargins:
    """Gain and phase margins at the DAC of every sample (module docstring).

    Parameters
    ----------
    design : Design
    plants : Plants
    domain : {"continuous", "digital"}

    Returns
    -------
    BatchMargins
    """
    from scipy.linalg import hessenberg

    A, B, C = analog_plants(design, plants)
    n = A.shape[0]
    T = design.loop.plant.electronics.sample_period_s
    digital = domain == "digital"
    if digital:
        M, G_new, G_old, whole = sampled_plants(design, A, B)
        Ak, Bk, Ck, Dk = design.digital_dsp
        grid = np.geomspace(F_MIN_HZ, 0.5 / T, GRID_POINTS)
        x = np.exp(2j * np.pi * grid * T)
        x[-1] = -1.0  # the Nyquist frequency exactly: l is real there
    else:
        M, G_new, G_old, whole = A, B, np.zeros_like(B), 0
        Ak, Bk, Ck, Dk = design.continuous_dsp
        grid = np.geomspace(F_MIN_HZ, 50.0 / T, GRID_POINTS)
        x = 2j * np.pi * grid
    # K on the grid by dense solves (once), elsewhere through the Hessenberg form.
    eye = np.eye(Ak.shape[0])
    k_grid = (Ck @ np.linalg.solve(x[:, None, None] * eye - Ak, np.broadcast_to(
        Bk.astype(complex), (x.size, *Bk.shape))) + Dk) if Ak.size else \
        np.broadcast_to(Dk.astype(complex), (x.size, 2, 2))
    if Ak.size:
        H, Q = hessenberg(Ak, calc_q=True)
        Bq, Cq = Q.T @ Bk, Ck @ Q
    else:
        H, Bq, Cq = np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0))
    down, up, phase = np.empty(n), np.empty(n), np.empty(n)
    if n:
        _margin_kernel(grid, np.ascontiguousarray(k_grid, dtype=complex), digital, T, whole,
                       *(np.ascontiguousarray(a, dtype=float) for a in (M, G_new, G_old, C, H,
                                                                        Bq, Cq, Dk)),
                       down, up, phase)
    return BatchMargins(domain, down, up, phase)
