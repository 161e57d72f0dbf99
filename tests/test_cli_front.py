"""The `jaxff` command's front door (issue 20, points 1, 2, 4, 8, 9, 10, 11): what a new user
tripped on. Every refusal here is checked to come before any computation (`no_compute`)."""

import inspect
import json
import math
import os
import time
import warnings

import numpy as np
import pytest

import jaxff
from jaxff import _cli
from jaxff._cli import DESIGN_DEFAULTS, LEO_DEFAULTS, SCAN_DEFAULTS, main

# The exported-program cache stays off for this module: it monkeypatches jaxff values read while
# tracing, which the exported-program cache's key cannot see (tests/conftest.py).
pytestmark = pytest.mark.no_aot

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def no_compute(monkeypatch):
    """Fails the test if a command starts computing (the chief correction or the LEO design)."""

    def boom(*a, **k):
        raise AssertionError("the command started computing before refusing its input")

    monkeypatch.setattr(jaxff, "correct_halo", boom)
    monkeypatch.setattr(jaxff.leo, "pco_initial_conditions", boom)


def _lines(capsys, prefix):
    return [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith(prefix)]


# --- point 10: help, defaults, formation names, --version ---------------------------------


def _help(command):
    return _cli._parser()._subparsers._group_actions[0].choices[command]  # type: ignore[union-attr]


@pytest.mark.parametrize(
    "command, defaults", [("design", DESIGN_DEFAULTS), ("scan", SCAN_DEFAULTS), ("leo", LEO_DEFAULTS)]
)
def test_help_shows_the_effective_default_of_every_option(command, defaults):
    sub = _help(command)
    for action in sub._actions:
        if action.dest in defaults and defaults[action.dest] is not None:
            # Options default to None (a TOML file may set them); the help shows the real default
            # (--no-j2's in words: "J2 on").
            shown = "J2 on" if action.dest == "j2" else _cli._show_default(defaults[action.dest])
            assert action.help and f"(default: {shown})" in action.help, (action.dest, action.help)
    assert "(default: None)" not in sub.format_help()


def test_help_explains_formations_samples_per_orbit_and_the_alpha_default():
    design = " ".join(_help("design").format_help().split())
    for words in ("isf: inclined square", "sf: square", "etf: equilateral triangle", "uaf: uniform aligned"):
        assert words in design, words
    assert "102.5 at L1, 110.5 at L2" in design  # α's default depends on --point: stated, not "None"
    leo = " ".join(_help("leo").format_help().split())
    assert "--samples-per-orbit SAMPLES_PER_ORBIT ρ(t) samples per chief orbit" in leo and "(default: 60)" in leo
    assert "--fresh" in _help("scan").format_help()


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"jaxff {jaxff.__version__}"


# --- point 10: --epoch with the CR3BP, the epoch-range message ----------------------------


@pytest.mark.parametrize("command", ["design", "scan"])
def test_epoch_with_cr3bp_is_refused(command, tmp_path, capsys, no_compute):
    # Refused (exit 2), not ignored: the CR3BP has no date. A malformed epoch is still named as such.
    assert main([command, "--epoch", "2018-06-01", "--out", str(tmp_path / "o")]) == 2
    (err,) = _lines(capsys, "jaxff:")
    assert (
        err.startswith("jaxff: error: --epoch 2018-06-01 has no effect with --model cr3bp")
        and "--model disturbed" in err
    )
    assert main([command, "--epoch", "June 1st", "--out", str(tmp_path / "o")]) == 2
    assert "is not YYYY-MM-DD" in capsys.readouterr().err
    cfg = tmp_path / "c.toml"
    cfg.write_text("epoch = 2018-06-01\n")  # from a TOML file too
    assert main([command, "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    assert "has no effect with --model cr3bp" in capsys.readouterr().err


@pytest.mark.parametrize(
    "epoch, ephemeris, needles, absent",
    [
        # Inside the mean elements' span (to 2100), outside DE421's: --ephemeris mean is offered.
        ("2060-01-01", "de421", ["--epoch 2060-01-01 is outside DE421's span", "--ephemeris mean"], ["JD"]),
        # The date as typed, and its UTC reading where an offset changes it.
        ("2060-01-01T05:00+05:00", "de421", ["--epoch 2060-01-01T05:00+05:00 (2060-01-01 00:00:00 UTC)"], ["JD"]),
        # Outside both: no ephemeris to offer.
        (
            "2150-06-01",
            "mean",
            ["--epoch 2150-06-01 is outside the span of the thesis's mean elements"],
            ["JD", "de421"],
        ),
        ("1850-01-01", "de421", ["--epoch 1850-01-01 is outside DE421"], ["JD", "--ephemeris mean"]),
    ],
)
def test_disturbed_epoch_range_names_the_date_typed(epoch, ephemeris, needles, absent, tmp_path, capsys, no_compute):
    argv = ["design", "--model", "disturbed", "--ephemeris", ephemeris, "--epoch", epoch, "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    (err,) = _lines(capsys, "jaxff:")  # one line, and before the "design:" log line (before computing)
    assert err.startswith("jaxff: error:")
    for n in needles:
        assert n in err, (n, err)
    for n in absent:
        assert n not in err, (n, err)


# --- point 4: plausibility warnings ----------------------------------------------------


@pytest.mark.parametrize(
    "argv, n_warnings, needles",
    [
        (["design", "--rho-km", "1000", "--alpha-deg", "1.789"], 2, ["rho-km 1000 is 1000 km", "--alpha-deg 102.5"]),
        # ρ = 2 km and β step 10° are plausible: one warning only.
        (["scan", "--alpha-step-deg", "0.1745", "--rho-km", "2"], 1, ["alpha-step-deg 0.1745 is in degrees (", "10"]),
        (["leo", "--phase-deg", "0.5236"], 1, ["phase-deg 0.5236 is in degrees", "--phase-deg 30"]),
    ],
)
def test_command_warns_of_implausible_units(argv, n_warnings, needles, tmp_path, capsys, no_compute):
    blocker = tmp_path / "a-file"
    blocker.write_text("")  # --out an existing file: refused after the checks, before computing
    assert main(argv + ["--out", str(blocker)]) == 2
    err = capsys.readouterr().err.splitlines()
    warned = [ln for ln in err if ln.startswith("jaxff: WARNING: ")]
    assert len(warned) == n_warnings, err
    for n in needles:
        assert any(n in ln for ln in warned), (n, err)
    assert err[-1].startswith("jaxff: error: --out")


def test_plausible_angles_and_sizes_stay_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for v in (0.0, 1.0, 2.0, 2.5, 1.25, 5.0, 10.0, 102.5, -77.5, 180.0):  # 1.25 rad is 71.62°: not a round angle
            _cli._check_degrees({"alpha_deg": v}, "alpha_deg")
        _cli._check_rho_km(999.0)
    with pytest.warns(jaxff.JaxffWarning, match=r"-102.5"):
        _cli._check_degrees({"alpha_deg": -math.radians(102.5)}, "alpha_deg")  # the sign is kept
    with pytest.warns(jaxff.JaxffWarning, match=r"--beta-deg 90"):
        _cli._check_degrees({"beta_deg": math.pi / 2}, "beta_deg")


def test_library_warnings_are_one_line_and_the_library_km_hint_is_not_shown(tmp_path, capsys, monkeypatch):
    def inputs(*a, **k):
        warnings.warn("a library warning\nover two lines", jaxff.JaxffWarning)
        warnings.warn("rho = 0.00668 is >= 0.001 ...: did you pass km? Use rho_km / ...", jaxff.JaxffWarning)
        raise _cli.CLIError("stop here")

    monkeypatch.setattr(_cli, "_chief_inputs", inputs)
    assert main(["design", "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "jaxff: WARNING: a library warning over two lines",
        "jaxff: error: stop here",
    ]


# --- point 1: the ρ band's plausibility; point 10: "1 deputy", JSON display floats -----------


def test_band_check_flags_the_old_disturbed_band_and_passes_sound_designs():
    # The report: ρ from 1 to 3 504 km for ρ_req = 1 km, "all converged = True".
    bad = _cli._band_check(dict(max_dev=[3503.0, 0.1]), np.array([1.0, 1.0]), [1.0, 3504.0])
    assert not bad["plausible"] and bad["implausible_deputies"] == [1]
    assert bad["warning"].startswith("implausible ρ band 1 – 3504 km: deputy 1 strays max|ρ − ρ_req| = 3503 km")
    # The default ISF in the disturbed model (max dev 0.4576 km) and the worst single deputy of
    # the L1 α×β grid (0.987 ρ_req) are plausible; a UAF deputy is judged against its own ρ_req.
    assert _cli._band_check(dict(max_dev=[0.4576, 0.1657]), np.array([1.0, 1.0]), [0.54, 1.13])["plausible"]
    assert _cli._band_check(dict(max_dev=[0.987]), np.array([1.0]), [0.013, 1.72])["plausible"]
    assert _cli._band_check(dict(max_dev=[0.9, 3.5]), np.array([1.0, 4.0]), [0.1, 7.5])["plausible"]
    assert not _cli._band_check(dict(max_dev=[0.9, 4.5]), np.array([1.0, 4.0]), [0.1, 8.5])["plausible"]
    nan = _cli._band_check(dict(max_dev=[float("nan")]), np.array([1.0]), [0.0, 0.0])  # not converged: not judged
    assert nan["plausible"] and nan["max_dev_over_rho_req"] == [None]


def test_design_report_warns_beside_all_converged(tmp_path, capsys, monkeypatch):
    # The real command path: the threshold lowered below this sound design's 0.3 ρ_req, so that
    # its band is flagged as an implausible one would be.
    monkeypatch.setattr(_cli, "RHO_BAND_MAX_DEV", 1e-3)
    out = tmp_path / "d"
    argv = ["design", "--formation", "single", "--alpha-deg", "30", "--beta-deg", "30", "--samples", "100"]
    assert main(argv + ["--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "jaxff: design: 1 deputy," in err and "OPTICs: 1 deputy designed" in err and "1 deputies" not in err
    assert "jaxff: WARNING: implausible ρ band" in err and "check the chief's closure" in err
    report = (out / "report.md").read_text().splitlines()
    (k,) = [i for i, ln in enumerate(report) if "all converged = True" in ln]
    assert report[k + 1].startswith("- **WARNING: implausible ρ band")
    assert "IMPLAUSIBLE" in report[k + 2] and "1 deputies" not in "\n".join(report)
    assert any(ln.startswith("- chief closure after one period") and "m/s" in ln for ln in report)
    res = json.loads((out / "results.json").read_text())
    assert res["rho_band_check"]["plausible"] is False and res["rho_band_check"]["implausible_deputies"] == [1]
    assert res["warnings"] == [res["rho_band_check"]["warning"]]
    # Display floats are rounded (degrees(radians(30)) is 29.999999999999996), exact values stay
    # exact: the chief's state and period in the JSON, and every array in arrays.npz.
    assert np.degrees(np.radians(30.0)) != 30.0 and res["formation"]["alpha_deg"] == [30.0]
    assert "12 significant digits" in res["json_floats"] and "arrays.npz is exact" in res["json_floats"]
    arr = np.load(out / "arrays.npz")
    assert np.array_equal(np.array(res["chief_state0"]), arr["chief_state0"])
    assert res["chief_period"] == float(arr["chief_period"])
    assert res["statistics_km"]["sigma"][0] == float(f"{res['statistics_km']['sigma'][0]:.12g}")


# --- point 2: a different scan into the same --out, refused before the chief --------------


def test_scan_checkpoint_mismatch_is_refused_before_the_chief(tmp_path, capsys, monkeypatch):
    base = ["scan", "--method", "linear", "--beta-step-deg", "90", "--samples", "50"]
    monkeypatch.chdir(tmp_path)  # the default --out, as the README's commands use it
    assert main(base + ["--alpha-step-deg", "90"]) == 0
    first = capsys.readouterr().err
    assert "formation_scan: 9/9 deputies" in first  # the command shows the progress the library no longer prints
    ckpt = tmp_path / "jaxff-out" / "scan" / "checkpoint"
    assert (ckpt / "cli.json").is_file() and (ckpt / "key.json").is_file()

    calls = []
    real = jaxff.correct_halo
    monkeypatch.setattr(jaxff, "correct_halo", lambda *a, **k: calls.append(1) or real(*a, **k))
    t0 = time.perf_counter()
    assert main(base + ["--alpha-step-deg", "45"]) == 2
    elapsed = time.perf_counter() - t0
    (err,) = capsys.readouterr().err.splitlines()
    assert not calls and elapsed < 5, elapsed  # the chief was not computed (it takes ~3-12 s)
    assert err.startswith("jaxff: error: --out jaxff-out/scan holds the checkpoint of a different scan (")
    assert "alpha-step-deg 90.0 there, 45.0 here" in err and "1 finished chunk" in err
    assert err.endswith("give another --out, or add --fresh to discard it")

    # A checkpoint without the command's cli.json (written by a library call): its key.json's
    # grid is compared, still before the chief.
    os.remove(ckpt / "cli.json")
    assert main(base + ["--alpha-step-deg", "45"]) == 2
    err = capsys.readouterr().err
    assert not calls and "different scan (" in err and "grid [3, 3] there, [3, 5] here; alphas;" in err
    assert "--fresh" in err

    # --fresh discards it and runs the new scan; the same command again resumes it.
    assert main(base + ["--alpha-step-deg", "45", "--fresh"]) == 0
    err = capsys.readouterr().err
    assert "--fresh: discarded the previous checkpoint" in err and calls
    assert json.loads((ckpt / "cli.json").read_text())["alpha-step-deg"] == 45.0
    assert np.load(tmp_path / "jaxff-out" / "scan" / "arrays.npz")["sigma"].shape == (3, 5)
    assert main(base + ["--alpha-step-deg", "45"]) == 0
    # Only the default output folder landed in the working folder (point 8).
    assert sorted(os.listdir(tmp_path)) == ["jaxff-out"] and os.listdir(tmp_path / "jaxff-out") == ["scan"]


# --- points 8, 9, 11 ---------------------------------------------------------------------


def test_default_outputs_are_under_one_ignored_folder():
    outs = [d["out"] for d in (DESIGN_DEFAULTS, SCAN_DEFAULTS, LEO_DEFAULTS)]
    assert outs == ["jaxff-out/design", "jaxff-out/scan", "jaxff-out/leo"]
    with open(os.path.join(REPO, ".gitignore")) as f:
        ignored = f.read().split()
    assert "/jaxff-out/" in ignored and ".jaxff-staging-*/" in ignored


def test_formation_scan_is_quiet_by_default():
    assert inspect.signature(jaxff.formation_scan).parameters["progress"].default is False


def test_leo_prints_progress_and_says_its_dv_is_a_total(tmp_path, capsys):
    out = tmp_path / "leo"
    assert main(["leo", "--orbits", "1", "--samples-per-orbit", "10", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    for needle in ("jaxff: leo: 1 orbit,", "jaxff: designs: PCO, GROM", "jaxff: OPTICs XZ: flown 1 orbit, ρ"):
        assert needle in err, err
    assert "jaxff: PCO: formation keeping, 1 firing, total ΔV" in err
    report = (out / "report.md").read_text()
    assert "| keeping ΔV, total over 1 orbit [m/s] |" in report and "1 orbits" not in report
    res = json.loads((out / "results.json").read_text())
    assert res["designs"]["PCO"]["keeping_orbits"] == 1
