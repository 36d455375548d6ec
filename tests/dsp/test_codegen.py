"""The generated C (``mesg.dsp.codegen`` through ``mesg.dsp.export``): valid C99 under
the strictest warnings for every precision, structure and loop configuration; a header
that stands alone; clean under AddressSanitizer and UndefinedBehaviorSanitizer when a
driver (``c/drive.c``) runs it open loop over the whole input range; the facts the
issue asks for in the header comments and the manifest; deterministic text; and the
coefficients in the text exactly those of the network (floating point: hexadecimal
literals; fixed point: the design's mantissas and shifts).

Fixed-point exports cost up to seconds each (the row bounds are impulse-response
norms), so every export is built once per module (``_export``). The full loop with
direct-form sections in Q31 once had a numerator coefficient of 1.1e-16 (np.poly's
roundoff for zeros at +-1) whose term the C shifted right by 71 bits (undefined);
``test_no_shift_reaches_the_word_width`` keeps every shift below 62.
"""

from __future__ import annotations

import functools
import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from support.table1 import table1_loop

from mesg.dsp.arithmetic import arithmetic
from mesg.dsp.codegen import FILES, HEADER, HOST, MANIFEST, SOURCE, identifier
from mesg.dsp.compiled import compiler
from mesg.dsp.export import export_dsp, write_export
from mesg.io.atomic import MARKER
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params

CONFIGURATIONS = ("plain", "stiffness", "inner", "full")
STRUCTURES = ("coupled", "direct")
PRECISIONS = ("float64", "float32", "q31", "q15")
STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g",
            "-fsanitize=float-cast-overflow")  # not part of "undefined" in GCC
DRIVER = Path(__file__).parent / "c" / "drive.c"
DRIVER_STEPS = 100_000
SANITIZER_ENV = {"ASAN_OPTIONS": "abort_on_error=0:detect_leaks=1",
                 "UBSAN_OPTIONS": "print_stacktrace=1"}

def _cases():
    for configuration in CONFIGURATIONS:
        for structure in STRUCTURES:
            for precision in PRECISIONS:
                yield pytest.param(configuration, structure, precision,
                                   id=f"{configuration}-{structure}-{precision}")


@functools.cache
def _loop(configuration: str) -> Loop:
    """The loops ``mesg export --loop ...`` builds by default (damped D) on Table 1."""
    return table1_loop(configuration, inner="damped")


@functools.cache
def _export(configuration: str, structure: str, precision: str):
    return export_dsp(_loop(configuration), precision, structure=structure)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """folder(configuration, structure, precision) -> the export written once."""
    root = tmp_path_factory.mktemp("codegen")
    written: dict[tuple[str, str, str], Path] = {}

    def folder(configuration: str, structure: str, precision: str) -> Path:
        key = (configuration, structure, precision)
        if key not in written:
            written[key] = write_export(_export(*key), root / "-".join(key))
        return written[key]

    return folder


def _cc(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([compiler(), *map(str, args)], capture_output=True, text=True,
                          check=False, cwd=cwd)


@pytest.mark.parametrize(("configuration", "structure", "precision"), list(_cases()))
def test_compiles_under_strict_warnings(folders, tmp_path, configuration, structure,
                                        precision):
    """Both C files compile with -std=c99 -Wall -Wextra -Werror -pedantic, without any
    diagnostic, unoptimised and at -O2 (some warnings need the optimiser's analysis)."""
    folder = folders(configuration, structure, precision)
    assert sorted(p.name for p in folder.iterdir()) == sorted((*FILES, MARKER))
    for name in (SOURCE, HOST):
        for level in ("-O0", "-O2"):
            done = _cc(*STRICT, level, "-c", folder / name, "-o", tmp_path / f"{name}.o")
            assert done.returncode == 0 and done.stderr == "", (name, level, done.stderr)


HEADER_CHECK = """\
#include "mesg_dsp.h"
#include "mesg_dsp.h" /* the include guard */

typedef char mesg_check_states[(sizeof(((mesg_state *)0)->x) / sizeof(mesg_sample)
                                == MESG_N_STATES) ? 1 : -1];
void (*const mesg_check_reset)(mesg_state *) = mesg_reset;
void (*const mesg_check_step)(mesg_state *, mesg_sample, mesg_sample, mesg_output *) =
    mesg_step;
void (*const mesg_check_step_inputs)(mesg_state *, mesg_sample, mesg_sample, mesg_sample,
                                     mesg_sample, mesg_output *) = mesg_step_inputs;
const char *const mesg_check_precision = MESG_PRECISION;
const double mesg_check_rate = MESG_SAMPLE_RATE_HZ;
const double mesg_check_dac = MESG_DAC_LIMIT_V;
const double mesg_check_lsb[] = {MESG_LSB_INPUT_V, MESG_LSB_DAC_X_V, MESG_LSB_DAC_Y_V,
                                 MESG_LSB_DRIVE_X_V, MESG_LSB_DRIVE_Y_V,
                                 MESG_LSB_RATE_OUT_X_V, MESG_LSB_RATE_OUT_Y_V,
                                 MESG_DAC_LIMIT_DAC_X, MESG_DAC_LIMIT_DAC_Y, MESG_FIXED_POINT};
"""


@pytest.mark.parametrize("precision", PRECISIONS)
def test_header_stands_alone(folders, tmp_path, precision):
    """A C file that includes only mesg_dsp.h (twice) compiles strictly and finds the
    interface the issue names: the types, mesg_reset, mesg_step, mesg_step_inputs (with
    the full loop's two excitations), MESG_N_STATES, the sample rate and, in fixed
    point, every output's MESG_LSB_*_V."""
    folder = folders("full", "coupled", precision)
    check = tmp_path / "check.c"
    check.write_text(HEADER_CHECK, encoding="utf-8")
    done = _cc(*STRICT, "-I", folder, "-c", check, "-o", tmp_path / "check.o")
    assert done.returncode == 0 and done.stderr == "", done.stderr


def test_sanitizers_catch_undefined_behaviour(tmp_path):
    """The canary: the sanitizer flags of the driver test do stop a program at a signed
    overflow (so a clean driver run means something)."""
    source = tmp_path / "overflow.c"
    source.write_text("#include <limits.h>\nint main(int argc, char **argv)\n{\n"
                      "    int x = INT_MAX;\n    (void)argv;\n    x += argc;\n"
                      "    return x == 0;\n}\n", encoding="utf-8")
    built = _cc(*SANITIZE, source, "-o", tmp_path / "overflow")
    assert built.returncode == 0, built.stderr
    done = subprocess.run([str(tmp_path / "overflow")], capture_output=True, text=True,
                          check=False, env=SANITIZER_ENV)
    assert done.returncode != 0 and "overflow" in done.stderr, done


@pytest.mark.parametrize("structure", STRUCTURES)
@pytest.mark.parametrize("precision", PRECISIONS)
def test_driver_runs_clean_under_sanitizers(folders, tmp_path, precision, structure):
    """c/drive.c with the generated code, built with -fsanitize=address,undefined
    -fno-sanitize-recover=all: 1e5 steps over the whole input range (ramps from the most
    negative to the most positive code, full scale held and alternating, random over
    the range on every input, the extreme codes, volts far outside the ADC range through
    the host adapter) exit 0 with nothing on stderr, every DAC output within its clamp
    and the clamp reached (the sweep does saturate)."""
    _run_driver(folders("full", structure, precision), tmp_path)


@pytest.mark.parametrize("precision", ["q31", "q15"])
def test_driver_runs_clean_with_the_loop_envelope(tmp_path, precision):
    """The same with the loop envelope's finer formats, where full-scale inputs drive
    every row far past its bound (saturation on every row, no overflow)."""
    export = export_dsp(_loop("full"), precision, envelope="loop", with_bound=False)
    _run_driver(write_export(export, tmp_path / "export"), tmp_path)


def _run_driver(folder: Path, tmp_path: Path) -> None:
    program = tmp_path / "drive"
    built = _cc(*STRICT, *SANITIZE, "-O1", "-ffp-contract=off", "-I", folder, "-o", program,
                DRIVER, folder / SOURCE, folder / HOST, "-lm")
    assert built.returncode == 0 and built.stderr == "", built.stderr
    done = subprocess.run([str(program), str(DRIVER_STEPS)], capture_output=True, text=True,
                          check=False, env=SANITIZER_ENV, timeout=120)
    assert done.returncode == 0 and done.stderr == "", (done.returncode, done.stderr[:2000])
    match = re.fullmatch(r"(\d+) steps \((\d+) through the host adapter\), (\d+) with a DAC "
                         r"clamp, 0 failures\n", done.stdout)
    assert match, done.stdout
    steps, host, clamped = (int(g) for g in match.groups())
    assert steps == DRIVER_STEPS and host > 0 and 0 < clamped < steps


def _nominal():
    return _loop("full").nominal.to_mapping()


@pytest.mark.parametrize("precision", PRECISIONS)
def test_header_comments_say_where_the_code_came_from(precision):
    """The header's comments: the precision, the sample rate, the discretisation, the
    loop, every value of the parameter set (Je among them), the rounding and saturation
    (fixed point) or the rounding of every operation (floating point), and each output's
    Q format and LSB (fixed point); no file uses dynamic memory."""
    export = _export("full", "coupled", precision)
    header = export.files[HEADER]
    comment = header[:header.index("*/")]
    assert f"Precision: {precision}." in comment
    assert "Sample rate: 20000 Hz" in comment
    assert f'#define MESG_PRECISION "{precision}"' in header
    assert "#define MESG_SAMPLE_RATE_HZ 20000.0" in header
    assert f"#define MESG_N_STATES {len(export.network.states)}" in header
    assert "Discretisation: tustin" in comment
    assert '"configuration": "full"' in comment and '"structure": "coupled"' in comment
    assert "Je = 7.17e-13" in comment and "Jz = 1.43e-12" in comment
    for section, values in _nominal().items():
        assert f"[{section}]" in comment
        for key, value in values.items():
            assert f"{key} = {value}" in comment, (section, key)
    if export.design is None:
        assert "every product and sum rounded on its own" in comment
        assert "-ffp-contract=off" in comment
        # the samples are volts: every volts-per-code macro is 1, the fixed flag 0
        assert set(re.findall(r"#define MESG_LSB_\w+_V (\S+)", header)) == {"1.0"}
        assert "#define MESG_FIXED_POINT 0" in header
        sample = "double" if precision == "float64" else "float"
        assert f"typedef {sample} mesg_sample;" in header
    else:
        assert "#define MESG_FIXED_POINT 1" in header
        assert "rounding to nearest, ties toward +infinity" in comment
        assert "saturation, never wrap" in comment
        word = arithmetic(precision).bits
        assert f"typedef int{word}_t mesg_sample;" in header
        rows = {r.target: r for r in export.design.rows}
        for name in export.network.outputs:
            e = rows[name].exponent
            q = f"Q{word - 1 + e}.{-e}"
            line = next(x for x in header.splitlines() if f"mesg_sample {name};" in x)
            assert line.rstrip().endswith(f", {q} */"), (name, line)
            macro = re.search(rf"#define MESG_LSB_{name.upper()}_V (\S+)", header)
            assert macro and float(macro.group(1)) == 2.0**e, name
        lsb = re.search(r"#define MESG_LSB_INPUT_V (\S+)", header)
        assert lsb and float(lsb.group(1)) == export.design.input_lsb == 10.0 / 2**(word - 1)
    for name in (HEADER, SOURCE, HOST):
        text = export.files[name]
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\s*\(", text), name
    assert "#include <stdlib.h>" not in export.files[SOURCE]
    includes = re.findall(r"#include\s*(\S+)", export.files[SOURCE])
    assert includes == ['"mesg_dsp.h"']


def _strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"non-finite number {constant} in the manifest")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_manifest_lists_the_interface(precision):
    """mesg_dsp.json parses (no NaN or infinity) and holds the precision, the sample
    rate, the inputs (ADC, then the excitation) and outputs in the order of the C
    interface, the states, the parameters and, for fixed point, each output's LSB and Q
    format as in the header."""
    export = _export("full", "coupled", precision)
    data = _strict_json(export.files[MANIFEST])
    net = export.network
    assert data["format"] == "mesg-dsp-export" and data["precision"] == precision
    assert data["sample_rate_hz"] == 20000.0 and data["method"] == "tustin"
    assert data["inputs"] == list(net.inputs) == ["pos_x", "pos_y", "excite_x", "excite_y"]
    assert data["adc"] == ["pos_x", "pos_y"] and data["dac"] == ["dac_x", "dac_y"]
    assert data["outputs"] == list(net.outputs)
    assert set(data["outputs"]) == {"dac_x", "dac_y", "drive_x", "drive_y", "rate_out_x",
                                    "rate_out_y"}
    assert data["states"] == len(net.states) > 0
    assert data["dac_limit_v"] == 1.25 and data["multiply_adds"] == net.multiply_adds
    assert data["parameters"] == json.loads(json.dumps(_nominal()))
    assert data["loop"]["configuration"] == "full"
    header = export.files[HEADER]
    fields = re.findall(r"mesg_sample (\w+);", header[header.index("typedef struct {\n"
                                                                   "    mesg_sample dac"):])
    assert fields == data["outputs"]
    signature = re.search(r"void mesg_step_inputs\(mesg_state \*state, (.*), mesg_output "
                          r"\*out\)", export.files[SOURCE])
    assert signature and [a.split()[-1] for a in signature.group(1).split(", ")] == \
        [f"in_{n}" for n in data["inputs"]]
    assert set(data["signals"]) == {r.target for r in net.rows}  # every node and state
    for name, signal in data["signals"].items():
        assert ("state_index" in signal) == (name in net.states)
        if name in net.states:
            assert net.states[signal["state_index"]] == name
    if export.design is None:
        assert data["input_lsb_v"] is None
        assert all(v["lsb_v"] == 1.0 for v in data["signals"].values())
    else:
        assert data["input_lsb_v"] == export.design.input_lsb
        for name, signal in data["signals"].items():
            row = export.design.row(name)
            assert signal["lsb_v"] == 2.0**row.exponent and signal["bound"] == row.bound
        for name in data["outputs"]:
            signal = data["signals"][name]
            assert f"mesg_sample {name};" in header and f", {signal['q_format']} */" in \
                next(x for x in header.splitlines() if f"mesg_sample {name};" in x)


@pytest.mark.parametrize(("configuration", "structure", "precision"),
                         [("inner", "coupled", "q15"), ("full", "direct", "float32"),
                          ("stiffness", "direct", "q31")])
def test_generation_is_deterministic(configuration, structure, precision):
    """Exporting again, from a loop built again, gives the same text, byte for byte."""
    first = _export(configuration, structure, precision).files
    loop = Loop.build(load_params(), LoopOptions(configuration))
    again = export_dsp(loop, precision, structure=structure).files
    assert sorted(again) == sorted(FILES)
    for name in FILES:
        assert again[name] == first[name], name


FLOAT_TERM = re.compile(r"^    acc (=|\+=) \(([^()]+)\) \* (\S+);  /\* (\S+) \*/$")


@pytest.mark.parametrize("structure", STRUCTURES)
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_float_literals_are_the_coefficients(structure, precision):
    """Every coefficient of the network is in mesg_dsp.c, in row order, as a hexadecimal
    literal that reads back (float.fromhex) as exactly the coefficient (float64) or its
    float32 rounding (with the f suffix), applied to the right signal, with its decimal
    value (17 digits, the float64 coefficient) in a comment; rows without terms are 0;
    the DAC clamp is the DAC limit exactly."""
    export = _export("full", structure, precision)
    single = precision == "float32"
    lines = export.files[SOURCE].splitlines()
    terms = [FLOAT_TERM.match(line) for line in lines]
    terms = [m.groups() for m in terms if m]
    expected = [(c, s) for r in export.network.rows for s, c in
                zip(r.sources, r.coefficients, strict=True)]
    assert len(terms) == len(expected) > 0
    net = export.network
    names = {name: f"x[{i}]" for i, name in enumerate(net.states)}
    names |= {name: f"in_{identifier(name)}" for name in net.inputs}
    names |= {name: f"n_{identifier(name)}" for name in net.node_names}
    for (_, literal, signal, decimal), (c, source) in zip(terms, expected, strict=True):
        assert literal.endswith("f") == single, literal
        value = float.fromhex(literal.removesuffix("f"))
        wanted = float(np.float32(c)) if single else c
        assert value == wanted, (literal, c)
        assert float(decimal) == c
        assert signal == names[source], (signal, source)
    starts = sum(1 for t in terms if t[0] == "=")
    assert starts == sum(1 for r in export.network.rows if r.sources)
    limit = re.findall(r"if \(n_dac_x > \(?([^ ()]+)\)?\)", export.files[SOURCE])
    assert len(limit) == 1 and float.fromhex(limit[0].removesuffix("f")) == 1.25


FIXED_TERM = re.compile(r"^    acc (?:=|\+=) (\()?\(int64_t\)(-?\d+) \* ([^ ;)]+)(\) >> (\d+)"
                        r"| \* INT64_C\((\d+)\))?;$")


@pytest.mark.parametrize(("configuration", "structure", "precision"),
                         [("full", "coupled", "q15"), ("full", "coupled", "q31"),
                          ("full", "direct", "q15"), ("inner", "direct", "q31")])
def test_fixed_terms_are_the_design(configuration, structure, precision):
    """mesg_dsp.c applies exactly the design's integers: every non-zero mantissa, on its
    source, with its shift (left as a multiplication, right as >>) in row order; each
    row rounded with half an LSB and shifted by its output shift, and saturated; the DAC
    clamp at the design's code limit."""
    export = _export(configuration, structure, precision)
    design = export.design
    text = export.files[SOURCE]
    found = []
    for line in text.splitlines():
        m = FIXED_TERM.match(line)
        if m:
            paren, mantissa, _, _, right, left = m.groups()
            shift = -int(right) if right else (int(left).bit_length() - 1 if left else 0)
            if left:
                assert int(left) == 1 << shift
            assert (paren is not None) == (right is not None), line
            found.append((int(mantissa), shift))
    expected = [(m, s) for r in design.rows for m, s in zip(r.mantissas, r.shifts, strict=True)
                if m != 0]
    assert found == expected
    word = arithmetic(precision).bits
    top = (1 << (word - 1)) - 1
    assert f"if (v > {top}) return {top};" in text and f"if (v < -{top}) return -{top};" in text
    for row in design.rows:
        s = row.output_shift
        if not any(row.mantissas):
            continue
        if s > 0:
            rounding = f"mesg_saturate((acc + INT64_C({1 << (s - 1)})) >> {s});"
        elif s < 0:
            rounding = f"mesg_saturate(acc * INT64_C({1 << -s}));"
        else:
            rounding = "mesg_saturate(acc);"
        assert rounding in text, (row.target, rounding)
        assert abs(row.exponent) < 64 and math.isfinite(row.bound)
    for name, limit in design.dac_code_limit.items():
        assert f"if (n_{name} > {limit}) {{ out->{name} = {limit};" in text
        assert limit == math.floor(1.25 / 2.0**design.row(name).exponent)


@pytest.mark.parametrize(("configuration", "structure", "precision"),
                         [(c, s, p) for c in CONFIGURATIONS for s in STRUCTURES
                          for p in ("q31", "q15")])
def test_no_shift_reaches_the_word_width(configuration, structure, precision):
    """No product is shifted right by 62 bits or more (a 64-bit shift by its width is
    undefined in C); such a term is below one accumulator LSB, dropped and counted as
    truncated. The full loop's direct Q31 design once had a term shifted by 71."""
    design = _export(configuration, structure, precision).design
    for row in design.rows:
        for mantissa, shift in zip(row.mantissas, row.shifts, strict=True):
            assert mantissa == 0 or shift > -62, (row.target, mantissa, shift)
    text = _export(configuration, structure, precision).files[SOURCE]
    assert not re.search(r">> (6[2-9]|[7-9]\d)\b", text)


@pytest.mark.parametrize("structure", STRUCTURES)
def test_header_names_the_structure(structure):
    """The header says which sections the code runs (it once said coupled for both)."""
    header = _export("full", structure, "q15").files[HEADER]
    words = {"coupled": "coupled (modal) state-space form",
             "direct": "direct form I (b0..b2, a1, a2)"}
    assert words[structure] in header
    assert all(w not in header for s, w in words.items() if s != structure)
