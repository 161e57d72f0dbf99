"""`jaxff design --model ephemeris` (issue 17): the formation designed about a quasi-halo of
the real solar system (DE421 Sun, Earth, Moon), its outputs, and the refusals.

One reduced run (2 revolutions of the L1 chief from 2027-01-01, an equilateral triangle of
three deputies, 60 ρ samples) is shared by the checks. Its chief is checked against an
independent NumPy + jplephem + scipy propagation (benchmarks/scipy_ephemeris.py, no jaxff
code) of each arc between the saved patch points.
"""

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import jaxff
from jaxff._cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import scipy_ephemeris as se  # noqa: E402  # pyright: ignore[reportMissingImports]

ARGS = ["design", "--model", "ephemeris", "--epoch", "2027-01-01", "--revs", "2", "--formation", "etf"]
ARGS += ["--samples", "60"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eph") / "design"
    assert main(ARGS + ["--out", str(out)]) == 0
    return out, json.loads((out / "results.json").read_text())


def test_files_and_the_chief_in_the_report(run):
    out, res = run
    for name in ("results.json", "arrays.npz", "report.md", "chief_ephemeris.npz", "quasi_halo.png", "chief_orbit.png"):
        assert (out / name).stat().st_size > 0, name
    ec = res["ephemeris_chief"]
    assert res["model"] == "ephemeris" and ec["converged"] and ec["status"] == "CONVERGED"
    assert ec["revs"] == 2 and ec["n_patches"] == 17 and 1 <= ec["iterations"] <= 10
    # The acceptance: defects ≤ 1 m and 1 mm/s (to_ephemeris's tolerance is 1 cm, 1 µm/s;
    # measured 1.0e-7 km, 1.1e-13 km/s).
    assert ec["max_defect_km"] <= 1e-3 and ec["max_defect_km_s"] <= 1e-6
    assert 1 <= ec["worst_patch"] <= 16
    # An L1 halo of A_z ≈ 2.9e5 km: 1.0–1.9 million km from the Earth (measured 1.228e6 – 1.720e6).
    lo, hi = ec["earth_distance_km"]
    assert 1.0e6 < lo < hi < 1.9e6
    # The epochs: 2027-01-01 00:00 UTC is TDB JD 2461406.5 + 69.184 s; two revolutions ≈ 355 d.
    assert ec["epochs_utc"][0] == "2027-01-01T00:00:00" and ec["epochs_utc"][1].startswith("2027-12-")
    assert abs(ec["epochs_tdb_jd"][0] - (2461406.5 + 69.184 / 86400)) < 1e-9
    assert abs(ec["days"] - 2 * res["chief_cr3bp_period_days"]) < 1.0
    report = (out / "report.md").read_text()
    for needle in ("max |Δr|", "worst patch", "distance from the Earth", "2027-01-01T00:00:00", "| deputy |"):
        assert needle in report, needle
    # The saved chief loads back, and is the one reported.
    e = jaxff.load(out / "chief_ephemeris.npz")
    # results.json's display floats are rounded to 12 significant digits (issue 20): 5e-12 relative.
    np.testing.assert_allclose(e.max_defect, (ec["max_defect_km"], ec["max_defect_km_s"]), rtol=5e-12, atol=0)


def test_the_chief_against_an_independent_scipy_propagation(run):
    """Each arc from a saved patch, propagated by scipy DOP853 at rtol 1e-13 in the same point-mass
    model, lands on the next patch within 1 m and 1 mm/s (the acceptance; to_ephemeris converges to
    1 cm, and the two integrators differ by ~1e-4 km over an arc: tests/test_to_ephemeris.py)."""
    out, _ = run
    e = jaxff.load(out / "chief_ephemeris.npz")
    states, times = np.asarray(e.states), np.asarray(e.times_s)
    for k in range(len(times) - 1):
        f = se.propagate(float(e.epoch0), states[k], times[k + 1] - times[k], t0_s=times[k], rtol=1e-13)
        d = f.state - states[k + 1]
        assert np.linalg.norm(d[:3]) <= 1e-3 and np.linalg.norm(d[3:]) <= 1e-6, (k, d)
    # The Earth-distance band from the patches themselves (a subset of the dense samples).
    r = np.linalg.norm(states[:, :3], axis=1)
    lo, hi = run[1]["ephemeris_chief"]["earth_distance_km"]
    assert lo <= r.min() and r.max() <= hi


def test_the_deputies(run):
    out, res = run
    arr = np.load(out / "arrays.npz")
    assert res["formation"]["n_deputies"] == 3 and all(res["deputies"]["converged"])
    # OPTICs' tolerance: min(1e-13, 1e-4 |offset|) = 6.7e-13 = 0.1 m at ρ = 1 km (measured ~1 cm).
    assert max(res["deputies"]["residual_m"]) < 0.1
    # The return after one revolution, by a second integration (formation_metrics: adaptive
    # Dopri8 at 1e-13, not OPTICs' fixed steps): within 60 m of 1 km. That is the noise floor of
    # differencing two adaptive absolute trajectories in this model, not the design's error: the
    # chief and deputy take different step sequences and the halo's unstable mode amplifies the
    # difference ~1.5e3 (measured 2–56 m over a revolution, depending on the start; on a shared
    # fixed grid the same return closes to 1–16 cm, notebooks/05_ephemeris.ipynb).
    rel = arr["relative"]
    miss_m = np.linalg.norm(rel[:, -1] - rel[:, 0], axis=-1) * jaxff.SUN_EARTH_THESIS.length_km * 1e3
    assert np.all(miss_m < 60.0), miss_m
    # The ρ band is that of the CR3BP design within a factor of 2: the CR3BP ETF at 60 samples
    # gives 0.528 – 1.064 km, this one 0.470 – 1.072 km (its revolution starts at patch 0, up to
    # 1/8 revolution from the CR3BP chief's x–z-plane start, and the real model breaks the
    # mirror symmetry of deputies 2 and 3); ρ starts at ρ_req = 1 km.
    lo, hi = res["rho_band_km"]
    assert 0.528 / 2 < lo < 1.0 < hi < 2 * 1.064
    np.testing.assert_allclose(arr["rho"][:, 0] * jaxff.SUN_EARTH_THESIS.length_km, 1.0, atol=1e-9)
    # The quasi-halo's samples in km from the instantaneous L1: an L1 halo's A_y ≈ 7e5 km.
    q = arr["quasi_halo_km_from_l"]
    assert q.shape == (2 * 8 * 20 + 1, 3) and 5e5 < np.abs(q[:, 1]).max() < 1e6


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--model", "ephemeris", "--revs", "2"], "needs --epoch"),
        (["--model", "ephemeris", "--epoch", "2027-01-01", "--revs", "0"], "revs must be >= 1"),
        (["--model", "ephemeris", "--epoch", "2027-01-01", "--revs", "2", "--rev", "2"], "rev must be < revs"),
        (["--model", "ephemeris", "--epoch", "2027-01-01", "--patches-per-rev", "2"], "patches-per-rev must be >= 3"),
        (["--model", "ephemeris", "--epoch", "2050-06-01", "--revs", "2"], "outside DE421"),
        (["--model", "ephemeris", "--epoch", "1899-12-01"], "outside DE421"),
        (["--model", "ephemeris", "--epoch", "2027-13-01"], "epoch"),
    ],
)
def test_refusals_before_any_work(extra, needle, tmp_path, capsys):
    out = tmp_path / "o"
    t0 = time.perf_counter()
    assert main(["design", *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxff: error:") and needle in err[0], err
    assert time.perf_counter() - t0 < 5.0 and not out.exists()  # refused before any integration or output


def test_config_and_scan(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[design]\nmodel = "ephemeris"\nepoch = 2027-01-01\nrevs = 2.5\n')
    assert main(["design", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "revs in [design]" in capsys.readouterr().err
    assert main(["scan", "--model", "ephemeris", "--epoch", "2027-01-01", "--out", str(tmp_path / "s")]) == 2
    assert "is for `jaxff design`" in capsys.readouterr().err
