"""The `jaxff` command (issue 8): design / scan / leo, outputs, errors, interrupt and resume."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxff._cli import main


def test_design_default_is_the_thesis_optimum_isf(tmp_path, capsys):
    cfg = tmp_path / "design.toml"
    cfg.write_text("[design]\nsamples = 400\n")
    out = tmp_path / "design"
    assert main(["design", "--config", str(cfg), "--out", str(out)]) == 0
    for name in (
        "results.json",
        "arrays.npz",
        "report.md",
        "chief_orbit.png",
        "relative_3d.png",
        "rho.png",
        "pair_distances.png",
        "formation_planes.png",
    ):
        assert (out / name).stat().st_size > 0, name
    res = json.loads((out / "results.json").read_text())
    arr = np.load(out / "arrays.npz")
    assert res["formation"]["kind"] == "ISF" and res["formation"]["n_deputies"] == 4
    assert res["options"]["samples"] == 400 and all(res["deputies"]["converged"])
    # Thesis ch 5: at the optimum (α ≈ 102.5°) "ρ is 1 km to 0.85 km" (0.84 in 4.3); jaxff 0.835 km.
    assert abs(res["statistics_km"]["rho_min"][1] - 0.84) < 0.01
    # JSON floats load back exactly (repr round trip): the chief state equals the npz copy bit for bit.
    assert np.array_equal(np.array(res["chief_state0"]), arr["chief_state0"])
    assert arr["relative"].shape == (4, 400, 3) and arr["relative"].dtype == np.float64
    assert "| deputy |" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["design", "--rho-km", "-1"], "rho-km must be > 0"),
        (["design", "--point", "L3"], "invalid choice"),
        (["design", "--epoch", "June 1st"], "epoch"),
        (["design", "--chief", "1,2,3"], "six numbers"),
        (["design", "--config", "/nonexistent.toml"], "config file not found"),
        (["leo", "--i-deg", "200"], "outside [0, pi]"),
        (["leo", "--a-km", "6000"], "inside the Earth"),
        (["scan", "--chunk", "0"], "chunk must be >= 1"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(argv, needle, capsys, tmp_path):
    argv = argv + ([] if argv[0] == "frobnicate" else ["--out", str(tmp_path / "o")])
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxff: error:") and needle in err[0], err


def test_unknown_config_key(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[design]\nrho = 2\n")
    assert main(["design", "--config", str(cfg)]) == 2
    assert "unknown key(s) in [design]" in capsys.readouterr().err


def test_leo_command(tmp_path):
    out = tmp_path / "leo"
    assert main(["leo", "--orbits", "3", "--samples-per-orbit", "20", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    arr = np.load(out / "arrays.npz")
    assert set(res["designs"]) == {"PCO", "GROM", "OPTICs pure", "OPTICs XZ"}
    # The PCO state is Table 8.4's at 30° within the tolerances of tests/test_leo.py (y0, z0 to 0.1 m).
    np.testing.assert_allclose(res["designs"]["PCO"]["state0_m"][1:3], [-866.0593, 499.9394], atol=0.1)
    assert arr["states_PCO"].shape == (61, 6) and arr["dv_OPTICs_XZ"].shape == (3, 3)
    assert (out / "projections.png").exists() and (out / "dv.png").exists()


def test_scan_interrupted_with_ctrl_c_resumes_to_the_same_arrays(tmp_path):
    args = [
        "scan",
        "--alpha-step-deg",
        "20",
        "--beta-step-deg",
        "20",
        "--chunk",
        "1",
        "--samples",
        "300",
        "--method",
        "newton",
    ]
    ref = tmp_path / "ref"
    assert main(args + ["--out", str(ref)]) == 0  # uninterrupted, in this process

    out = tmp_path / "run"
    ckpt = out / "checkpoint"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxff", *args, "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if ckpt.is_dir() and len(list(ckpt.glob("chunk_??????.npz"))) >= 3:
            proc.send_signal(signal.SIGINT)  # Ctrl-C
            break
        time.sleep(0.005)
    _, err = proc.communicate(timeout=120)
    done = sorted(ckpt.glob("chunk_??????.npz"))
    assert proc.returncode == 130, err[-2000:]
    assert "rerun the same command to resume" in err and "Traceback" not in err
    assert 3 <= len(done) < 100, len(done)  # stopped part-way: 10 × 10 = 100 chunks in all
    assert not list(ckpt.glob("*.tmp*"))  # no half-written chunk left behind

    assert main(args + ["--out", str(out)]) == 0  # resume
    a, b = np.load(ref / "arrays.npz"), np.load(out / "arrays.npz")
    for k in ("sigma", "sigma_req", "max_dev", "rho_min", "rho_max", "converged"):
        assert np.array_equal(a[k], b[k]), k  # bit for bit


def test_scan_default_auto_agrees_with_newton_and_linear(tmp_path):
    # Issue 19: `jaxff scan` defaults to --method auto (it was newton). At ρ = 1 km every point's
    # second-order bound is below 1e-4 ρ, so auto is the linear scan: bit for bit equal to
    # --method linear; the previous default (newton) agrees within 5e-4 ρ (0.5 m for ρ = 1 km),
    # as tests/test_formation_ch4.py for the library call.
    base = ["scan", "--alpha-step-deg", "30", "--beta-step-deg", "45", "--samples", "300"]
    assert main(base + ["--out", str(tmp_path / "a")]) == 0
    assert main(base + ["--method", "newton", "--out", str(tmp_path / "n")]) == 0
    assert main(base + ["--method", "linear", "--out", str(tmp_path / "l")]) == 0
    a, n, lin = (np.load(tmp_path / k / "arrays.npz") for k in ("a", "n", "l"))
    km = 149597870.66
    np.testing.assert_allclose(a["sigma"], n["sigma"], rtol=0, atol=5e-4 / km)
    np.testing.assert_allclose(lin["sigma"], n["sigma"], rtol=0, atol=5e-4 / km)
    for k in ("sigma", "sigma_req", "max_dev", "status"):
        np.testing.assert_array_equal(a[k], lin[k])
    assert not a["refined"].any() and n["refined"].all() and not lin["refined"].any()
    assert np.all(a["error_bound_km"] < 1e-4 * 1.0)  # the bound that kept every point linear
    assert "method auto (0 of 35 points refined by Newton" in (tmp_path / "a" / "report.md").read_text()
    assert "method linear" in (tmp_path / "l" / "report.md").read_text()
    assert json.loads((tmp_path / "a" / "results.json").read_text())["n_refined"] == 0


def test_design_disturbed_chief_closes_and_its_band_matches_cr3bp(tmp_path):
    # Issue 16 acceptance: in the disturbed model (CR3BP + SRP + planets at 2018-06-01 12:00,
    # not autonomous) the chief is corrected by OPTICs' position return (thesis Table 4.1),
    # it closes, and the deputy's ρ(t) band is that of the CR3BP design within a factor of
    # 2. (The symmetric half-period correction used before missed its start by 3 550 km
    # and gave a band of 1–3 504 km.) One deputy and 200 samples keep the run short.
    import jax.numpy as jnp

    import jaxff
    from jaxff._cli import CHIEF_CLOSURE_KM, _jd
    from jaxff.perturbations import SRP, DisturbedModel, disturbed_rhs

    base = ["design", "--formation", "single", "--samples", "200"]
    assert main(base + ["--model", "cr3bp", "--out", str(tmp_path / "c")]) == 0
    assert main(base + ["--model", "disturbed", "--out", str(tmp_path / "d")]) == 0
    rc, rd = (json.loads((tmp_path / k / "results.json").read_text()) for k in ("c", "d"))
    for r in (rc, rd):
        cl = r["chief_closure"]
        assert cl["closes"] and cl["position_km"] <= CHIEF_CLOSURE_KM == cl["tolerance_km"], cl
    assert "OPTICs position return" in rd["chief_correction"]
    # Issue 22 item 4: the epoch's time scale is stated (UTC; the ephemeris reads the JD as TDB).
    assert rd["epoch_utc"] == "2018-06-01T12:00:00" and rd["epoch_time_scale"].startswith("UTC")
    assert rd["chief_closure"]["position_km"] < 1e-3  # measured 1.5e-5 km (OPTICs tol 1e-13 = 1.5 cm)
    # An independent check of the reported closure (jaxff.flow's adaptive Dopri8 at rtol 1e-13,
    # not the CLI's sampled propagation): the position returns within 1 m, the velocity miss (the model has no
    # periodic orbit: measured 0.596 m/s) is the reported one to 1e-4 m/s (the two
    # integrations' difference, amplified ~1.5e3 by the unstable mode, is ~1e-6 m/s).
    km, vel = jaxff.SUN_EARTH_THESIS.length_km, jaxff.SUN_EARTH_THESIS.length_km / jaxff.SUN_EARTH_THESIS.time_s
    dm = DisturbedModel(_jd(rd["epoch"]), srp=SRP(), planet_form=rd["planets"])
    s0 = jnp.asarray(rd["chief_state0"])
    xf = jaxff.flow(disturbed_rhs, s0, 0.0, rd["chief_period"], dm, rtol=1e-13, atol=1e-13)
    assert float(jnp.linalg.norm(xf[:3] - s0[:3])) * km < 1e-3
    np.testing.assert_allclose(
        float(jnp.linalg.norm(xf[3:] - s0[3:])) * vel * 1e3, rd["chief_closure"]["velocity_m_s"], atol=1e-4
    )
    assert rd["chief_closure"]["velocity_m_s"] > 0.1  # a real velocity miss, reported as such
    # The bands: acceptance is a factor of 2; measured within 0.1 % (SRP and the planets act
    # on chief and deputy 1 km apart almost alike; the chief itself moves by 0.7 m/s), so we
    # also hold the band to 2 %.
    (lo_c, hi_c), (lo_d, hi_d) = rc["rho_band_km"], rd["rho_band_km"]
    assert 0.5 < lo_d / lo_c < 2 and 0.5 < hi_d / hi_c < 2 and 0.5 < (hi_d - lo_d) / (hi_c - lo_c) < 2
    np.testing.assert_allclose([lo_d, hi_d], [lo_c, hi_c], rtol=0.02)
    assert abs(hi_c - 1.0) < 1e-3 and abs(lo_c - 0.835) < 0.01  # ρ_req = 1 km; thesis 0.84 km at α = 102.5°
    report = (tmp_path / "d" / "report.md").read_text()
    assert "chief closure after one period" in report and "ρ(t) band" in report
