"""jaxff — differentiable astrodynamics for spacecraft formation flight, in JAX.

The package never enables 64-bit floats itself; add

    import jax
    jax.config.update("jax_enable_x64", True)

before using it (every solver raises a clear error otherwise).
"""

__version__ = "0.1.0"

from . import ephemeris as ephemeris  # noqa: E402  (jaxff.ephemeris.julian_date, DE421, …)
from . import leo as leo  # noqa: E402  (jaxff.leo.ChiefOrbit, jaxff.leo.optics, …)
from . import perturbations as perturbations  # noqa: E402
from ._cache import cache_folder as cache_folder
from ._cache import enable_compilation_cache as enable_compilation_cache
from ._cr3bp import cr3bp_inertial_rhs as cr3bp_inertial_rhs
from ._cr3bp import cr3bp_jacobian as cr3bp_jacobian
from ._cr3bp import cr3bp_rhs as cr3bp_rhs
from ._cr3bp import cr3bp_rhs_centered as cr3bp_rhs_centered
from ._cr3bp import cr3bp_rhs_dimensional as cr3bp_rhs_dimensional
from ._cr3bp import effective_potential as effective_potential
from ._cr3bp import force_map as force_map
from ._cr3bp import hill_region as hill_region
from ._cr3bp import jacobi_constant as jacobi_constant
from ._cr3bp import zero_velocity_function as zero_velocity_function
from ._errors import ConvergenceError as ConvergenceError
from ._errors import JaxffInputError as JaxffInputError
from ._errors import JaxffWarning as JaxffWarning
from ._frames import inertial_to_synodic as inertial_to_synodic
from ._frames import rotation_z as rotation_z
from ._frames import synodic_to_inertial as synodic_to_inertial
from ._libration import ROUTH_MU as ROUTH_MU
from ._libration import LibrationStability as LibrationStability
from ._libration import (
    collinear_eigenvalues_closed_form as collinear_eigenvalues_closed_form,
)
from ._libration import collinear_gamma as collinear_gamma
from ._libration import collinear_quintic_coefficients as collinear_quintic_coefficients
from ._libration import libration_eigenvalues as libration_eigenvalues
from ._libration import libration_points as libration_points
from ._libration import libration_stability as libration_stability
from ._nbody import ThreeBodyCase as ThreeBodyCase
from ._nbody import ThreeBodyIntegrals as ThreeBodyIntegrals
from ._nbody import center_of_mass as center_of_mass
from ._nbody import equal_masses_case as equal_masses_case
from ._nbody import inertial_to_rotating as inertial_to_rotating
from ._nbody import integrals_of_motion as integrals_of_motion
from ._nbody import rotating_to_inertial as rotating_to_inertial
from ._nbody import sun_bary_satellite_case as sun_bary_satellite_case
from ._nbody import three_body_rhs as three_body_rhs
from ._nbody import three_body_rotating_rhs as three_body_rotating_rhs
from ._nbody import to_center_of_mass_frame as to_center_of_mass_frame
from ._oem import OEM_CENTERS as OEM_CENTERS  # noqa: E402
from ._oem import OEM_FRAMES as OEM_FRAMES  # noqa: E402
from ._oem import export_formation_oem as export_formation_oem  # noqa: E402
from ._oem import export_oem as export_oem  # noqa: E402
from ._persist import FORMAT_VERSION as FORMAT_VERSION
from ._persist import load as load
from ._persist import load_metadata as load_metadata
from ._persist import save as save
from ._propagate import RK4 as RK4
from ._propagate import Integrator as Integrator
from ._propagate import Trajectory as Trajectory
from ._propagate import flow as flow
from ._propagate import flow_stm as flow_stm
from ._propagate import flow_stm_variational as flow_stm_variational
from ._propagate import propagate as propagate
from ._propagate import variational_rhs as variational_rhs
from ._root import Newton as Newton
from ._root import RootSolution as RootSolution
from ._root import newton_solve as newton_solve
from ._sections import Crossing as Crossing
from ._sections import SectionCrossings as SectionCrossings
from ._sections import first_crossing as first_crossing
from ._sections import poincare_map as poincare_map
from ._sections import section_crossings as section_crossings
from ._shooting import ShootingSolution as ShootingSolution
from ._shooting import multiple_shooting as multiple_shooting
from ._solution import SolverResult as SolverResult
from ._status import Status as Status
from ._symmetry import mirror_state as mirror_state
from ._symmetry import symmetric_pair as symmetric_pair
from ._systems import CR3BP as CR3BP
from ._systems import EARTH_MOON as EARTH_MOON
from ._systems import G_THESIS as G_THESIS
from ._systems import JUPITER_EUROPA as JUPITER_EUROPA
from ._systems import PRESETS as PRESETS
from ._systems import RADIUS_KM as RADIUS_KM
from ._systems import SATURN_TITAN as SATURN_TITAN
from ._systems import SUN_EARTH_THESIS as SUN_EARTH_THESIS
from ._systems import SUN_MARS as SUN_MARS
from ._systems import system_preset as system_preset
from .ephemeris._transition import EphemerisOrbit as EphemerisOrbit  # noqa: E402
from .ephemeris._transition import to_ephemeris as to_ephemeris  # noqa: E402
from .formation import AlphaOptimisation as AlphaOptimisation
from .formation import Chief as Chief
from .formation import FloquetModes as FloquetModes
from .formation import Formation as Formation
from .formation import FormationDesign as FormationDesign
from .formation import FormationDrift as FormationDrift
from .formation import FormationKeeping as FormationKeeping
from .formation import FormationMetrics as FormationMetrics
from .formation import FormationPlane as FormationPlane
from .formation import FormationScan as FormationScan
from .formation import FormationSweep as FormationSweep
from .formation import QuasiHaloTorus as QuasiHaloTorus
from .formation import design_formation as design_formation
from .formation import encke_rhs as encke_rhs
from .formation import equilateral_triangle as equilateral_triangle
from .formation import floquet_deputy as floquet_deputy
from .formation import floquet_modes as floquet_modes
from .formation import floquet_motion as floquet_motion
from .formation import formation_drift as formation_drift
from .formation import formation_gradient as formation_gradient
from .formation import formation_metrics as formation_metrics
from .formation import formation_objective as formation_objective
from .formation import formation_offset as formation_offset
from .formation import formation_plane as formation_plane
from .formation import formation_scan as formation_scan
from .formation import formation_sweep as formation_sweep
from .formation import inclined_square as inclined_square
from .formation import initialize_distributed as initialize_distributed
from .formation import keep_formation as keep_formation
from .formation import optics as optics
from .formation import optimise_alpha as optimise_alpha
from .formation import pair_distances as pair_distances
from .formation import quasi_halo_torus as quasi_halo_torus
from .formation import quasi_plane_inclination as quasi_plane_inclination
from .formation import square as square
from .formation import successive_pairs as successive_pairs
from .formation import torus_family as torus_family
from .formation import torus_states as torus_states
from .formation import uniform_aligned as uniform_aligned
from .periodic import Bifurcation as Bifurcation
from .periodic import FamilyContinuation as FamilyContinuation
from .periodic import FamilyProperties as FamilyProperties
from .periodic import Manifold as Manifold
from .periodic import OrbitFamily as OrbitFamily
from .periodic import PeriodicOrbit as PeriodicOrbit
from .periodic import RichardsonCoefficients as RichardsonCoefficients
from .periodic import branch_orbit as branch_orbit
from .periodic import catalogue_family as catalogue_family
from .periodic import continue_arclength as continue_arclength
from .periodic import continue_family as continue_family
from .periodic import continue_natural as continue_natural
from .periodic import correct_halo as correct_halo
from .periodic import correct_halo_crossing as correct_halo_crossing
from .periodic import correct_lyapunov as correct_lyapunov
from .periodic import correct_periodic as correct_periodic
from .periodic import correct_symmetric as correct_symmetric
from .periodic import family_properties as family_properties
from .periodic import find_bifurcations as find_bifurcations
from .periodic import halo_family_richardson as halo_family_richardson
from .periodic import libration_distance as libration_distance
from .periodic import libration_seed as libration_seed
from .periodic import libration_seed_guess as libration_seed_guess
from .periodic import manifold as manifold
from .periodic import monodromy as monodromy
from .periodic import monodromy_eigenvalues as monodromy_eigenvalues
from .periodic import orbit_symmetry as orbit_symmetry
from .periodic import reduced_stability_indices as reduced_stability_indices
from .periodic import richardson_coefficients as richardson_coefficients
from .periodic import richardson_halo as richardson_halo
from .periodic import richardson_lyapunov as richardson_lyapunov
from .periodic import richardson_orbit as richardson_orbit
from .periodic import secondary_seed as secondary_seed
from .periodic import secondary_seed_guess as secondary_seed_guess
from .periodic import stability_indices as stability_indices
from .periodic._catalogue import FAMILIES as FAMILIES
from .periodic._continuation import STOP_REASONS as STOP_REASONS
from .perturbations import KeepingErrors as KeepingErrors  # noqa: E402
from .perturbations import StationKeepingMC as StationKeepingMC  # noqa: E402
from .perturbations import TargetPoint as TargetPoint  # noqa: E402
from .perturbations import station_keeping_mc as station_keeping_mc  # noqa: E402
