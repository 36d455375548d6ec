"""The seed table (mesg.seed) and the claims registry (mesg.claims), without a
reproduction."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

import mesg
from mesg.claims import FLOOR_DB, Claim, ClaimRegistry, at_floor, make_claim
from mesg.errors import ConfigurationError
from mesg.params import params_from_mapping
from mesg.seed import SEED, TABLE1, agrees, is_table1

SEED_TEXT = Path(__file__).resolve().parents[2] / "shared" / "seed" / "000_0e47595b2f78e6c3.txt"


def test_table1_is_the_embedded_default():
    """mesg.seed's Table 1 and the shipped default.toml are the same numbers."""
    params = mesg.load_params()
    r, e = params.rotor, params.electronics
    ours = {"Jz": r.Jz, "Je": r.Je[0], "spin_rpm": r.spin_rpm, "C": r.C[0], "Kv": e.Kv[0],
            "Ka": e.Ka[0], "Ks": e.Ks[0], "Kn": e.Kn[0]}
    assert ours == {name: value.value for name, value in TABLE1.items()}
    assert is_table1(params)


@pytest.mark.parametrize("change", [{"rotor": {"spin_rpm": 30000.0}},
                                    {"rotor": {"Je": [7.17e-13, 7.2e-13]}},
                                    {"rotor": {"H": 1.80e-9}},
                                    {"electronics": {"Kn": 3.4e-6}}])
def test_another_set_is_not_table1(change):
    assert not is_table1(params_from_mapping(change))


def test_a_controller_or_dsp_change_keeps_table1():
    assert is_table1(params_from_mapping({"controller": {"lead_ratio": 10.0},
                                          "electronics": {"sample_rate_hz": 40e3}}))


def test_seed_values_are_consistent_with_table1():
    """The seed's derived numbers follow from its own Table 1 to its rounding: H = Jz
    omega (3 digits), lambda = C omega, Kc = Kn/(Ks Kv Ka), range from the rounded H."""
    t = {name: value.value for name, value in TABLE1.items()}
    omega = t["spin_rpm"] * 2 * math.pi / 60
    assert agrees(t["Jz"] * omega, SEED["H"], 0.005)
    assert agrees(t["C"] * omega, SEED["lambda"], 0.005)
    assert agrees(t["Kn"] / (t["Ks"] * t["Kv"] * t["Ka"]), SEED["Kc"], 0.005)
    rng = t["Ka"] * 1.25 * t["Kv"] / SEED["H"].value / (math.pi / 180)
    assert agrees(rng, SEED["range_dps"], 5e-4)
    assert not agrees(math.nan, SEED["range_dps"], 1.0)


@pytest.mark.skipif(not SEED_TEXT.exists(), reason="the seed paper's text is not beside "
                    "the repository")
def test_every_seed_number_is_in_the_paper():
    text = SEED_TEXT.read_text(encoding="utf-8")
    numbers = {float(x) for x in re.findall(r"\d+(?:\.\d+)?", text.replace("×10^{", "e"))}
    not_in_paper = {"lag_at_crossover_deg", "flatness_db", "H", "lambda", "sample_rate_hz"}
    for name, value in SEED.items():
        if name in not_in_paper:
            continue
        assert abs(value.value) in numbers, name
    assert 20.0 in numbers and "20 kHz" in text  # the sampling rate


def _claim(claim_id: str) -> Claim:
    return make_claim(claim_id, "a claim", None, 1.0, "dB", "§1", "both", "a note")


def test_registry_order_is_the_table_order_and_includes_are_lazy():
    main, sub = ClaimRegistry("main"), ClaimRegistry("sub")

    @main.register
    def first(results):
        return _claim("a")

    main.include(sub)

    @main.register
    def family(results):
        return [_claim("d"), _claim("e")]

    @sub.register  # registered after the include: still in its place
    def later(results):
        return (_claim(i) for i in ("b", "c"))

    assert [c.id for c in main.evaluate(None)] == ["a", "b", "c", "d", "e"]
    assert main.functions() == (first, later, family)


def test_registry_refuses_duplicate_ids():
    registry = ClaimRegistry("dup")
    registry.register(lambda results: _claim("x"))
    registry.register(lambda results: [_claim("x")])
    with pytest.raises(ConfigurationError, match="duplicate claim id 'x'"):
        registry.evaluate(None)
    with pytest.raises(ConfigurationError):
        registry.include(registry)


@pytest.mark.parametrize(("value", "floor"), [(-FLOOR_DB, True), (FLOOR_DB + 1, True),
                                              (-math.inf, True), (-FLOOR_DB + 1, False),
                                              (0.0, False)])
def test_floor(value, floor):
    assert at_floor(value) == floor
