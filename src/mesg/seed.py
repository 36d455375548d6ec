"""The seed paper's numbers, in one table: value, unit and where the paper states each.

Sun, Wang, Li, He, "Decoupling Control of Micromachined Spinning-Rotor Gyroscope with
Electrostatic Suspension", Sensors 2016, 16, 1747. The reproduction's claims, the seed
markers of the figures and the report's prose read the paper's numbers from here and
nowhere else. Table 1's inputs are here too (:data:`TABLE1`), so that a sentence that
holds only of Table 1 (e.g. "Table 1 rounds H") can be stated only when the parameters
in use are Table 1's (:func:`is_table1`).

Two small helpers phrase a comparison with the seed from the numbers actually computed:
:func:`agrees` (within a relative tolerance) and :func:`relative_difference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SEED", "TABLE1", "SeedValue", "agrees", "is_table1", "relative_difference"]


@dataclass(frozen=True)
class SeedValue:
    """One number the seed states.

    Attributes
    ----------
    name : str
        Identifier in :data:`SEED`.
    value : float
    unit : str
    where : str
        Section, table, figure or equation of the seed.
    description : str
    """

    name: str
    value: float
    unit: str
    where: str
    description: str

    def __float__(self) -> float:
        return float(self.value)


def _table(*rows: tuple[str, float, str, str, str]) -> dict[str, SeedValue]:
    return {row[0]: SeedValue(*row) for row in rows}


# Table 1 of the seed: the default parameter set's inputs (mesg.params' default.toml).
TABLE1 = _table(
    ("Jz", 1.43e-12, "kg m^2", "Table 1", "rotor axial moment of inertia"),
    ("Je", 7.17e-13, "kg m^2", "Table 1", "rotor radial moment of inertia"),
    ("spin_rpm", 1.20e4, "rpm", "Table 1", "spin rate of the rotor"),
    ("C", 4.21e-11, "N m s/rad", "Table 1", "squeeze-film damping coefficient"),
    ("Kv", 1.94e-9, "N m/V", "Table 1", "torque-voltage coefficient"),
    ("Ka", 2.54, "V/V", "Table 1", "voltage amplifier gain"),
    ("Ks", 590.0, "V/rad", "Table 1", "sensitivity of the position sensor"),
    ("Kn", 3.36e-6, "N m/rad", "Table 1", "angular position (negative) stiffness"),
)

# Everything else the seed states as a number.
SEED = _table(
    ("H", 1.80e-9, "N m s", "Table 1", "angular momentum of the rotor (rounded Jz omega)"),
    ("lambda", 5.29e-8, "N m/rad", "Table 1", "orthogonal-damping elastic coefficient"),
    ("Kc", 1.16, "V/rad", "Table 1, Eq. 3", "stiffness compensation coefficient"),
    ("nutation_hz", 400.0, "Hz", "§2.4, §3.2", "resonance peak at the nutation frequency"),
    ("scale_factor_mv_per_dps", 16.05, "mV/(deg/s)", "§2.1", "scale factor"),
    ("range_dps", 196.1, "deg/s", "§2.1", "measuring range (+-)"),
    ("sample_rate_hz", 20e3, "Hz", "§3.1", "DSP sampling frequency"),
    ("stiffness_increase_pct", 30.3, "%", "§3.1, Fig. 11", "suspension-stiffness increase "
     "from proper stiffness compensation"),
    ("flatness_db", 0.0, "dB", "§3.1, Fig. 10", "proper compensation (C2) flat at 0 dB "
     "from 10 to 100 Hz"),
    ("coupling_kc_only_abstract_db", -56.2, "dB", "abstract, Fig. 4", "rate coupling at "
     "1 Hz without decoupling"),
    ("coupling_full_abstract_db", -102.0, "dB", "abstract, Fig. 4", "rate coupling at 1 Hz "
     "with inner and outer decoupling"),
    ("coupling_kc_only_conclusion_db", -90.24, "dB", "conclusion", "rate coupling at 1 Hz "
     "without decoupling"),
    ("coupling_full_conclusion_db", -146.0, "dB", "conclusion", "rate coupling at 1 Hz with "
     "inner and outer decoupling"),
    ("position_attenuation_1hz_simulated_db", 16.85, "dB", "§2.4, Fig. 6",
     "inner-loop position-coupling attenuation at 1 Hz, simulated"),
    ("position_attenuation_1hz_measured_db", 14.36, "dB", "abstract; §3.2, Fig. 12",
     "inner-loop position-coupling attenuation at 1 Hz, measured"),
    ("position_attenuation_10hz_measured_db", 8.58, "dB", "§3.2, Fig. 12",
     "inner-loop position-coupling attenuation at 10 Hz, measured"),
    ("outer_attenuation_10hz_db", 6.3, "dB", "§2.4, Fig. 8", "outer-loop attenuation of "
     "the coupling-axis output at 10 Hz"),
    ("max_excitation_mv", 10.0, "mV", "§3.2", "the decoupling test's excitation must stay "
     "below this"),
    ("lag_at_crossover_deg", 15.0, "deg", "the seed group's earlier work (DESIGN §2)",
     "at least this lag from sampling at the crossover"),
    ("misalignment_coupling_db", -80.0, "dB", "§2.3", "coupling from installation "
     "misalignment on a turntable"),
)


def agrees(value: float, seed: SeedValue | float, tolerance: float) -> bool:
    """``value`` is within ``tolerance`` (relative) of the seed's number; False for a
    value that is not finite."""
    reference = float(seed)
    if not math.isfinite(value):
        return False
    if reference == 0.0:
        return abs(value) <= tolerance
    return abs(value / reference - 1.0) <= tolerance


def relative_difference(value: float, seed: SeedValue | float) -> float:
    """value / seed - 1."""
    return value / float(seed) - 1.0


def is_table1(params) -> bool:
    """The parameter set's rotor and electronics are Table 1's (isotropic, same values to
    1e-9 relative); the controller specification and the DSP do not matter here."""
    r, e = params.rotor, params.electronics
    values = {"Jz": [r.Jz], "Je": list(r.Je), "spin_rpm": [r.spin_rpm], "C": list(r.C),
              "Kv": list(e.Kv), "Ka": list(e.Ka), "Ks": list(e.Ks), "Kn": list(e.Kn)}
    omega = r.spin_rpm * 2 * math.pi / 60
    if not (math.isclose(r.H, r.Jz * omega, rel_tol=1e-9)
            and all(math.isclose(lam, c * omega, rel_tol=1e-9)
                    for lam, c in zip(r.lam, r.C, strict=True))):
        return False  # H or lambda given explicitly, not Jz omega, C omega
    return all(math.isclose(v, TABLE1[name].value, rel_tol=1e-9)
               for name, vs in values.items() for v in vs)
