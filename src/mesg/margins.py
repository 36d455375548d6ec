"""Margins of the loop broken at every point that matters, continuous and in the DSP.

A margin says how much a gain or phase may change *at one point* before the loop goes
unstable, so it depends on where the loop is broken. Three break points
(:data:`BREAK_POINTS`):

* ``dac`` — the torquer command, where the controller path Gc D and the stiffness term
  k Kc m meet: the single wire every torque passes through, so its margins are the
  honest ones for torquer-gain (Kv, Ka) and amplifier drift;
* ``controller`` — Gc's output, before D (the stiffness path stays closed): what a
  controller designer usually quotes;
* ``pickoff`` — the position pick-off (the ADC reading): pick-off gain drift.

At each point the 2x2 return ratio L (closed loop (I + L)^-1) gives loop-at-a-time
margins per axis with the other loop closed, l_x = L_xx - L_xy L_yx / (1 + L_yy)
(:func:`mesg.lti.loop_at_a_time`), the balanced MIMO disk margin, and, when the loop
is isotropic, the margins of the two whirl modes: L = [[p, -q], [q, p]] acts on the
forward whirl (x, y) = (1, -i) as p + i q and on the backward whirl as p - i q.

Continuous margins come from the state-space interconnection broken at the named
signal (:func:`mesg.loop.statespace.broken_statespace`); digital ones from the exact
sampled-data loop (:mod:`mesg.digital.model`: the analog plant sampled with the hold
and the fractional computation delay, the DSP's difference equations), evaluated on
the unit circle up to the Nyquist frequency. The DSP's margins are those of the loop
that runs; the continuous ones say what the design intends.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mesg.blas import one_blas_thread
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop
from mesg.lti import (
    DiskMargin,
    SisoMargins,
    disk_margin,
    loop_at_a_time,
    siso_margins,
    solve_each,
)

if TYPE_CHECKING:
    from mesg.digital.model import DigitalOptions

BREAK_POINTS = ("dac", "controller", "pickoff")
CONTINUOUS, DIGITAL = "continuous", "digital"
_F_MIN_HZ = 1e-2


@dataclass(frozen=True)
class BreakPointMargins:
    """Margins of the loop broken at one point, in one domain.

    Attributes
    ----------
    point : str
        One of :data:`BREAK_POINTS`.
    domain : str
        ``"continuous"`` or ``"digital"``.
    axes : (SisoMargins, SisoMargins)
        Loop-at-a-time margins of x and y with the other axis closed.
    whirl : (SisoMargins, SisoMargins) or None
        Forward and backward whirl-mode margins (isotropic loops only).
    disk : DiskMargin
        Balanced MIMO disk margin.
    """

    point: str
    domain: str
    axes: tuple[SisoMargins, SisoMargins]
    whirl: tuple[SisoMargins, SisoMargins] | None
    disk: DiskMargin

    def _loops(self) -> tuple[tuple[str, SisoMargins], ...]:
        named = (("x", self.axes[0]), ("y", self.axes[1]))
        if self.whirl is not None:
            named += (("forward whirl", self.whirl[0]), ("backward whirl", self.whirl[1]))
        return named

    @property
    def gain_margin_down_db(self) -> float:
        """The smallest gain decrease that destabilises any of the loops, dB (positive;
        inf when none does)."""
        return min(gain_margins(m)[0] for _, m in self._loops())

    @property
    def gain_margin_up_db(self) -> float:
        """The smallest gain increase that destabilises any of the loops, dB (inf when
        none does)."""
        return min(gain_margins(m)[1] for _, m in self._loops())

    @property
    def phase_margin_deg(self) -> float:
        """The smallest |phase margin| over the loops' gain crossings, deg (inf when no
        loop crosses 0 dB)."""
        return min((abs(c.margin) for _, m in self._loops() for c in m.gain_crossings),
                   default=math.inf)

    def _candidates(self, gain_db: float, phase_deg: float):
        """(ratio to spec, kind, loop, quantity, value) of every margin of every loop."""
        out = []
        for name, m in self._loops():
            for kind, sign in (("gain decrease", -1.0), ("gain increase", 1.0)):
                side = [c for c in m.phase_crossings if sign * c.margin >= 0]
                if not side:
                    out.append((math.inf, kind, name, kind, math.inf))
                    continue
                c = min(side, key=lambda c: abs(c.margin))
                out.append((_ratio(abs(c.margin), gain_db), kind, name,
                            f"{kind} at {c.frequency_hz:.4g} Hz", abs(c.margin)))
            for c in m.gain_crossings:
                out.append((_ratio(abs(c.margin), phase_deg), "phase", name,
                            f"phase at {c.frequency_hz:.4g} Hz", abs(c.margin)))
        return out

    def worst(self, gain_db: float = 6.0, phase_deg: float = 30.0) -> tuple[str, str, float]:
        """(loop, quantity, value) of the smallest margin relative to the specification
        ``gain_db`` (both ways) / ``phase_deg``: e.g. ("x", "gain decrease at 420 Hz",
        1.16)."""
        _, _, name, what, value = min(self._candidates(gain_db, phase_deg),
                                      key=lambda c: c[0])
        return name, what, value

    def misses(self, gain_db: float, phase_deg: float) -> tuple[tuple[str, str, float], ...]:
        """Every specification missed: for each of gain decrease, gain increase and phase,
        the (loop, quantity, value) furthest below its specification, if it is below."""
        out = []
        for kind in ("gain decrease", "gain increase", "phase"):
            ratio, _, name, what, value = min(
                (c for c in self._candidates(gain_db, phase_deg) if c[1] == kind),
                key=lambda c: c[0], default=(math.inf, kind, "", "", math.inf))
            if ratio < 1.0:
                out.append((name, what, value))
        return tuple(out)

    def shortfall(self, gain_db: float, phase_deg: float) -> float:
        """min(GM down / gain_db, GM up / gain_db, PM / phase_deg): below 1 misses the
        specification."""
        return min(_ratio(self.gain_margin_down_db, gain_db),
                   _ratio(self.gain_margin_up_db, gain_db),
                   _ratio(self.phase_margin_deg, phase_deg))


def _ratio(margin: float, spec: float) -> float:
    """margin / spec, inf for a spec of 0 (nothing required)."""
    return margin / spec if spec > 0 else math.inf


def gain_margins(margins: SisoMargins) -> tuple[float, float]:
    """(decrease, increase) in dB, each >= 0: the nearest critical gains below and above
    1 from the phase crossings (inf when there is none on that side)."""
    return -margins.downward_gain_margin_db, margins.upward_gain_margin_db


def continuous_return_ratio(loop: Loop, point: str) -> Callable[[np.ndarray], np.ndarray]:
    """L(s) of the continuous loop broken at ``point``: a callable of complex s giving
    shape (n, 2, 2)."""
    from mesg.loop.statespace import broken_statespace

    broken = broken_statespace(loop, point)
    cols = [0, 1]

    def ratio(s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(s)
        try:
            return -broken.frequency_response(s)[:, :, cols]
        except np.linalg.LinAlgError:  # a pole on the axis (D's integrator at s = 0)
            return np.stack([-broken.frequency_response(p)[0][:, cols]
                             if p != 0 else np.full((2, 2), np.inf + 0j) for p in s])

    return ratio


def digital_broken_loop(loop: Loop, point: str, options: DigitalOptions | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The DSP loop broken at ``point`` as x[k+1] = A x + B w, y = C x + D w, where w is
    the signal fed to the point's consumers and y the one its producer makes: the loop
    closes with w = y, and its return ratio is L = -(w -> y).

    ``point`` is a key of :data:`BREAK_POINTS` or a signal pair inside the DSP
    (``err``, ``ud``, ``stiff``...); the converters (``dac``, ``pickoff``) are broken at
    the Lur'e form's DAC and ADC.
    """
    from mesg.digital.model import W_NAMES, DigitalOptions, digital_broken_system, digital_loop
    from mesg.loop.description import describe, pair
    from mesg.loop.statespace import break_signal

    options = DigitalOptions() if options is None else options
    signal = break_signal(point)
    converters = describe(loop).partition()
    if pair(signal) not in (converters.dac, converters.adc):  # inside the DSP
        broken = digital_broken_system(loop, signal, options)
        n_w = len(W_NAMES)  # <signal> in after the loop's inputs, <signal>_loop out last
        return broken.A, broken.B[:, n_w:], broken.C[-2:], broken.D[-2:, n_w:]
    lure = digital_loop(loop, options)
    zero = np.zeros((2, 2))
    if pair(signal) == converters.dac:  # v in (what the DAC holds), c out; the ADC closed
        return lure.A + lure.Bq @ lure.Cq, lure.Bs, lure.Cs + lure.Fs @ lure.Cq, zero
    # m in (the ADC reading), Cq x out (the pick-off); the DAC closed
    return lure.A + lure.Bs @ lure.Cs, lure.Bq + lure.Bs @ lure.Fs, lure.Cq, zero


def digital_return_ratio(loop: Loop, point: str, options: DigitalOptions | None = None
                         ) -> Callable[[np.ndarray], np.ndarray]:
    """L on the unit circle of the DSP loop broken at ``point``: a callable of
    frequency (Hz, below Nyquist) giving shape (n, 2, 2)."""
    A, B, C, D = digital_broken_loop(loop, point, options)
    period = loop.plant.electronics.sample_period_s
    eye = np.eye(A.shape[0])

    def ratio(f_hz: np.ndarray) -> np.ndarray:
        z = np.exp(2j * np.pi * np.atleast_1d(f_hz) * period)
        out = np.empty((z.size, 2, 2), dtype=complex)
        for start in range(0, z.size, 512):
            part = slice(start, start + 512)
            x = solve_each(z[part, None, None] * eye - A, B, np.inf)
            out[part] = -(np.einsum("on,fni->foi", C, x) + D)
        return out

    return ratio


def _isotropic(L: np.ndarray) -> bool:
    scale = np.max(np.abs(L), axis=(1, 2)) + 1e-300
    return bool(np.all(np.abs(L[:, 0, 0] - L[:, 1, 1]) <= 1e-8 * scale)
                and np.all(np.abs(L[:, 0, 1] + L[:, 1, 0]) <= 1e-8 * scale))


def _margins(ratio_of_s: Callable[[np.ndarray], np.ndarray], band: tuple[float, float],
             points: int, point: str, domain: str, period_s: float | None
             ) -> BreakPointMargins:
    f = np.geomspace(*band, points)
    L = ratio_of_s(2j * np.pi * f)
    finite = np.all(np.isfinite(L), axis=(1, 2))

    def siso(pick: Callable[[np.ndarray], np.ndarray]) -> SisoMargins:
        return siso_margins(lambda s: pick(ratio_of_s(s)), *band, points, period_s=period_s)

    axes = tuple(siso(lambda L, i=i: loop_at_a_time(L, i)) for i in (0, 1))
    whirl = None
    if _isotropic(L[finite]):
        whirl = (siso(lambda L: L[:, 0, 0] + 1j * L[:, 1, 0]),
                 siso(lambda L: L[:, 0, 0] - 1j * L[:, 1, 0]))
    return BreakPointMargins(point, domain, axes, whirl, disk_margin(f[finite], L[finite]))


@one_blas_thread
def break_point_margins(loop: Loop, point: str, domain: str = DIGITAL,
                        options: DigitalOptions | None = None, points: int = 4000
                        ) -> BreakPointMargins:
    """Margins of ``loop`` broken at ``point`` in ``domain``.

    Parameters
    ----------
    loop : Loop
    point : str
        One of :data:`BREAK_POINTS`.
    domain : {"continuous", "digital"}
    options : mesg.digital.DigitalOptions, optional
        The DSP implementation (digital only).
    points : int
        Log-spaced grid bracketing the crossings, each refined on the exact response.

    Returns
    -------
    BreakPointMargins
    """
    fs = loop.plant.electronics.sample_rate_hz
    if domain == CONTINUOUS:
        return _margins(continuous_return_ratio(loop, point), (_F_MIN_HZ, 50.0 * fs), points,
                        point, domain, None)
    if domain != DIGITAL:
        raise ConfigurationError(f"domain = {domain!r}: expected continuous or digital")
    ratio_f = digital_return_ratio(loop, point, options)
    band = (_F_MIN_HZ, fs / 2.0)
    return _margins(lambda s: ratio_f(np.abs(s) / (2 * np.pi)), band, points, point, domain,
                    1.0 / fs)


@one_blas_thread
def all_margins(loop: Loop, options: DigitalOptions | None = None,
                domains: tuple[str, ...] = (DIGITAL, CONTINUOUS),
                points: int = 4000, gain_db: float = 6.0, phase_deg: float = 30.0
                ) -> tuple[BreakPointMargins, ...]:
    """Margins at every break point in every domain, worst first (by the smallest ratio
    of a margin to the specification ``gain_db`` both ways / ``phase_deg``)."""
    results = [break_point_margins(loop, point, domain, options, points)
               for domain in domains for point in BREAK_POINTS]
    return tuple(sorted(results, key=lambda m: m.shortfall(gain_db, phase_deg)))
