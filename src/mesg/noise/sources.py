"""The noise and disturbance model: physical parameters read from a TOML file.

The file (``mesg noise --noise-model FILE``; the embedded ``default.toml`` documents every key
and its default) has two sections, ``[noise]`` (random sources) and ``[disturbances]``
(tones). Any key left out takes its default; an unknown key, a wrong type or a value out
of range is refused with one line naming the file, section and key.

Each random source acts at one point of the loop (:mod:`mesg.noise.inputs`) and has a
power-law spectrum (:mod:`mesg.noise.generate`), one-sided, per axis, independent
between the axes unless said otherwise:

====================  =========  =====================================================
source                point      one-sided PSD
====================  =========  =====================================================
``pickoff``           ADC input  e^2 (1 + f_c/f), V^2/Hz: white, flicker below f_c
``adc_quantisation``  ADC input  step^2/12 spread over 0..fs/2 (the additive model;
                                 the runs quantise for real)
``dac``               DAC        e_dac^2, V^2/Hz
``dac_quantisation``  DAC        step^2/12 over 0..fs/2 (the runs quantise for real)
``amplifier``         vc         e_a^2, V^2/Hz at the electrodes (torque -Kv e_a)
``brownian``          torque     4 k T C per axis, (N m)^2/Hz
``bias``              torque     T_f^2 / f, flicker: bias instability
``rrw``               torque     T_rw^2 / f^2, random walk: rate random walk
``spin``              torque     H^2 j^2 (Omega_y^2, Omega_x^2): one jitter, both axes
====================  =========  =====================================================

The spin-rate jitter's torque is the first-order change of the gyroscopic term of seed
Eq. 1 (N(s) Omega with H -> H (1 + eps)): delta T = H eps (-Omega_y, Omega_x) at the
applied case rate; the jitter's effect through lambda = C omega (eps lambda theta) is
smaller by lambda / (loop stiffness), about 4e-4 on Table 1, and left out.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

from mesg.errors import ConfigurationError, ParameterFileError

#: Boltzmann's constant, J/K (exact, SI 2019).
BOLTZMANN = 1.380649e-23


@dataclass(frozen=True)
class NoiseModel:
    """The random sources (see the module docstring and ``default.toml``).

    Attributes
    ----------
    pickoff_v_per_rthz : float
        White pick-off noise at the ADC input, V/sqrt(Hz).
    pickoff_corner_hz : float
        Its 1/f corner, Hz (0: white only).
    adc_bits : int
        ADC resolution, 0 = ideal.
    adc_range_v : float
        ADC full scale, +-V.
    dac_bits : int
        DAC resolution over +-dac_limit_v, 0 = ideal.
    dac_v_per_rthz : float
        DAC output noise, V/sqrt(Hz).
    amplifier_v_per_rthz : float
        Torquer voltage noise at the electrodes, V/sqrt(Hz).
    temperature_k : float
        Gas-film temperature for the Brownian torque 4 k T C, K (0: off).
    spin_jitter_per_rthz : float
        Fractional spin-rate noise, 1/sqrt(Hz).
    bias_flicker_nm_per_rthz : float
        Flicker torque density at 1 Hz, N m/sqrt(Hz).
    rrw_nm_per_rthz : float
        Random-walk torque density at 1 Hz, N m/sqrt(Hz).
    applied_rate_dps : (float, float)
        Constant case rate during a run, deg/s about x and y.
    """

    pickoff_v_per_rthz: float = 2.0e-7
    pickoff_corner_hz: float = 1.0
    adc_bits: int = 24
    adc_range_v: float = 10.0
    dac_bits: int = 20
    dac_v_per_rthz: float = 1.0e-7
    amplifier_v_per_rthz: float = 1.0e-6
    temperature_k: float = 300.0
    spin_jitter_per_rthz: float = 1.0e-5
    bias_flicker_nm_per_rthz: float = 1.0e-15
    rrw_nm_per_rthz: float = 2.0e-16
    applied_rate_dps: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _validate(self)

    def brownian_nm2_per_hz(self, damping: tuple[float, float]) -> tuple[float, float]:
        """The one-sided Brownian torque PSD 4 k T C of each axis, (N m)^2/Hz."""
        return tuple(4.0 * BOLTZMANN * self.temperature_k * c for c in damping)

    def only(self, source: str) -> NoiseModel:
        """This model with every source but ``source`` (a name of :data:`SOURCES`)
        switched off (the operating point kept)."""
        if source not in SOURCES:
            raise ConfigurationError(f"noise source {source!r}: expected one of "
                                     f"{', '.join(SOURCES)}")
        keep = set(SOURCE_KEYS[source])
        off = {f.name: (0 if f.name in _INTEGER_KEYS else 0.0) for f in fields(self)
               if f.name not in keep and f.name not in _SETTINGS}
        from dataclasses import replace

        return replace(self, **off)


@dataclass(frozen=True)
class Disturbances:
    """The deterministic tones (see ``default.toml``).

    Attributes
    ----------
    imbalance_1x_nm, imbalance_2x_nm : float
        Rotating torque amplitudes at once and twice the spin frequency, N m.
    ripple_nm : float
        Case-fixed torque on x at ``ripple_harmonic`` x spin, N m.
    ripple_harmonic : int
    vibration_dps : float
        Angular vibration of the case about x, amplitude deg/s ...
    vibration_hz : float
        ... at this frequency, Hz.
    """

    imbalance_1x_nm: float = 1.0e-13
    imbalance_2x_nm: float = 1.0e-14
    ripple_nm: float = 1.0e-14
    ripple_harmonic: int = 6
    vibration_dps: float = 1.0
    vibration_hz: float = 100.0

    def __post_init__(self) -> None:
        _validate(self)


#: The random sources, in report order, and the keys of :class:`NoiseModel` each uses.
SOURCE_KEYS: dict[str, tuple[str, ...]] = {
    "pickoff": ("pickoff_v_per_rthz", "pickoff_corner_hz"),
    "adc_quantisation": ("adc_bits",),
    "dac": ("dac_v_per_rthz",),
    "dac_quantisation": ("dac_bits",),
    "amplifier": ("amplifier_v_per_rthz",),
    "brownian": ("temperature_k",),
    "bias": ("bias_flicker_nm_per_rthz",),
    "rrw": ("rrw_nm_per_rthz",),
    "spin": ("spin_jitter_per_rthz",),
}
SOURCES = tuple(SOURCE_KEYS)
_INTEGER_KEYS = {"adc_bits", "dac_bits", "ripple_harmonic"}
#: Keys that set where a source acts, not its size: kept by :meth:`NoiseModel.only`.
_SETTINGS = {"adc_range_v", "pickoff_corner_hz", "applied_rate_dps"}
_UNITS = {"pickoff_v_per_rthz": "V/sqrt(Hz)", "pickoff_corner_hz": "Hz", "adc_bits": "bits",
          "adc_range_v": "V", "dac_bits": "bits", "dac_v_per_rthz": "V/sqrt(Hz)",
          "amplifier_v_per_rthz": "V/sqrt(Hz)", "temperature_k": "K",
          "spin_jitter_per_rthz": "1/sqrt(Hz)", "bias_flicker_nm_per_rthz": "N m/sqrt(Hz)",
          "rrw_nm_per_rthz": "N m/sqrt(Hz)", "applied_rate_dps": "deg/s",
          "imbalance_1x_nm": "N m", "imbalance_2x_nm": "N m", "ripple_nm": "N m",
          "ripple_harmonic": "x spin", "vibration_dps": "deg/s", "vibration_hz": "Hz"}
#: Largest density accepted for a voltage noise, V/sqrt(Hz): beyond it the "noise" would
#: be the signal (1 mV/sqrt(Hz) over a 10 kHz band is 0.1 V rms).
MAX_VOLTAGE_DENSITY = 1e-3
MAX_RATE_DPS = 1000.0


@dataclass(frozen=True)
class NoiseSpec:
    """A noise file read: the random sources and the tones."""

    noise: NoiseModel
    disturbances: Disturbances
    source: str = "the default noise model"


def default_text() -> str:
    """The embedded ``default.toml``, with its comments."""
    return resources.files("mesg.noise").joinpath("default.toml").read_text(encoding="utf-8")


def load_noise(path: str | Path | None = None) -> NoiseSpec:
    """Read and validate a noise file (None: the embedded defaults).

    Raises
    ------
    ParameterFileError
        Missing, unreadable or not TOML.
    ConfigurationError
        An unknown section or key, a wrong type, a value out of range: naming the file,
        the section and the key.
    """
    if path is None:
        return noise_from_mapping({}, source="the default noise model")
    from mesg.files import read_input_text

    text = read_input_text(path, noun="noise file", max_bytes=1 << 20,
                           error=ParameterFileError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterFileError(f"{path}: not valid TOML ({exc})") from None
    return noise_from_mapping(data, source=str(path))


def noise_from_mapping(data: dict, *, source: str = "noise file") -> NoiseSpec:
    """A :class:`NoiseSpec` from a TOML-shaped mapping; missing keys take the defaults.

    Raises
    ------
    ConfigurationError
        Naming ``source``, the section and key, the bad value and what is allowed.
    """
    sections = {"noise": NoiseModel, "disturbances": Disturbances}
    for name, body in data.items():
        if name not in sections:
            raise ConfigurationError(f"{source}: [{name}]: unknown section; expected "
                                     f"[noise] or [disturbances]")
        if not isinstance(body, dict):
            raise ConfigurationError(f"{source}: [{name}] must be a table")
    built = {}
    for name, kind in sections.items():
        body = data.get(name, {})
        allowed = [f.name for f in fields(kind)]
        values = {}
        for key, value in body.items():
            if key not in allowed:
                raise ConfigurationError(f"{source}: [{name}] {key}: unknown key; expected "
                                         f"one of {', '.join(allowed)}")
            values[key] = _checked(value, f"{source}: [{name}] {key}", key)
        built[name] = kind(**values)
    return NoiseSpec(built["noise"], built["disturbances"], source)


def _validate(model) -> None:
    """Every field of a NoiseModel or Disturbances checked as a file's value would be
    (the API refuses what the file refuses), stored in its canonical type."""
    for f in fields(model):
        value = getattr(model, f.name)
        if f.name == "applied_rate_dps" and isinstance(value, tuple):
            value = list(value)
        object.__setattr__(model, f.name,
                           _checked(value, f"{type(model).__name__}.{f.name}", f.name))


def _checked(value, where: str, key: str):
    unit = _UNITS[key]
    if key == "applied_rate_dps":
        if not (isinstance(value, list) and len(value) == 2):
            raise ConfigurationError(f"{where} = {value!r}: expected two rates [x, y], "
                                     f"{unit}")
        pair = tuple(_finite(v, where, unit) for v in value)
        if max(abs(v) for v in pair) > MAX_RATE_DPS:
            raise ConfigurationError(f"{where} = {value!r}: expected |rate| <= "
                                     f"{MAX_RATE_DPS:g} {unit}")
        return pair
    if key in _INTEGER_KEYS:
        low, high = (1, 1000) if key == "ripple_harmonic" else (0, 32)
        if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
            extra = " (0 = ideal)" if low == 0 else ""
            raise ConfigurationError(f"{where} = {value!r}: expected a whole number from "
                                     f"{low} to {high}{extra}")
        if key != "ripple_harmonic" and value == 1:
            raise ConfigurationError(f"{where} = 1: a 1-bit converter is no quantiser of "
                                     "this loop; expected 0 (ideal) or 2 to 32")
        return int(value)
    number = _finite(value, where, unit)
    if key in ("adc_range_v", "vibration_hz"):
        if not number > 0:
            raise ConfigurationError(f"{where} = {value!r}: expected a value > 0 {unit}")
    elif number < 0:
        raise ConfigurationError(f"{where} = {value!r}: expected a value >= 0 {unit} "
                                 "(0 switches it off)")
    if unit == "V/sqrt(Hz)" and number > MAX_VOLTAGE_DENSITY:
        raise ConfigurationError(f"{where} = {value!r}: expected at most "
                                 f"{MAX_VOLTAGE_DENSITY:g} {unit}")
    return number


def _finite(value, where: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(float(value)):
        raise ConfigurationError(f"{where} = {value!r}: expected a finite number, {unit}")
    return float(value)
