"""``mesg simulate``'s events: in time order, the DAC's saturation with its times (and a
ramp's rate there), a start-up transient named so, and a lost ramp's figures up to its
first saturation; checked against the run's own ``saturated`` column."""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re
from pathlib import Path

import numpy as np
import pytest
from support.cli import run

from mesg.cli import main
from mesg.digital.inputs import Constant, Ramp
from mesg.io.run_summary import (
    STARTUP_TRANSIENT_S,
    SaturationTracker,
    event_lines,
    saturation_of,
)

#: An anisotropic 18,000 rpm MESG (the trial's g.toml): its y torquer (Kv_y 1.95e-9)
#: holds +-94 deg/s about x, its x torquer (Kv_x 2.1e-9) +-101 deg/s about y.
GYRO_18K = Path(__file__).resolve().parent.parent / "data" / "gyro_18k.toml"
H = 2.0e-12 * 18000.0 * 2 * math.pi / 60  # N m s
KV_X = 2.1e-9


def _columns(path) -> dict[str, np.ndarray]:
    with open(path, encoding="utf-8") as stream:
        rows = [row for row in csv.reader(stream) if row and not row[0].startswith("#")]
    names, values = rows[0], np.array(rows[1:], dtype=float)
    return {name: values[:, k] for k, name in enumerate(names)}


def _number(pattern: str, text: str) -> float:
    match = re.search(pattern, text)
    assert match, (pattern, text)
    return float(match.group(1))


@pytest.fixture(scope="module")
def gyro():
    return GYRO_18K


RAMP = ("--input", "rate_y", "--waveform", "ramp", "--amplitude-dps", "200", "--start-s",
        "0.05", "--duration-s", "0.8")


@pytest.fixture(scope="module")
def lost_ramp(gyro, tmp_path_factory):
    """The 200 deg/s/s ramp about y that saturates the DAC at ~101 deg/s and then loses
    the rotor: in memory (with a plot) and streamed."""
    folder = tmp_path_factory.mktemp("ramp")
    outputs = {}
    for name, extra in (("memory", ("--plot", folder / "r.png")), ("streamed", ())):
        buffer = io.StringIO()  # capsys is per test, this fixture per module
        with contextlib.redirect_stdout(buffer):
            code = main([str(a) for a in ("simulate", "--params", gyro, *RAMP, "--out",
                                          folder / f"{name}.csv", *extra)])
        assert code == 0
        outputs[name] = (buffer.getvalue(), folder / f"{name}.csv")
    return outputs


def test_a_lost_ramp_prints_its_events_in_time_order(lost_ramp):
    text, _ = lost_ramp["memory"]
    lines = text.splitlines()
    order = [next(i for i, line in enumerate(lines) if line.startswith(prefix))
             for prefix in ("DAC saturated:", "rotor contact at", "rotor lost:")]
    assert order == sorted(order), text
    times = [_number(r"from t = (\S+) s", lines[order[0]]),
             _number(r"contact at t = (\S+) s", lines[order[1]]),
             _number(r"ADC range at (\S+) s", lines[order[2]])]
    assert times == sorted(times)


def test_the_saturation_times_and_rate_are_the_runs_own(lost_ramp):
    text, path = lost_ramp["memory"]
    data = _columns(path)
    line = next(ln for ln in text.splitlines() if ln.startswith("DAC saturated:"))
    lost_at = _number(r"ADC range at (\S+) s", text)
    held = data["time_s"] < lost_at - 1e-9
    hits = np.flatnonzero((data["saturated"] > 0) & held)
    assert _number(r"from t = (\S+) s", line) == pytest.approx(data["time_s"][hits[0]],
                                                               abs=1e-9)
    assert _number(r" to (\S+) s", line) == pytest.approx(data["time_s"][hits[-1]], abs=1e-9)
    rate_there = math.degrees(data["rate_y"][hits[0]])
    assert _number(r"input of (\S+) deg/s", line) == pytest.approx(rate_there, rel=1e-3)
    # the x torquer's limit Ka dac_limit Kv_x / H, where the ramp saturates it
    assert rate_there == pytest.approx(math.degrees(2.54 * 1.25 * KV_X / H), rel=5e-3)
    assert f"({hits.size} of the {int(round(lost_at / 5e-5))} samples up to the loss)" in line


def test_a_lost_ramp_gets_its_figures_up_to_the_first_saturation(lost_ramp):
    text, _ = lost_ramp["memory"]
    first = _number(r"DAC saturated: from t = (\S+) s", text)
    assert f"the run before the DAC first saturated (t < {first:g} s" in text
    # rate about y is rebalanced by the x torquer: drive_x = -H/Kv_x rate_y
    drive = next(ln for ln in text.splitlines() if ln.startswith("drive_x:"))
    gain = _number(r"follows the ramp with (\S+) V per deg/s", drive)
    assert gain == pytest.approx(-H / KV_X * math.radians(1.0), rel=1e-3)
    assert _number(r"fitted over \S+-(\S+) s", text) < first


def test_a_streamed_lost_ramp_prints_the_same_summary(lost_ramp):
    assert lost_ramp["streamed"][0] == lost_ramp["memory"][0]


def test_a_start_up_saturation_is_named_so(gyro, tmp_path, capsys):
    out = tmp_path / "k.csv"
    code, text, err = run(capsys, "simulate", "--params", gyro, "--input", "rate_x",
                          "--waveform", "constant", "--amplitude-dps", "50",
                          "--duration-s", "0.1", "--out", out)
    assert code == 0, err
    data = _columns(out)
    hits = np.flatnonzero(data["saturated"] > 0)
    assert hits.size and data["time_s"][hits[-1]] <= STARTUP_TRANSIENT_S
    line = text.splitlines()[-1]
    last_ms = 1e3 * data["time_s"][hits[-1]]
    assert line == (f"DAC saturated: during the start-up transient only (the first "
                    f"{last_ms:.3g} ms: {hits.size} of {data['time_s'].size} samples)")


def test_the_tracker_counts_the_same_in_chunks_as_whole():
    rng = np.random.default_rng(3)
    flags = rng.random(1000) < 0.05
    flags[100:140] = True
    t = 1e-3 * np.arange(1000)
    whole = saturation_of(t, flags)
    tracker = SaturationTracker()
    for start in range(0, 1000, 137):
        tracker.add(t[start:start + 137], flags[start:start + 137])
    assert tracker.result() == whole
    runs = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(int)])) == 1).size
    assert (whole.count, whole.episodes) == (int(flags.sum()), runs)
    first, last = np.flatnonzero(flags)[[0, -1]]
    assert (whole.first_s, whole.last_s, whole.first_index) == (t[first], t[last], first)


@pytest.mark.parametrize("contact_s, lost_s, saturated_from", [
    (0.3, 0.2, 0.25), (0.1, 0.4, 0.35), (0.2, None, None)])
def test_event_lines_are_sorted_by_time(contact_s, lost_s, saturated_from):
    t = 1e-3 * np.arange(500)
    flags = np.zeros(500, bool)
    if saturated_from is not None:
        flags[int(saturated_from * 1e3):] = True
    lines = event_lines(saturation_of(t, flags), input_name="rate_x",
                        waveform=Ramp(1.0), lost_at_s=lost_s, contact_at_s=contact_s,
                        contact_tilt_rad=2e-3, max_tilt_rad=1.9e-3)
    when = {"rotor contact": contact_s, "rotor lost": lost_s,
            "DAC saturated": math.inf if saturated_from is None else saturated_from}
    times = [next(v for k, v in when.items() if line.startswith(k)) for line in lines]
    assert times == sorted(times) and len(lines) == 2 + (lost_s is not None)
    if saturated_from is None:
        assert lines[-1] == "DAC saturated: no (0 of 500 samples)"
    else:
        assert f"(first at an input of {math.degrees(saturated_from):.4g} deg/s)" in \
            next(line for line in lines if line.startswith("DAC"))


def test_a_saturation_past_the_start_up_is_not_called_a_transient():
    t = 5e-5 * np.arange(4000)
    flags = np.zeros(4000, bool)
    flags[[1, 2, int(2 * STARTUP_TRANSIENT_S / 5e-5)]] = True
    (line,) = event_lines(saturation_of(t, flags), input_name="rate_x",
                          waveform=Constant(0.1), lost_at_s=None, contact_at_s=None,
                          contact_tilt_rad=None, max_tilt_rad=None)
    assert line == (f"DAC saturated: from t = 5e-05 s to {2 * STARTUP_TRANSIENT_S:g} s in 2 "
                    "episodes (3 of 4000 samples)")
