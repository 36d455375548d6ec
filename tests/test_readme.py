"""The README stays true: its generated claims table, its figure, its test command."""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "docs"))

import update_readme  # noqa: E402


def test_claims_table_is_up_to_date(table1_reproduction):
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = update_readme.claims_block(table1_reproduction)
    assert block in readme, "README claims table is stale: run python docs/update_readme.py"


def test_key_figure_exists_and_is_referenced():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "(docs/fig4_rate_coupling.png)" in readme
    assert (ROOT / "docs" / "fig4_rate_coupling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    commands = re.findall(r"^python3 -m venv .*pytest$", readme, flags=re.M)
    assert len(commands) == 1
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert commands[0] in ci


def test_python_example_runs(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.setattr(plt, "show", lambda *a, **k: None)
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("```python", 1)[1].split("```", 1)[0]
    namespace: dict = {}
    exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - our own README
    assert namespace["report"].verdict == "stable"
    assert namespace["frf"].data.shape == (2000, 6, 4)
    plt.close("all")


def test_nutation_damping_quotes_are_the_reproductions(table1_reproduction):
    """The README's 'Inner decoupler' default quotes each nutation mode as the code
    computes it: the free rotor's pole (the root of Je s^2 + (C - iH) s - i lambda = 0,
    solved here from Table 1) in the continuous loop with the seed's D, the DSP's mode,
    and the damped D's continuous and DSP modes; no other damping ratio."""
    import math

    import numpy as np

    from mesg.seed import TABLE1

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    bullet = readme.split("* **Inner decoupler: damped by default.**", 1)[1].split("\n* **")[0]
    text = " ".join(bullet.split())

    def quote(pole: complex) -> str:
        return (f"damping ratio {-pole.real / abs(pole):.3g} at "
                f"{abs(pole) / (2 * math.pi):.4g} Hz")

    t = {name: value.value for name, value in TABLE1.items()}
    omega = t["spin_rpm"] * 2 * math.pi / 60
    roots = np.roots([t["Je"], t["C"] - 1j * t["Jz"] * omega, -1j * t["C"] * omega])
    free = complex(roots[np.argmax(np.abs(roots))])
    rows = table1_reproduction.design_comparison.rows
    expected = [f"{quote(free)} in the continuous loop",
                f"{quote(rows['seed'].nutation_digital)} in the 20 kHz DSP",
                f"{quote(rows['damped'].nutation_continuous)} in the continuous loop",
                f"{quote(rows['damped'].nutation_digital)} in the DSP"]
    for phrase in expected:
        assert phrase in text, phrase
    quoted = re.findall(r"damping ratio [\d.]+ at [\d.]+ Hz", text)
    assert len(quoted) == len(expected)
    assert "ζ" not in text  # no unnamed damping figure
    assert rows["damped"].nutation_is_least_damped  # "the least damped pole"
