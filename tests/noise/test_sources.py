"""The noise model's file: the embedded default.toml against the dataclass defaults key by
key, a file's keys overriding them, every refusal naming the file, section and key,
NoiseModel.only, and the figures default.toml's comments quote."""

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import mesg
from mesg.errors import ConfigurationError, ParameterFileError
from mesg.loop import Loop, LoopOptions
from mesg.noise.propagate import RAD_S_TO_DPH, propagate, quantiser_steps, resolve_sources
from mesg.noise.sources import (
    BOLTZMANN,
    SOURCE_KEYS,
    SOURCES,
    Disturbances,
    NoiseModel,
    NoiseSpec,
    default_text,
    load_noise,
    noise_from_mapping,
)

SETTINGS = {"adc_range_v", "pickoff_corner_hz", "applied_rate_dps"}
SECTIONS = {"noise": NoiseModel, "disturbances": Disturbances}


def _as_toml(value):
    return list(value) if isinstance(value, tuple) else value


def test_default_toml_equals_dataclass_defaults_key_by_key():
    parsed = tomllib.loads(default_text())
    assert set(parsed) == set(SECTIONS)
    for section, kind in SECTIONS.items():
        defaults = {f.name: f.default for f in dataclasses.fields(kind)}
        assert set(parsed[section]) == set(defaults), section
        for key, default in defaults.items():
            value = parsed[section][key]
            assert value == _as_toml(default), (section, key, value, default)
            assert type(value) is type(_as_toml(default)), (section, key)


def test_load_noise_defaults_and_the_file_itself(tmp_path):
    spec = load_noise()
    assert isinstance(spec, NoiseSpec)
    assert spec.noise == NoiseModel() and spec.disturbances == Disturbances()
    path = tmp_path / "copy.toml"
    path.write_text(default_text(), encoding="utf-8")
    copy = load_noise(path)
    assert copy.noise == NoiseModel() and copy.disturbances == Disturbances()
    assert copy.source == str(path)
    assert isinstance(copy.noise.applied_rate_dps, tuple)
    assert isinstance(copy.noise.adc_bits, int) and isinstance(copy.noise.temperature_k, float)


def test_a_file_overrides_only_its_keys(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[noise]\nadc_bits = 16\ntemperature_k = 77\n"
                    "applied_rate_dps = [10, -2.5]\n[disturbances]\nvibration_hz = 50.0\n",
                    encoding="utf-8")
    spec = load_noise(path)
    assert spec.noise == dataclasses.replace(NoiseModel(), adc_bits=16, temperature_k=77.0,
                                             applied_rate_dps=(10.0, -2.5))
    assert spec.disturbances == dataclasses.replace(Disturbances(), vibration_hz=50.0)
    assert isinstance(spec.noise.temperature_k, float)
    # An empty file and an empty section are the defaults.
    path.write_text("", encoding="utf-8")
    assert load_noise(path).noise == NoiseModel()
    assert noise_from_mapping({"noise": {}}).disturbances == Disturbances()


BAD = [
    # (section, key, TOML value, fragment of the message)
    ("noise", "adc_bits", "24.0", "whole number"),
    ("noise", "adc_bits", "true", "whole number"),
    ("noise", "adc_bits", "1", "1-bit"),
    ("noise", "dac_bits", "1", "1-bit"),
    ("noise", "adc_bits", "33", "0 to 32"),
    ("noise", "dac_bits", "-1", "0 to 32"),
    ("noise", "pickoff_v_per_rthz", '"2e-7"', "finite number"),
    ("noise", "pickoff_v_per_rthz", "-1e-7", ">= 0"),
    ("noise", "pickoff_v_per_rthz", "nan", "finite number"),
    ("noise", "pickoff_v_per_rthz", "inf", "finite number"),
    ("noise", "amplifier_v_per_rthz", "2e-3", "at most"),
    ("noise", "dac_v_per_rthz", "0.01", "at most"),
    ("noise", "pickoff_corner_hz", "-1.0", ">= 0"),
    ("noise", "temperature_k", "-1.0", ">= 0"),
    ("noise", "temperature_k", "true", "finite number"),
    ("noise", "spin_jitter_per_rthz", "-1e-5", ">= 0"),
    ("noise", "bias_flicker_nm_per_rthz", "-5e-15", ">= 0"),
    ("noise", "rrw_nm_per_rthz", "[1e-16]", "finite number"),
    ("noise", "adc_range_v", "0.0", "> 0"),
    ("noise", "adc_range_v", "-10.0", "> 0"),
    ("noise", "applied_rate_dps", "1.0", "two rates"),
    ("noise", "applied_rate_dps", "[1.0]", "two rates"),
    ("noise", "applied_rate_dps", "[1.0, 2.0, 3.0]", "two rates"),
    ("noise", "applied_rate_dps", '["a", 0.0]', "finite number"),
    ("noise", "applied_rate_dps", "[1500.0, 0.0]", "|rate| <="),
    ("noise", "applied_rate_dps", "[0.0, nan]", "finite number"),
    ("disturbances", "imbalance_1x_nm", "-1e-13", ">= 0"),
    ("disturbances", "imbalance_2x_nm", '"big"', "finite number"),
    ("disturbances", "ripple_nm", "-1.0", ">= 0"),
    ("disturbances", "ripple_harmonic", "0", "1 to 1000"),
    ("disturbances", "ripple_harmonic", "6.5", "whole number"),
    ("disturbances", "vibration_dps", "-1.0", ">= 0"),
    ("disturbances", "vibration_hz", "0.0", "> 0"),
    ("disturbances", "vibration_hz", "-100.0", "> 0"),
]


@pytest.mark.parametrize(("section", "key", "value", "fragment"), BAD)
def test_bad_value_is_refused_naming_file_section_and_key(tmp_path, section, key, value,
                                                          fragment):
    path = tmp_path / "bad.toml"
    path.write_text(f"[{section}]\n{key} = {value}\n", encoding="utf-8")
    with pytest.raises(ConfigurationError) as info:
        load_noise(path)
    message = str(info.value)
    assert message.startswith(f"{path}: [{section}] {key}"), message
    assert fragment in message, message
    assert "\n" not in message
    # The same through the mapping route, with its own source name.
    with pytest.raises(ConfigurationError, match=rf"^here: \[{section}\] {key}"):
        noise_from_mapping(tomllib.loads(path.read_text()), source="here")


def test_unknown_section_and_key_are_refused(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[noise]\n[tones]\nx = 1\n", encoding="utf-8")
    with pytest.raises(ConfigurationError, match=r"\[tones\]: unknown section") as info:
        load_noise(path)
    assert str(path) in str(info.value)
    path.write_text("[noise]\nadc_bit = 16\n", encoding="utf-8")
    with pytest.raises(ConfigurationError, match=r"\[noise\] adc_bit: unknown key; expected "
                                                 r"one of pickoff_v_per_rthz"):
        load_noise(path)
    path.write_text("[disturbances]\nimbalance_nm = 1e-13\n", encoding="utf-8")
    with pytest.raises(ConfigurationError, match=r"\[disturbances\] imbalance_nm: unknown"):
        load_noise(path)
    # a key of the other section is unknown here
    with pytest.raises(ConfigurationError, match=r"\[noise\] vibration_hz: unknown key"):
        noise_from_mapping({"noise": {"vibration_hz": 10.0}})
    with pytest.raises(ConfigurationError, match=r"\[noise\] must be a table"):
        noise_from_mapping({"noise": 3})


def test_unreadable_or_invalid_file(tmp_path):
    with pytest.raises(ParameterFileError):
        load_noise(tmp_path / "missing.toml")
    path = tmp_path / "broken.toml"
    path.write_text("[noise\nadc_bits = 16\n", encoding="utf-8")
    with pytest.raises(ParameterFileError, match="not valid TOML") as info:
        load_noise(path)
    assert str(path) in str(info.value)


def test_boundary_values_are_accepted():
    spec = noise_from_mapping({"noise": {"adc_bits": 0, "dac_bits": 2, "temperature_k": 0,
                                         "amplifier_v_per_rthz": 1e-3,
                                         "applied_rate_dps": [-1000, 1000]},
                               "disturbances": {"ripple_harmonic": 1000,
                                                "imbalance_1x_nm": 0}})
    assert spec.noise.adc_bits == 0 and spec.noise.dac_bits == 2
    assert spec.noise.applied_rate_dps == (-1000.0, 1000.0)
    assert spec.disturbances.ripple_harmonic == 1000


BASE = NoiseModel(pickoff_corner_hz=5.0, adc_range_v=2.0, applied_rate_dps=(3.0, -4.0))


@pytest.mark.parametrize("source", SOURCES)
def test_only_keeps_exactly_its_keys_and_the_settings(source):
    only = BASE.only(source)
    keep = set(SOURCE_KEYS[source]) | SETTINGS
    for field in dataclasses.fields(NoiseModel):
        value = getattr(only, field.name)
        if field.name in keep:
            assert value == getattr(BASE, field.name), field.name
        else:
            assert value == 0 and type(value) is type(field.default), field.name
    # and exactly that source is active on a loop
    loop = Loop.build(mesg.load_params(), LoopOptions("full"))
    active = [s.name for s in resolve_sources(loop, only, 1e-3) if s.active]
    assert active == [source]


def test_only_refuses_an_unknown_source():
    with pytest.raises(ConfigurationError, match="noise source 'adc'"):
        NoiseModel().only("adc")


def test_source_keys_cover_every_field():
    """Every key of NoiseModel is a source's or a setting: none is silently ignored."""
    used = {k for keys in SOURCE_KEYS.values() for k in keys} | SETTINGS
    assert used == {f.name for f in dataclasses.fields(NoiseModel)}


def test_brownian_density_is_4ktc():
    model = NoiseModel(temperature_k=290.0)
    c = (4.21e-11, 5.0e-11)
    assert model.brownian_nm2_per_hz(c) == pytest.approx(
        (4 * 1.380649e-23 * 290.0 * 4.21e-11, 4 * 1.380649e-23 * 290.0 * 5.0e-11),
        rel=1e-15)
    assert BOLTZMANN == 1.380649e-23


# ---------------------------------------------------------------------------------------
# The figures default.toml's comments quote, computed from Table 1


def test_default_toml_quoted_converter_steps_and_pickoff_rms():
    loop = Loop.build(mesg.load_params(), LoopOptions("full"))
    adc, dac = quantiser_steps(loop, NoiseModel())
    assert adc == pytest.approx(1.2e-6, rel=0.01)          # "its step (1.2 uV)"
    assert dac == pytest.approx(2.4e-6, rel=0.02)          # "2.4 uV steps"
    adc16, _ = quantiser_steps(loop, NoiseModel(adc_bits=16))
    assert adc16 == pytest.approx(0.3e-3, rel=0.02)        # "A 16-bit ADC (0.3 mV)"
    fs = loop.plant.electronics.sample_rate_hz
    rms = NoiseModel().pickoff_v_per_rthz * math.sqrt(fs / 2)
    assert rms == pytest.approx(20e-6, rel=0.01)           # "about 20 uV rms"
    assert 0.002 * 3600 == pytest.approx(7.2)              # the Tokimec anchor
    assert quantiser_steps(loop, NoiseModel(adc_bits=0, dac_bits=0)) == (0.0, 0.0)


def test_default_bias_flicker_gives_b_of_about_a_fifth_of_a_deg_per_hour():
    """"1e-15 gives B of about 0.2 deg/h": the loop rebalances a torque T as the rate
    T/H, and IEEE 952's B^2 = pi h_-1 (one-sided flicker level, mesg.noise.allan); with
    the pick-off's flicker (its e^2 f_c level through the loop) "about 0.3 deg/h"."""
    loop = Loop.build(mesg.load_params(), LoopOptions("full"))
    h = (NoiseModel().bias_flicker_nm_per_rthz / loop.plant.rotor.H * RAD_S_TO_DPH) ** 2
    assert math.sqrt(math.pi * h) == pytest.approx(0.2, rel=0.1)
    from mesg.noise.analysis import analyse_noise
    from mesg.noise.sources import NoiseSpec

    analysis = analyse_noise(loop, NoiseSpec(NoiseModel(), Disturbances()), duration_s=None,
                             rng=np.random.default_rng(0))
    assert analysis.analytic_fit[0]["B"] == pytest.approx(0.3, rel=0.15)


def test_default_toml_quoted_total_density_at_1hz():
    """default.toml's header quotes the defaults' total on Table 1 at 1 Hz."""
    import re

    from mesg.noise.sources import default_text

    quoted = float(re.search(r"give about ([0-9.]+) deg/h/sqrt\(Hz\) at 1 Hz",
                             default_text()).group(1))
    loop = Loop.build(mesg.load_params(), LoopOptions("full"))
    for domain in ("continuous", "digital"):
        prop = propagate(loop, NoiseModel(), np.array([1.0]), domain=domain, f_low_hz=1e-3)
        total = prop.rate_asd_dph(prop.total)[0]
        assert total == pytest.approx([quoted, quoted], rel=0.02), (domain, total)
