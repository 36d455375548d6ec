"""Gain and phase margins at the DAC of a batch of samples, in one compiled call.

The loop is broken at the torquer command (``dac``, the break point of
:mod:`mesg.margins` every torque passes through: its margins are the honest ones for
torquer and amplifier gain drift). Its return ratio is L = -K P, with K the DSP from the
ADC to the DAC command (Gc D plus the stiffness term; fixed: the design's) and P the
analog plant from the DAC to the ADC (per sample): continuous P(s) = C (sI - A)^-1 B;
digital P(z) = C (zI - Phi)^-1 (G_new + G_old z^-1) z^-w (zero-order hold, the DAC
update a fraction of a sample late, w whole samples of delay), as
:func:`mesg.tolerance.evaluate.digital_closed` builds the loop. Each of P and K is
evaluated through its eigen-decomposition, per sample for P (batched), once for K, so a
point costs a few complex divisions.

Per axis, the loop-at-a-time ratio with the other axis closed,
l_x = L_xx - L_xy L_yx / (1 + L_yy), is scanned on a log grid (:data:`GRID_POINTS`,
an interval subdivided where the phase or the magnitude turns fast, as around the
lightly damped nutation), and every crossing found is refined by regula falsi (Illinois) on
the exact function:

* a phase crossing (Im l = 0, Re l < 0; and the Nyquist frequency of the DSP loop,
  where l is real) gives the critical gain k = -1/l: an increase margin 20 log10 k when
  k > 1, a decrease margin -20 log10 k when k < 1;
* a gain crossing (|l| = 1) gives the phase margin 180 deg + arg l, wrapped to
  [-180, 180).

The sample's margins are the smallest over both axes and all crossings (inf where there
is none), the definitions of :class:`mesg.margins.BreakPointMargins` for the axes (the
whirl-mode loops that it adds for an isotropic loop are not separate here). The tests
compare them with :func:`mesg.margins.break_point_margins`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from mesg.tolerance.evaluate import Design, _integrals, analog_plants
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
DOMAINS = ("continuous", "digital")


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


def _modal(A: np.ndarray, left: np.ndarray, right: tuple[np.ndarray, ...]):
    """Eigenvalues lam and (left V, V^-1 right...) of each matrix of the batch ``A``
    (n, m, m), so that left (xI - A)^-1 right = (left V) diag(1/(x - lam)) (V^-1 right)."""
    lam, V = np.linalg.eig(A)
    Vinv = np.linalg.inv(V)
    return lam, left @ V, tuple(Vinv @ r for r in right)


@njit(cache=True, inline="always")
def _inv(z):  # pragma: no cover - compiled
    """1/z without the overflow guard of complex division (the values here are far from
    the float64 range), a quarter of its cost."""
    d = 1.0 / (z.real * z.real + z.imag * z.imag)
    return complex(z.real * d, -z.imag * d)


@njit(cache=True, inline="always")
def _abs2(z):  # pragma: no cover - compiled
    return z.real * z.real + z.imag * z.imag


@njit(cache=True)
def _loops(x, inv_x, scale, lam, cv, vb_new, vb_old, mu, ckv, vbk, dk):  # pragma: no cover
    """(l_x, l_y) at the point x (s or z): L = -K P, P scaled by ``scale`` (z^-w)."""
    p00 = p01 = p10 = p11 = 0j
    for j in range(lam.size):
        r = 1.0 / (x - lam[j])
        b0 = (vb_new[j, 0] + vb_old[j, 0] * inv_x) * scale
        b1 = (vb_new[j, 1] + vb_old[j, 1] * inv_x) * scale
        p00 += cv[0, j] * r * b0
        p01 += cv[0, j] * r * b1
        p10 += cv[1, j] * r * b0
        p11 += cv[1, j] * r * b1
    k00, k01, k10, k11 = dk[0, 0] + 0j, dk[0, 1] + 0j, dk[1, 0] + 0j, dk[1, 1] + 0j
    for q in range(mu.size):
        r = 1.0 / (x - mu[q])
        k00 += ckv[0, q] * r * vbk[q, 0]
        k01 += ckv[0, q] * r * vbk[q, 1]
        k10 += ckv[1, q] * r * vbk[q, 0]
        k11 += ckv[1, q] * r * vbk[q, 1]
    l00 = -(k00 * p00 + k01 * p10)
    l01 = -(k00 * p01 + k01 * p11)
    l10 = -(k10 * p00 + k11 * p10)
    l11 = -(k10 * p01 + k11 * p11)
    return l00 - l01 * l10 / (1.0 + l11), l11 - l10 * l01 / (1.0 + l00)


@njit(cache=True)
def _at(f, axis, digital, period, whole, lam, cv, vb_new, vb_old, mu, ckv, vbk, dk
        ):  # pragma: no cover - compiled
    w = 2.0 * math.pi * f
    if digital:
        x = complex(math.cos(w * period), math.sin(w * period))
        inv = 1.0 / x
        scale = inv ** whole
    else:
        x = complex(0.0, w)
        inv = 0j
        scale = 1.0 + 0j
    lx, ly = _loops(x, inv, scale, lam, cv, vb_new, vb_old, mu, ckv, vbk, dk)
    return lx if axis == 0 else ly


@njit(cache=True)
def _record(value, gain_down, gain_up):  # pragma: no cover - compiled
    """A phase crossing where l = ``value`` (real negative): the critical gain -1/l."""
    r = abs(value.real)
    db = 20.0 * math.log10(r) if r > 0 else -math.inf
    if db > 0.0:  # k = 1/r < 1: a decrease destabilises
        gain_down = min(gain_down, db)
    else:
        gain_up = min(gain_up, -db)
    return gain_down, gain_up


@njit(cache=True)
def _value(kind, value):  # pragma: no cover - compiled
    return value.imag if kind == 0 else math.log(abs(value))


@njit(cache=True)
def _refine(kind, fa, fb, la, lb, axis, digital, period, whole, lam, cv, vb_new, vb_old, mu,
            ckv, vbk, dk):  # pragma: no cover - compiled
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
        lm = _at(math.exp(xm), axis, digital, period, whole, lam, cv, vb_new, vb_old, mu, ckv,
                 vbk, dk)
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


@njit(cache=True, parallel=True)
def _margin_kernel(grid, x_grid, inv_grid, scale_grid, k_grid, digital, period, whole, lam, cv,
                   vb_new, vb_old, mu, ckv, vbk, dk, down, up, phase
                   ):  # pragma: no cover - compiled
    n, points = lam.shape[0], grid.size
    for i in prange(n):
        li, ci, bn, bo = lam[i], cv[i], vb_new[i], vb_old[i]
        values = np.empty((2, points), dtype=np.complex128)
        for g in range(points):
            x, inv, scale = x_grid[g], inv_grid[g], scale_grid[g]
            p00 = p01 = p10 = p11 = 0j
            for j in range(li.size):
                r = scale * _inv(x - li[j])
                b0 = bn[j, 0] + bo[j, 0] * inv
                b1 = bn[j, 1] + bo[j, 1] * inv
                p00 += ci[0, j] * r * b0
                p01 += ci[0, j] * r * b1
                p10 += ci[1, j] * r * b0
                p11 += ci[1, j] * r * b1
            k = k_grid[g]
            l00 = -(k[0, 0] * p00 + k[0, 1] * p10)
            l01 = -(k[0, 0] * p01 + k[0, 1] * p11)
            l10 = -(k[1, 0] * p00 + k[1, 1] * p10)
            l11 = -(k[1, 0] * p01 + k[1, 1] * p11)
            values[0, g] = l00 - l01 * l10 * _inv(1.0 + l11)
            values[1, g] = l11 - l10 * l01 * _inv(1.0 + l00)
        g_down, g_up, pm = math.inf, math.inf, math.inf
        for axis in range(2):
            for g in range(1, points):
                prev_f, f_end = grid[g - 1], grid[g]
                prev, end = values[axis, g - 1], values[axis, g]
                # The turn of l over the interval and its growth, without atan2 or log:
                # c = end conj(prev) turns by more than _TURN_RAD when its real part is
                # below cos(_TURN_RAD) |c|; |end|^2/|prev|^2 outside e^(+-2 _TURN_LOG).
                c = end * prev.conjugate()
                e2, p2 = _abs2(end), _abs2(prev)
                fast = (c.real < _COS_TURN * math.sqrt(_abs2(c))
                        or e2 > _GROW2 * p2 or p2 > _GROW2 * e2)
                steps = _SUBDIVIDE if fast else 1
                ratio = (f_end / prev_f) ** (1.0 / steps)
                fa, la = prev_f, prev
                for k in range(1, steps + 1):
                    fb = f_end if k == steps else fa * ratio
                    lb = end if k == steps else _at(fb, axis, digital, period, whole, li, ci,
                                                    bn, bo, mu, ckv, vbk, dk)
                    if (la.imag > 0) != (lb.imag > 0) and (la.real < 0 or lb.real < 0):
                        lc = _refine(0, fa, fb, la, lb, axis, digital, period, whole, li, ci,
                                     bn, bo, mu, ckv, vbk, dk)
                        if lc.real < 0:
                            g_down, g_up = _record(lc, g_down, g_up)
                    a2, b2 = _abs2(la), _abs2(lb)
                    if a2 > 0 and b2 > 0 and (a2 > 1.0) != (b2 > 1.0):
                        lc = _refine(1, fa, fb, la, lb, axis, digital, period, whole, li, ci,
                                     bn, bo, mu, ckv, vbk, dk)
                        angle = math.degrees(math.atan2(lc.imag, lc.real))
                        margin = (180.0 + angle + 180.0) % 360.0 - 180.0
                        pm = min(pm, abs(margin))
                    fa, la = fb, lb
            last = values[axis, points - 1]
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
    A, B, C = analog_plants(design, plants)
    n = A.shape[0]
    e = design.loop.plant.electronics
    T = e.sample_period_s
    digital = domain == "digital"
    if digital:
        whole = int(math.floor(e.compute_delay_samples))
        tau = (e.compute_delay_samples % 1.0) * T
        Phi_late, G_late = _integrals(A, B, T - tau)
        if tau > 0:
            Phi_early, G_early = _integrals(A, B, tau)
            Phi, G_old = Phi_late @ Phi_early, Phi_late @ G_early
        else:
            Phi, G_old = Phi_late, np.zeros_like(G_late)
        lam, cv, (vb_new, vb_old) = _modal(Phi, C, (G_late, G_old))
        Ak, Bk, Ck, Dk = design.digital_dsp
        grid = np.geomspace(F_MIN_HZ, 0.5 / T, GRID_POINTS)
    else:
        whole = 0
        lam, cv, (vb_new,) = _modal(A, C, (B,))
        vb_old = np.zeros_like(vb_new)
        Ak, Bk, Ck, Dk = design.continuous_dsp
        grid = np.geomspace(F_MIN_HZ, 50.0 / T, GRID_POINTS)
    mu, ckv, (vbk,) = _modal(Ak[None], Ck[None], (Bk[None],))
    mu, ckv, vbk = (np.ascontiguousarray(a[0], dtype=complex) for a in (mu, ckv, vbk))
    w = 2.0 * np.pi * grid
    if digital:
        x_grid = np.exp(1j * w * T)
        inv_grid = 1.0 / x_grid
        scale_grid = inv_grid ** whole
        x_grid[-1] = -1.0 + 0j  # the Nyquist frequency exactly: l real there
        inv_grid[-1] = -1.0 + 0j
        scale_grid[-1] = (-1.0) ** whole + 0j
    else:
        x_grid = 1j * w
        inv_grid = np.zeros_like(x_grid)
        scale_grid = np.ones_like(x_grid)
    # K on the grid once: Ck V diag(1/(x - mu)) V^-1 Bk + Dk.
    k_grid = np.einsum("aq,gq,qb->gab", ckv, 1.0 / (x_grid[:, None] - mu[None, :]), vbk) + Dk
    down, up, phase = np.empty(n), np.empty(n), np.empty(n)
    if n:
        _margin_kernel(grid, x_grid, inv_grid, scale_grid, np.ascontiguousarray(k_grid),
                       digital, T, whole, np.ascontiguousarray(lam, dtype=complex),
                       np.ascontiguousarray(cv, dtype=complex),
                       np.ascontiguousarray(vb_new, dtype=complex),
                       np.ascontiguousarray(vb_old, dtype=complex), mu, ckv, vbk,
                       np.ascontiguousarray(Dk, dtype=float), down, up, phase)
    return BatchMargins(domain, down, up, phase)
