"""x64 disabled must give a clear RuntimeError naming the one line to add (issue 22 item 5).

Before the fix only the solvers checked: `julian_date(2018, 6, 1, 15)` returned float32
2.458271e6 (15:00 equal to 12:00), and `jacobi_constant`, `DE421().position`, the vector
fields, the formation helpers and metrics returned float32 answers. Every public entry is
enumerated from the package's namespaces (`test_every_public_name_is_classified`), and
each is called once in a subprocess with x64 off.

The arguments are built while x64 is still on (float64 models, chiefs, ephemerides, as a
user who switched x64 off later would hold), then x64 is switched off and every call must
raise the documented error, not compute in float32.
"""

import json
import subprocess
import sys
import types

import pytest

import jaxff

# Public names defined in the modules the numerics helper owns: each has a call here and
# must raise the x64 error.
OWNED = {
    # _cr3bp
    "cr3bp_rhs": "jaxff.cr3bp_rhs(0.0, S, MU)",
    "cr3bp_rhs_centered": "jaxff.cr3bp_rhs_centered(0.0, S, (MU, 0.99))",
    "cr3bp_rhs_dimensional": "jaxff.cr3bp_rhs_dimensional(0.0, S * 1e5, (1.3e11, 4e5, 1.5e8))",
    "cr3bp_inertial_rhs": "jaxff.cr3bp_inertial_rhs(0.0, S, MU)",
    "cr3bp_jacobian": "jaxff.cr3bp_jacobian(S, MU)",
    "effective_potential": "jaxff.effective_potential(S[:3], MU)",
    "jacobi_constant": "jaxff.jacobi_constant(S, MU)",
    "zero_velocity_function": "jaxff.zero_velocity_function(X, X, MU)",
    "hill_region": "jaxff.hill_region(3.0, MU, X, X)",
    "force_map": "jaxff.force_map(MU, X, X)",
    # _libration
    "libration_points": "jaxff.libration_points(MU)",
    "libration_eigenvalues": "jaxff.libration_eigenvalues(MU, 1)",
    "libration_stability": "jaxff.libration_stability(MU, 4)",
    "collinear_gamma": "jaxff.collinear_gamma(MU, 1)",
    "collinear_eigenvalues_closed_form": "jaxff.collinear_eigenvalues_closed_form(MU, 1)",
    "collinear_quintic_coefficients": "jaxff.collinear_quintic_coefficients(MU, 1)",
    # _propagate
    "propagate": "jaxff.propagate(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)",
    "flow": "jaxff.flow(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)",
    "flow_stm": "jaxff.flow_stm(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)",
    "flow_stm_variational": "jaxff.flow_stm_variational(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)",
    "variational_rhs": "jaxff.variational_rhs(0.0, SV, (jaxff.cr3bp_rhs, MU))",
    "Integrator": "jaxff.Integrator().flow(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)",
    # ephemeris
    "ephemeris.julian_date": "jaxff.ephemeris.julian_date(2018, 6, 1, 15)",
    "ephemeris.julian_centuries_1900": "jaxff.ephemeris.julian_centuries_1900(JD)",
    "ephemeris.julian_centuries_j2000": "jaxff.ephemeris.julian_centuries_j2000(JD)",
    "ephemeris.DE421": "DE.position('earth', JD)",
    "ephemeris.DE421()": "jaxff.ephemeris.DE421()",
    "ephemeris.MeanElementEphemeris": "ME.heliocentric('earth', JD)",
    "ephemeris.synodic_axes": "jaxff.ephemeris.synodic_axes(ME, JD)",
    "ephemeris.heliocentric_synodic": "jaxff.ephemeris.heliocentric_synodic(ME, 'venus', JD, 1.5e8)",
    "ephemeris.barycentric_synodic": "jaxff.ephemeris.barycentric_synodic(ME, 'venus', JD, 1.5e8, MU)",
    # formation/_formations, formation/_metrics
    "Formation": "jaxff.Formation([1e-8], [0.1], [0.2])",
    "equilateral_triangle": "jaxff.equilateral_triangle(1e-8)",
    "square": "jaxff.square(1e-8)",
    "inclined_square": "jaxff.inclined_square(1e-8, 0.1)",
    "uniform_aligned": "jaxff.uniform_aligned([1e-8, 2e-8], 0.1)",
    "successive_pairs": "jaxff.successive_pairs([1e-8, 2e-8], 0.1)",
    "quasi_plane_inclination": "jaxff.quasi_plane_inclination(CHIEF)",
    "design_formation": "jaxff.design_formation(CHIEF, TRI)",
    "formation_metrics": "jaxff.formation_metrics(CHIEF, S, 1e-8, n_samples=8)",
    "formation_drift": "jaxff.formation_drift(CHIEF, S[None], 1e-8, n_periods=1, samples_per_period=8)",
    "formation_plane": "jaxff.formation_plane(REL)",
    "pair_distances": "jaxff.pair_distances(REL)",
    # periodic/_richardson
    "richardson_coefficients": "jaxff.richardson_coefficients(MU, 1)",
    "richardson_halo": "jaxff.richardson_halo(MU, 1, 1e-3)",
    "richardson_lyapunov": "jaxff.richardson_lyapunov(MU, 1, 1e-3)",
    "richardson_orbit": "jaxff.richardson_orbit(MU, 1, 1e-3, X)",
    # perturbations
    "perturbations.DisturbedModel": "jaxff.perturbations.DisturbedModel(JD)",
    "perturbations.disturbed_rhs": "jaxff.perturbations.disturbed_rhs(0.0, S, MODEL)",
    "perturbations.disturbance_accelerations": "jaxff.perturbations.disturbance_accelerations(0.0, S, MODEL)",
    "perturbations.planet_accelerations": "jaxff.perturbations.planet_accelerations(0.0, S, MODEL)",
    "perturbations.keep_halo": "jaxff.perturbations.keep_halo(MODEL, S, 3.06, n_manoeuvres=1)",
    "perturbations.jacobi_band_exit": "jaxff.perturbations.jacobi_band_exit(X, X, 0.5)",
    "perturbations.jacobi_history": "jaxff.perturbations.jacobi_history(TRAJ, MU)",
    "perturbations.srp_pressure": "jaxff.perturbations.srp_pressure(1.5e11)",
    "perturbations.srp_acceleration": "jaxff.perturbations.srp_acceleration(S[:3] * 1.5e11)",
    "perturbations.thesis_cr": "jaxff.perturbations.thesis_cr()",
}

# Public names in the other modules, called the same way.
OTHERS = {
    "formation_offset": "jaxff.formation_offset(1e-8, 0.1, 0.2)",
    "leo.ChiefOrbit": "jaxff.leo.ChiefOrbit(7000.0, 0.001, 1.7, 0.1, 0.2, 0.3)",
    "leo.pco_initial_conditions": "jaxff.leo.pco_initial_conditions(LEO, 1.0, 0.1)",
    "leo.propagate_relative": "jaxff.leo.propagate_relative(LEO, LEO_REL, 0.1)",
    "leo.elements_to_state": "jaxff.leo.elements_to_state(np.array([7000.0, 0.001, 1.7, 0.1, 0.2, 0.3]))",
    "leo.cw_stm": "jaxff.leo.cw_stm(0.001, 10.0)",
    "correct_halo": "jaxff.correct_halo(MU, S, 1.53)",
    "optics": "jaxff.optics(CHIEF, np.array([1e-8, 0.0, 0.0]))",
    "Chief": "jaxff.Chief(S, 3.06)",
    "first_crossing": "jaxff.first_crossing(jaxff.cr3bp_rhs, S, MU, t_max=3.0)",
    "mirror_state": "jaxff.mirror_state(S)",
    "inertial_to_synodic": "jaxff.inertial_to_synodic(S, 0.1)",
    "rotation_z": "jaxff.rotation_z(0.1)",
    "center_of_mass": "jaxff.center_of_mass(Y3, np.ones(3))",
    "three_body_rhs": "jaxff.three_body_rhs(0.0, Y3, (1.0, np.ones(3)))",
    "ephemeris.kepler_eccentric_anomaly": "jaxff.ephemeris.kepler_eccentric_anomaly(0.5, 0.1)",
    "formation.orbital_frame": "jaxff.formation.orbital_frame(S)",
    "ephemeris.EphemerisModel": "jaxff.ephemeris.EphemerisModel(JD)",
    "ephemeris.SynodicEphemerisModel": "jaxff.ephemeris.SynodicEphemerisModel(EM, jaxff.SUN_EARTH_THESIS)",
    "ephemeris.ephemeris_rhs": "jaxff.ephemeris.ephemeris_rhs(0.0, S, EM)",
    "ephemeris.ephemeris_acceleration": "jaxff.ephemeris.ephemeris_acceleration(0.0, S[:3] * 1e6, EM)",
    "ephemeris.ephemeris_synodic_rhs": "jaxff.ephemeris.ephemeris_synodic_rhs(0.0, S, SEM)",
    "ephemeris.synodic_to_icrf": "jaxff.ephemeris.synodic_to_icrf(JD, S, jaxff.SUN_EARTH_THESIS)",
    "ephemeris.icrf_to_synodic": "jaxff.ephemeris.icrf_to_synodic(JD, S * 1e6, jaxff.SUN_EARTH_THESIS)",
    "ephemeris.frame_primaries": "jaxff.ephemeris.frame_primaries(jaxff.EARTH_MOON)",
    "ephemeris.shared_de421": "jaxff.ephemeris.shared_de421()",
    "multiple_shooting": "jaxff.multiple_shooting(jaxff.cr3bp_rhs, np.stack([S, S]), np.array([0.0, 0.1]), MU)",
    "to_ephemeris": "jaxff.to_ephemeris(ORBIT, JD, 1, system=jaxff.SUN_EARTH_THESIS)",
    "perturbations.station_keeping_mc": "jaxff.perturbations.station_keeping_mc(jaxff.cr3bp_rhs, MU, X, np.tile(S, (3, 1)), key=jax.random.PRNGKey(0))",
    "station_keeping_mc": "jaxff.station_keeping_mc(jaxff.cr3bp_rhs, MU, X, np.tile(S, (3, 1)), key=jax.random.PRNGKey(0))",
    "ephemeris.to_ephemeris": "jaxff.ephemeris.to_ephemeris(ORBIT, JD, 1, system=jaxff.SUN_EARTH_THESIS)",
    "export_oem": "jaxff.export_oem((np.array([JD]), S[None]), '/nonexistent/x.oem')",
    "export_formation_oem": "jaxff.export_formation_oem('/nonexistent', CHIEF, S[None], epoch=JD, system=jaxff.SUN_EARTH_THESIS)",
}

# Not entry points: errors, enumerations, result containers (built by a checked solver),
# settings objects, module-level constants' types, and save/load (file I/O; no floats made).
EXEMPT = {
    "ConvergenceError",
    "JaxffInputError",
    "JaxffWarning",
    "Status",
    "SolverResult",
    "Trajectory",
    "RK4",
    "LibrationStability",
    "RichardsonCoefficients",
    "FormationMetrics",
    "FormationStatistics",
    "FormationPlane",
    "FormationDrift",
    "perturbations.SRP",
    "perturbations.HaloKeepingResult",
    "ShootingSolution",
    "perturbations.KeepingErrors",
    "perturbations.TargetPoint",
    "perturbations.StationKeepingMC",
    "KeepingErrors",
    "TargetPoint",
    "StationKeepingMC",
    "EphemerisOrbit",
    "ephemeris.EphemerisOrbit",
    "save",
    "load",
    "load_metadata",
}

OWNED_MODULES = (
    "jaxff._cr3bp",
    "jaxff._libration",
    "jaxff._propagate",
    "jaxff.ephemeris",
    "jaxff.formation._formations",
    "jaxff.formation._metrics",
    "jaxff.periodic._richardson",
    "jaxff.perturbations",
)

SETUP = """
import json, sys
import jax
jax.config.update('jax_enable_x64', True)
import numpy as np
import jaxff
MU = 3.040012519674380e-6
S = np.array([0.991841763696132, 0.0, -0.001543996135220, 0.0, -0.010527737547337, 0.0])
SV = np.concatenate([S, np.eye(6).ravel()])
X = np.linspace(0.0, 1.0, 3)
JD = 2458270.5
REL = np.full((3, 4, 3), 1e-8) * np.arange(1, 4)[:, None, None]
Y3 = np.arange(18.0).reshape(3, 6)
ME = jaxff.ephemeris.MeanElementEphemeris()
DE = jaxff.ephemeris.DE421()
MODEL = jaxff.perturbations.DisturbedModel(JD)
CHIEF = jaxff.Chief(S, 3.06)
TRI = jaxff.equilateral_triangle(1e-8)
TRAJ = jaxff.propagate(jaxff.cr3bp_rhs, S, 0.0, 0.1, MU)
TRAJ = type('R', (), {'ys': np.asarray(TRAJ.ys)})()
LEO = jaxff.leo.ChiefOrbit(7000.0, 0.001, 1.7, 0.1, 0.2, 0.3)
LEO_REL = np.asarray(jaxff.leo.pco_initial_conditions(LEO, 1.0, 0.1))
EM = jaxff.ephemeris.EphemerisModel(JD)
SEM = jaxff.ephemeris.SynodicEphemerisModel(EM, jaxff.SUN_EARTH_THESIS)
ORBIT = type('O', (), {'state0': S, 'period': 3.06})()
jax.config.update('jax_enable_x64', False)
HINT = "jax.config.update('jax_enable_x64', True)"
out = {}
for name, src in json.loads(sys.argv[1]).items():
    try:
        eval(src)
    except RuntimeError as e:
        out[name] = 'x64' if HINT in str(e) else 'RuntimeError: ' + str(e)[:200]
    except Exception as e:
        out[name] = type(e).__name__ + ': ' + str(e)[:200]
    else:
        out[name] = 'no error'
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def outcomes():
    # A subprocess, because conftest enables x64 for this interpreter.
    calls = {**OWNED, **OTHERS}
    res = subprocess.run([sys.executable, "-c", SETUP, json.dumps(calls)], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name", sorted(OWNED))
def test_x64_disabled_raises_clear_error(outcomes, name):
    assert outcomes[name] == "x64", f"{name}: {outcomes[name]}"


@pytest.mark.parametrize("name", sorted(OTHERS))
def test_x64_disabled_raises_clear_error_elsewhere(outcomes, name):
    assert outcomes[name] == "x64", f"{name}: {outcomes[name]}"


def _public_callables():
    out = {}
    for sub in ("", "ephemeris", "formation", "periodic", "perturbations", "leo"):
        mod = jaxff if not sub else getattr(jaxff, sub)
        names = getattr(mod, "__all__", None) or [n for n in dir(mod) if not n.startswith("_")]
        for n in names:
            obj = getattr(mod, n)
            if isinstance(obj, types.ModuleType) or not callable(obj):
                continue
            out.setdefault(id(obj), (f"{sub}.{n}" if sub else n, getattr(obj, "__module__", "") or ""))
    return list(out.values())


def test_every_public_name_is_classified():
    # Every public callable of a module the numerics helper owns has a call above (or is
    # exempt with a reason); a new public function there cannot skip the check silently.
    known = set(OWNED) | set(OTHERS) | EXEMPT
    flat = {k.split(".")[-1] for k in known}
    missing = [
        name
        for name, module in _public_callables()
        if module.startswith(OWNED_MODULES) and name not in known and name.split(".")[-1] not in flat
    ]
    assert not missing, f"public names without an x64 check case: {missing}"


def test_package_import_does_not_enable_x64():
    code = "import jax, jaxff; print(jax.config.jax_enable_x64)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def test_import_before_enabling_x64_keeps_float64_defaults():
    # The default `SRP()` is built at import; built as a jnp array while x64 was still off
    # it would stay float32 for good, and `flow`'s args check would refuse every disturbed
    # model. It is stored as a float64 NumPy array instead.
    code = """
import jax, numpy as np, jaxff
from jaxff._errors import check_precision
jax.config.update('jax_enable_x64', True)
m = jaxff.perturbations.DisturbedModel(2458270.5)
check_precision(m, 'args')  # what flow/propagate run on their args (a disturbed-model solve costs ~30 s to compile)
a = jaxff.perturbations.srp_acceleration(np.array([1.5e11, 0.0, 0.0]))
print(a.dtype, m.srp.area_m2.dtype)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["float64", "float64"]
