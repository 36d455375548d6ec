"""Quantities that follow from a parameter set (seed Table 1 and §2.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mesg.params.model import GyroParams, Pair

RAD_PER_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Derived:
    """Derived quantities of a parameter set, per axis where they can differ.

    Attributes
    ----------
    H : float
        Spin angular momentum, N m s.
    lam : (float, float)
        Orthogonal-damping elastic coefficients, N m/rad.
    Kc : (float, float)
        Proper stiffness-compensation coefficient Kn/(Ks Kv Ka), dimensionless (V/V:
        DSP units per pick-off volt; seed Table 1 writes V/rad) (seed Eq. 3).
    nutation_hz : float
        Undamped nutation frequency H / sqrt(Je_x Je_y) / 2 pi, Hz.
    negative_stiffness_hz : (float, float)
        sqrt(Kn/Je) / 2 pi: where the torquer's negative spring alone puts an unstable
        pole, Hz.
    precession_corner_hz : (float, float)
        C / (2 pi Jz): below it the paper formulation's lambda/s term dominates, Hz.
    scale_factor_v_per_rad_s : (float, float)
        H / Kv: steady drive voltage per unit case rate, V/(rad/s).
    scale_factor_mv_per_dps : (float, float)
        The same in mV/(deg/s).
    range_dps : (float, float)
        Case rate that drives the controller output to the DAC limit:
        Ka dac_limit / (H / Kv), deg/s.
    max_tilt_rad : float or None
        Largest tilt before the rotor's rim touches the electrodes, gap_m / radius_m,
        rad (contact when radius * tilt >= gap); None without ``[rotor] gap_m`` and
        ``radius_m``.
    """

    H: float
    lam: Pair
    Kc: Pair
    nutation_hz: float
    negative_stiffness_hz: Pair
    precession_corner_hz: Pair
    scale_factor_v_per_rad_s: Pair
    scale_factor_mv_per_dps: Pair
    range_dps: Pair
    max_tilt_rad: float | None = None


def derived(params: GyroParams) -> Derived:
    """Compute the derived quantities of ``params``.

    Parameters
    ----------
    params : GyroParams

    Returns
    -------
    Derived
    """
    r, e = params.rotor, params.electronics
    two_pi = 2.0 * math.pi
    kc = tuple(kn / (ks * kv * ka) for kn, ks, kv, ka in zip(e.Kn, e.Ks, e.Kv, e.Ka, strict=True))
    scale = tuple(r.H / kv for kv in e.Kv)
    return Derived(
        H=r.H,
        lam=r.lam,
        Kc=kc,
        nutation_hz=r.H / math.sqrt(r.Je[0] * r.Je[1]) / two_pi,
        negative_stiffness_hz=tuple(math.sqrt(kn / je) / two_pi
                                    for kn, je in zip(e.Kn, r.Je, strict=True)),
        precession_corner_hz=tuple(c / (two_pi * r.Jz) for c in r.C),
        scale_factor_v_per_rad_s=scale,
        scale_factor_mv_per_dps=tuple(1e3 * s * RAD_PER_DEG for s in scale),
        range_dps=tuple(ka * e.dac_limit_v / s / RAD_PER_DEG
                        for ka, s in zip(e.Ka, scale, strict=True)),
        max_tilt_rad=r.max_tilt_rad,
    )
