"""Rotor contact on the command line: the bench and the turntable say where the rotor's
rim touched the electrodes (tilt >= gap/radius), from [rotor] gap_m and radius_m."""

from __future__ import annotations

import json

from support.cli import run

TINY_SWEEP = ["--f-min", "5", "--f-max", "20", "--points", "3", "--settle-cycles", "2",
              "--integrate-cycles", "2"]


def _gap(tmp_path, max_tilt_rad: float):
    path = tmp_path / "gap.toml"
    path.write_text(f"[rotor]\nradius_m = 1.0e-3\ngap_m = {1.0e-3 * max_tilt_rad!r}\n")
    return path


def test_sweep_counts_and_lists_contact_points(capsys, tmp_path):
    """A 5 mV excitation tilts the rotor by about 8 urad (1.7 mrad per volt near 10 Hz):
    a gap/radius of 1 urad is touched at every point, one of 1 mrad at none."""
    for max_tilt, touching in ((1e-6, 3), (1e-3, 0)):
        out_dir = tmp_path / f"sweep{touching}"
        code, out, err = run(capsys, "sweep", "--test", "inner-verify", *TINY_SWEEP,
                             "--params", _gap(tmp_path, max_tilt), "--out", out_dir)
        assert code == 0, err
        summary = json.loads((out_dir / "summary.json").read_text())
        assert summary["contact_points"] == touching
        assert summary["contact"] == [touching > 0] * 3
        assert f"{touching} with rotor contact" in out


def test_turntable_refuses_a_fit_when_every_rate_touches(capsys, tmp_path):
    """The turntable leaves touching rates out of its fit, as saturated ones; with a gap
    far below the rotor's tilt every rate touches and the fit is refused, saying why."""
    code, _, err = run(capsys, "turntable", "--rates-dps", "-20,20,60", "--params",
                       _gap(tmp_path, 1e-9))
    assert code == 1
    assert err.count("\n") == 1 and "rotor contact" in err
