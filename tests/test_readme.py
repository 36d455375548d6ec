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
