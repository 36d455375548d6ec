"""Frozen dataclasses of a parameter set.

Per-axis quantities are stored as ``(x, y)`` pairs even when isotropic, so that every
consumer handles the anisotropic rotor through one code path. H and lambda are stored
resolved (derived from the spin rate unless a file gave them).

The packed float vector (:meth:`GyroParams.plant_vector`) is the layout the compiled
frequency-response kernels read; its index constants live here so that producer and
consumers cannot drift apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

Pair = tuple[float, float]

# Layout of GyroParams.plant_vector().
JE_X, JE_Y, C_X, C_Y, LAM_X, LAM_Y, H_SPIN = 0, 1, 2, 3, 4, 5, 6
KV_X, KV_Y, KA_X, KA_Y, KS_X, KS_Y, KN_X, KN_Y = 7, 8, 9, 10, 11, 12, 13, 14


@dataclass(frozen=True)
class Rotor:
    """Spinning rotor (seed Eq. 1).

    Attributes
    ----------
    Jz : float
        Axial moment of inertia, kg m^2.
    Je : (float, float)
        Radial moments of inertia about x and y, kg m^2.
    spin_rpm : float
        Spin rate relative to the case, rev/min.
    C : (float, float)
        Squeeze-film damping about x and y, N m s/rad.
    H : float
        Spin angular momentum, N m s (Jz * omega unless given).
    lam : (float, float)
        Orthogonal-damping elastic coefficient of the x and y equations, N m/rad
        (C * omega unless given). ``lam[0]`` multiplies theta_y in the x equation,
        ``lam[1]`` multiplies -theta_x in the y equation.
    gap_m : float or None
        Electrode gap at the rotor's rim, m (None: not given; no contact check).
    radius_m : float or None
        Rotor radius, m (None: not given). A file gives both or neither.
    """

    Jz: float
    Je: Pair
    spin_rpm: float
    C: Pair
    H: float
    lam: Pair
    gap_m: float | None = None
    radius_m: float | None = None

    @property
    def spin_rad_s(self) -> float:
        """Spin rate in rad/s."""
        return self.spin_rpm * 2.0 * math.pi / 60.0

    @property
    def max_tilt_rad(self) -> float | None:
        """Largest tilt before the rim touches the electrodes, gap_m / radius_m, rad
        (the edge travels radius * tilt); None without the geometry."""
        if self.gap_m is None or self.radius_m is None:
            return None
        return self.gap_m / self.radius_m


@dataclass(frozen=True)
class Electronics:
    """Torquer, amplifier, pick-off and DSP of the rebalance loop.

    Attributes
    ----------
    Kv : (float, float)
        Torque-voltage coefficient, N m/V.
    Ka : (float, float)
        Voltage amplifier gain, V/V.
    Ks : (float, float)
        Position pick-off sensitivity, V/rad.
    Kn : (float, float)
        Negative angular stiffness of the torquer, N m/rad.
    dac_limit_v : float
        Controller (DAC) output limit, V.
    sample_rate_hz : float
        DSP sampling rate, Hz.
    compute_delay_samples : float
        Computation delay in samples, on top of the zero-order hold.
    antialias_hz : float or None
        Corner of the pick-off's anti-alias filter (second-order Butterworth between the
        pick-off and the ADC), Hz; None: no filter (the seed gives none).
    pickoff_skew_rad : float
        Non-orthogonality of the pick-off's axes, rad: the y pick-off reads
        Ks_y (cos g theta_y + sin g theta_x), the x pick-off Ks_x theta_x (0: orthogonal,
        the seed's and the designer's assumption; Kc and D never see it).
    """

    Kv: Pair
    Ka: Pair
    Ks: Pair
    Kn: Pair
    dac_limit_v: float
    sample_rate_hz: float
    compute_delay_samples: float
    antialias_hz: float | None = None
    pickoff_skew_rad: float = 0.0

    def pickoff_matrix(self) -> np.ndarray:
        """pos = S theta: the pick-off's 2x2 sensitivity with its non-orthogonality, V/rad
        (diag(Ks) when the axes are orthogonal)."""
        g = self.pickoff_skew_rad
        if g == 0.0:
            return np.diag(self.Ks)
        return np.array([[self.Ks[0], 0.0],
                         [self.Ks[1] * math.sin(g), self.Ks[1] * math.cos(g)]])

    @property
    def sample_period_s(self) -> float:
        """Sampling period, s."""
        return 1.0 / self.sample_rate_hz

    @property
    def loop_delay_s(self) -> float:
        """Delay of the sampled loop seen from continuous time: half a sample of
        zero-order hold plus the computation delay, s."""
        return (0.5 + self.compute_delay_samples) / self.sample_rate_hz


@dataclass(frozen=True)
class ControllerSpec:
    """Specification of the lag-lead controller Gc(s), or an explicit Gc.

    When ``num`` and ``den`` are given, Gc = num(s)/den(s) (highest power first) and
    the design specifications are not used. Otherwise
    :func:`mesg.blocks.controller.design_controller` builds Gc from them.
    """

    stiffness_increase_pct: float = 30.3
    stiffness_ref_hz: float = math.sqrt(10.0 * 100.0)
    lead_ratio: float = 15.0
    lag_zero_hz: float = 2.0
    lag_ratio: float = 10.0
    min_phase_margin_deg: float = 30.0
    min_gain_margin_db: float = 6.0
    inner_damping_ratio: float = 0.35
    inner_damping_corner: float = 0.6
    num: tuple[float, ...] | None = None
    den: tuple[float, ...] | None = None

    @property
    def explicit(self) -> bool:
        """True when Gc is given explicitly rather than designed."""
        return self.num is not None


@dataclass(frozen=True)
class GyroParams:
    """A complete parameter set: rotor, electronics and controller specification.

    Attributes
    ----------
    rotor, electronics, controller
        The three sections of a parameter file.
    source : str
        Where the set came from (file names, outermost last), for reports.
    """

    rotor: Rotor
    electronics: Electronics
    controller: ControllerSpec
    source: str = "default"

    @property
    def isotropic(self) -> bool:
        """True when every per-axis value is equal on x and y."""
        pairs = (self.rotor.Je, self.rotor.C, self.rotor.lam, self.electronics.Kv,
                 self.electronics.Ka, self.electronics.Ks, self.electronics.Kn)
        return all(p[0] == p[1] for p in pairs)

    def plant_vector(self) -> np.ndarray:
        """The physical parameters packed for the compiled kernels (float64, SI)."""
        r, e = self.rotor, self.electronics
        return np.array([*r.Je, *r.C, *r.lam, r.H, *e.Kv, *e.Ka, *e.Ks, *e.Kn],
                        dtype=np.float64)

    def to_mapping(self) -> dict:
        """The set as a TOML-shaped mapping (H and lambda resolved), for JSON output."""
        def v(p: Pair) -> float | list[float]:
            return p[0] if p[0] == p[1] else [p[0], p[1]]

        r, e, c = self.rotor, self.electronics, self.controller
        controller: dict = {
            "stiffness_increase_pct": c.stiffness_increase_pct,
            "stiffness_ref_hz": c.stiffness_ref_hz,
            "lead_ratio": c.lead_ratio,
            "lag_zero_hz": c.lag_zero_hz,
            "lag_ratio": c.lag_ratio,
            "min_phase_margin_deg": c.min_phase_margin_deg,
            "min_gain_margin_db": c.min_gain_margin_db,
            "inner_damping_ratio": c.inner_damping_ratio,
            "inner_damping_corner": c.inner_damping_corner,
        }
        if c.explicit:
            controller = {"num": list(c.num), "den": list(c.den),
                          "min_phase_margin_deg": c.min_phase_margin_deg,
                          "min_gain_margin_db": c.min_gain_margin_db,
                          "inner_damping_ratio": c.inner_damping_ratio,
                          "inner_damping_corner": c.inner_damping_corner}
        rotor: dict = {"Jz": r.Jz, "Je": v(r.Je), "spin_rpm": r.spin_rpm, "C": v(r.C),
                       "H": r.H, "lambda": v(r.lam)}
        if r.gap_m is not None and r.radius_m is not None:  # TOML has no null: omit
            rotor.update(gap_m=r.gap_m, radius_m=r.radius_m)
        return {
            "rotor": rotor,
            "electronics": {"Kv": v(e.Kv), "Ka": v(e.Ka), "Ks": v(e.Ks), "Kn": v(e.Kn),
                            "dac_limit_v": e.dac_limit_v, "sample_rate_hz": e.sample_rate_hz,
                            "compute_delay_samples": e.compute_delay_samples,
                            **({} if e.antialias_hz is None
                               else {"antialias_hz": e.antialias_hz}),
                            **({} if e.pickoff_skew_rad == 0.0
                               else {"pickoff_skew_rad": e.pickoff_skew_rad})},
            "controller": controller,
        }
