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
    args = ["scan", "--alpha-step-deg", "20", "--beta-step-deg", "20", "--chunk", "1", "--samples", "300"]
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


def test_scan_linear_method_agrees_with_newton(tmp_path):
    base = ["scan", "--alpha-step-deg", "30", "--beta-step-deg", "45", "--samples", "300"]
    assert main(base + ["--out", str(tmp_path / "n")]) == 0
    assert main(base + ["--method", "linear", "--out", str(tmp_path / "l")]) == 0
    a, b = np.load(tmp_path / "n" / "arrays.npz"), np.load(tmp_path / "l" / "arrays.npz")
    km = 149597870.66
    # Within 5e-4 ρ (0.5 m for ρ = 1 km), as tests/test_formation_ch4.py for the library call.
    np.testing.assert_allclose(b["sigma"], a["sigma"], rtol=0, atol=5e-4 / km)
    assert "method linear" in (tmp_path / "l" / "report.md").read_text()
