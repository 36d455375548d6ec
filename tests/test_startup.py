"""Start-up: ``mesg --help``, ``mesg CMD --help`` and argument errors import neither
scipy, matplotlib nor numba (issue 8, item 7); ``import mesg`` is lazy but keeps its
public names; the names the command line offers are the library's."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

import mesg
from mesg.cli import COMMANDS
from mesg.cli import common as cli_common

HEAVY = ("scipy", "matplotlib", "numba")

# Runs main() in a fresh interpreter and prints which heavy packages it imported.
_PROBE = """
import json, sys
from mesg.cli import main
try:
    code = main(sys.argv[1:])
except SystemExit as exit:
    code = exit.code
loaded = sorted({name.split(".")[0] for name in sys.modules} & {"scipy", "matplotlib",
                                                                 "numba", "numpy"})
sys.__stdout__.write("\\nPROBE " + json.dumps({"code": code, "loaded": loaded}) + "\\n")
"""


def _probe(*argv: str) -> dict:
    env = {**os.environ}
    env.pop("MESG_DEBUG", None)
    done = subprocess.run([sys.executable, "-c", _PROBE, *argv], capture_output=True,
                          text=True, env=env, timeout=120, check=False)
    line = [x for x in done.stdout.splitlines() if x.startswith("PROBE ")][-1]
    return {**json.loads(line[len("PROBE "):]), "stdout": done.stdout, "stderr": done.stderr}


def test_python_m_mesg_cli_help_imports_no_heavy_package():
    code = ("import runpy, sys\n"
            "sys.argv = ['mesg', '--help']\n"
            "try:\n    runpy.run_module('mesg.cli', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "print('LOADED', sorted(m for m in sys.modules if m.split('.')[0] in "
            f"{HEAVY!r}))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert "usage: mesg" in done.stdout
    assert done.stdout.splitlines()[-1] == "LOADED []", done.stdout[-500:]


@pytest.mark.parametrize("argv", [
    ["--help"],
    ["--version"],
    *[[name, "--help"] for name in sorted(COMMANDS)],
    ["frf"],                                        # missing grid: argument error
    ["frf", "--freq-hz", "abc"],                    # bad value
    ["bogus"],
    ["frf", "--freq-hz", "1", "--points", "3"],     # refused combination
    ["frf", "--freq-hz", "1", "--loop", "plain", "--inner", "seed"],
    ["frf", "--freq-hz", "1", "--method", "zoh"],
    ["simulate", "--input", "rate_x", "--freq-hz", "1", "--start-s", "1", "--out", "r.csv"],
    ["sweep", "--test", "inner-verify", "--loop", "full", "--out", "never"],
    ["robustness", "--map-points", "5"],
], ids=lambda argv: " ".join(argv))
def test_help_and_argument_errors_import_no_heavy_package(argv):
    result = _probe(*argv)
    assert result["code"] in (0, 2), result
    assert not set(result["loaded"]) & set(HEAVY), result["loaded"]


def test_import_mesg_is_lazy_and_keeps_its_names():
    result = subprocess.run(
        [sys.executable, "-c", "import sys, mesg; print(sorted(m for m in sys.modules if "
         "m.split('.')[0] in ('numpy', 'scipy', 'matplotlib', 'numba')))"],
        capture_output=True, text=True, timeout=120, check=True)
    assert result.stdout.strip() == "[]"
    for name in mesg.__all__:
        assert getattr(mesg, name) is not None, name
    assert set(mesg.__all__) <= set(dir(mesg))
    with pytest.raises(AttributeError):
        mesg.not_a_name  # noqa: B018
    assert os.environ.get("OPENBLAS_NUM_THREADS")  # set (or the user's own) at import


def test_mesg_stability_is_the_function_after_the_submodule_is_imported():
    import mesg.stability  # noqa: F401 - binds the submodule on the package
    from mesg.stability import stability

    assert mesg.stability is stability and callable(mesg.stability)


def test_the_command_line_offers_the_library_names():
    """The CLI's choices come from mesg.choices, and the library's enums are those
    objects (one home), so the two cannot drift apart."""
    import mesg.blocks
    import mesg.digital
    import mesg.digital.inputs
    import mesg.loop
    from mesg import choices
    from mesg.bench.procedures import PRESETS

    assert mesg.loop.Configuration is choices.Configuration
    assert mesg.blocks.Formulation is choices.Formulation
    assert mesg.blocks.InnerDecoupler is choices.InnerDecoupler
    assert mesg.blocks.OuterDecoupler is choices.OuterDecoupler
    assert mesg.digital.Method is choices.Method
    assert mesg.loop.INPUTS is choices.INPUTS and mesg.loop.OUTPUTS is choices.OUTPUTS
    assert mesg.digital.inputs.WAVEFORMS is choices.WAVEFORMS
    assert cli_common.METHODS == ("tustin", "zoh", "matched")
    assert cli_common.CONFIGURATIONS == ("plain", "stiffness", "inner", "full")
    assert {name: p.configuration for name, p in PRESETS.items()} \
        == choices.PRESET_CONFIGURATIONS
    assert [c.value for c in choices.Configuration if c.has_inner] == ["inner", "full"]
    assert [c.value for c in choices.Configuration if c.has_outer] == ["full"]


def test_prewarp_has_no_effect_exactly_with_the_methods_the_cli_refuses_it_for():
    import numpy as np

    from mesg.digital import DigitalOptions, digital_frf
    from mesg.loop import Loop, LoopOptions
    from mesg.params import load_params

    loop = Loop.build(load_params(), LoopOptions("inner"))
    f = np.array([10.0, 300.0, 3000.0])
    for method in cli_common.METHODS:
        plain = digital_frf(loop, f, DigitalOptions(method)).data
        warped = digital_frf(loop, f, DigitalOptions(method, prewarp_hz=50.0)).data
        same = np.allclose(plain, warped, rtol=1e-12, atol=0)
        assert same == (method not in cli_common.PREWARPED_METHODS), method


def test_the_dsp_model_and_the_bench_need_neither_scipy_signal_nor_stats():
    """Discretising a loop and running the analyzer's statistics import neither
    scipy.signal (0.6 s, once for one cont2discrete) nor scipy.stats (0.6 s, once for
    one Student-t quantile) (issue 11, item 4): their two uses are mesg's own, with the
    same operations."""
    code = ("import sys, mesg\n"
            "from mesg.digital.model import digital_loop\n"
            "from mesg.bench.analyzer import _ratio_and_uncertainty\n"
            "digital_loop(mesg.Loop.build(mesg.load_params()))\n"
            "import numpy as np\n"
            "t = np.arange(4000) / 20000.0\n"
            "s = np.sin(2 * np.pi * 50 * t)\n"
            "_ratio_and_uncertainty(t, s, [0.5 * s], 50.0, 4, 0.95)\n"
            "print(sorted(m for m in ('scipy.signal', 'scipy.stats') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, timeout=120)
    assert done.stdout.strip() == "[]", done.stdout
