"""Formation flight near L1/L2 (thesis ch 4–5).

Follow a design in this order: `Chief` (the halo it flies on) → `formation_offset` /
a `Formation` → `optics` / `design_formation` (deputy velocities) → `formation_metrics`,
`pair_distances`, `formation_plane`, `formation_drift` (what it does) → `formation_scan`
(α×β grids) and `optimise_alpha` (gradients). `relative_rhs` integrates the relative
motion in the chief's orbital frame (4.2).
"""

from ._distributed import initialize_distributed as initialize_distributed
from ._floquet import FloquetModes as FloquetModes
from ._floquet import floquet_deputy as floquet_deputy
from ._floquet import floquet_modes as floquet_modes
from ._floquet import floquet_motion as floquet_motion
from ._formations import Formation as Formation
from ._formations import design_formation as design_formation
from ._formations import equilateral_triangle as equilateral_triangle
from ._formations import inclined_square as inclined_square
from ._formations import quasi_plane_inclination as quasi_plane_inclination
from ._formations import square as square
from ._formations import successive_pairs as successive_pairs
from ._formations import uniform_aligned as uniform_aligned
from ._keeping import FormationKeeping as FormationKeeping
from ._keeping import keep_formation as keep_formation
from ._metrics import FormationDrift as FormationDrift
from ._metrics import FormationMetrics as FormationMetrics
from ._metrics import FormationPlane as FormationPlane
from ._metrics import FormationStatistics as FormationStatistics
from ._metrics import formation_drift as formation_drift
from ._metrics import formation_metrics as formation_metrics
from ._metrics import formation_plane as formation_plane
from ._metrics import pair_distances as pair_distances
from ._optics import Chief as Chief
from ._optics import FormationDesign as FormationDesign
from ._optics import formation_offset as formation_offset
from ._optics import optics as optics
from ._optimise import AlphaOptimisation as AlphaOptimisation
from ._optimise import formation_gradient as formation_gradient
from ._optimise import formation_objective as formation_objective
from ._optimise import optimise_alpha as optimise_alpha
from ._relative import encke_rhs as encke_rhs
from ._relative import from_orbital as from_orbital
from ._relative import orbital_frame as orbital_frame
from ._relative import orbital_frame_rates as orbital_frame_rates
from ._relative import relative_rhs as relative_rhs
from ._relative import to_orbital as to_orbital
from ._scan import FormationScan as FormationScan
from ._scan import formation_scan as formation_scan
from ._sweep import FormationSweep as FormationSweep
from ._sweep import formation_sweep as formation_sweep
from ._torus import QuasiHaloTorus as QuasiHaloTorus
from ._torus import quasi_halo_torus as quasi_halo_torus
from ._torus import torus_family as torus_family
from ._torus import torus_states as torus_states


def _register() -> None:
    # Savable with jaxff.save / jaxff.load (registered here, not at the class definitions).
    from .._io import register_result

    for t in (
        FormationDesign,
        FormationScan,
        FormationSweep,
        FormationMetrics,
        AlphaOptimisation,
        QuasiHaloTorus,
        FormationKeeping,
    ):
        register_result(t)


_register()
