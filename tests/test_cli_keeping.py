"""`jaxff design --periods N --keeping none|optics|optimised [--floquet]` (issue 18): the
formation flown for N chief periods, its ΔV table, ρ band over the horizon, pair distances
and burn timeline."""

import json

import numpy as np
import pytest

import jaxff
from jaxff._cli import main

SE = jaxff.SUN_EARTH_THESIS
VMS = SE.length_km / SE.time_s * 1e3


def test_design_kept_two_periods_optimised(tmp_path):
    out = tmp_path / "kept"
    argv = ["design", "--samples", "200", "--periods", "2", "--keeping", "optimised", "--out", str(out)]
    assert main(argv) == 0
    for name in ("rho_horizon.png", "pair_distances_horizon.png", "burn_timeline.png", "keeping_dv.png"):
        assert (out / name).stat().st_size > 0, name
    res = json.loads((out / "results.json").read_text())
    k = res["keeping"]
    assert k["method"] == "optimised" and k["periods"] == 2 and k["burns_per_period"] == 1 and k["n_burns"] == 2
    assert k["converged"] and all(k["within_band"])
    # The command's own numbers against a direct call of the library (same defaults, the exact
    # chief and deputies from arrays.npz): deputies 2 and 4 to 1e-6 (the same computation; only
    # the order of compiled reductions may differ), 1 and 3 at their rounding level (≤ 1e-9 m/s).
    arr = np.load(out / "arrays.npz")
    chief = jaxff.Chief(arr["chief_state0"], float(arr["chief_period"]), args=SE.mu)
    direct = np.asarray(jaxff.keep_formation(chief, arr["deputy_state0"], 2, throw=False).dv_total) * VMS
    np.testing.assert_allclose(np.asarray(k["dv_total_m_s"])[[1, 3]], direct[[1, 3]], rtol=1e-6)
    assert max(np.asarray(k["dv_total_m_s"])[[0, 2]].max(), direct[[0, 2]].max()) < 1e-9
    # Every band in km is the deputy's own, and ρ over the horizon lies inside it.
    for (lo, hi), rmin, rmax in zip(k["band_km"], k["rho_min_km"], k["rho_max_km"]):
        assert lo <= rmin < rmax <= hi
    # The baseline planned in the same run: the optimised total is at most half of it (the goal).
    assert k["total_over_baseline"] <= 0.5
    assert arr["keeping_rho"].shape[0] == 4 and arr["burn_dv"].shape == (4, 2, 3)
    assert arr["keeping_pair_distances"].shape[0] == 6  # the 6 pairs of 4 deputies
    report = (out / "report.md").read_text()
    assert "## Formation keeping over 2 periods (optimised" in report and "| deputy | ΔV total [m/s]" in report


def test_design_floquet_deputies(tmp_path):
    out = tmp_path / "floquet"
    assert main(["design", "--samples", "200", "--floquet", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert all(res["deputies"]["converged"])
    arr = np.load(out / "arrays.npz")
    # The deputies have no unstable Floquet component (their residual is |w_u·δx|/|δx|).
    chief = jaxff.Chief(arr["chief_state0"], float(arr["chief_period"]), args=SE.mu)
    w = np.asarray(jaxff.floquet_modes(chief).unstable_left)
    rel = arr["deputy_state0"] - arr["chief_state0"]
    assert np.max(np.abs(rel @ w) / np.linalg.norm(rel, axis=1)) < 1e-9


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--periods", "0"], "periods must be >= 1"),
        (["--burns-per-period", "0"], "burns-per-period must be >= 1"),
        (["--keeping", "always"], "invalid choice"),
        (["--model", "ephemeris", "--epoch", "2027-01-01", "--revs", "2", "--periods", "3"], "needs --revs >= 3"),
        (
            ["--model", "ephemeris", "--epoch", "2027-01-01", "--revs", "3", "--rev", "1", "--periods", "2"],
            "fly from revolution 0",
        ),
    ],
)
def test_keeping_options_are_checked_before_computing(extra, needle, tmp_path, capsys, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("the command started computing before refusing its input")

    monkeypatch.setattr(jaxff, "correct_halo", boom)
    assert main(["design", *extra, "--out", str(tmp_path / "o")]) == 2
    assert needle in capsys.readouterr().err
