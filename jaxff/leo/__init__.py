"""LEO formation flight (thesis ch 6–9, App B–F). Units: km, km/s, s, radians.

Follow a design in this order: `ChiefOrbit` (the chief's elements; Table 8.1 is
`ChiefOrbit.from_degrees(7092, 0, 70, 45, 0, 0)`) → an initial relative state from
`pco_initial_conditions`, `grom_initial_conditions`, `energy_matching` or `optics`
(OPTICs, with the rank problem handled) → `propagate_relative` (the two-absolute-orbit
reference, or the thesis's EOM) → `formation_keeping` (App F ΔV budgets). Relative
states are in the chief's LVLH frame: x radial, y along-track, z cross-track.
"""

from ._design import LEODesign as LEODesign
from ._design import cw_propagate as cw_propagate
from ._design import cw_stm as cw_stm
from ._design import cw_velocity_guess as cw_velocity_guess
from ._design import energy_matching as energy_matching
from ._design import grom_elements as grom_elements
from ._design import grom_initial_conditions as grom_initial_conditions
from ._design import optics as optics
from ._design import pco_elements as pco_elements
from ._design import pco_initial_conditions as pco_initial_conditions
from ._design import relative_state_from_elements as relative_state_from_elements
from ._dynamics import LEO_INTEGRATOR as LEO_INTEGRATOR
from ._dynamics import RelativeTrajectory as RelativeTrajectory
from ._dynamics import eci_rhs as eci_rhs
from ._dynamics import j2_acceleration as j2_acceleration
from ._dynamics import j2_gradient_lvlh as j2_gradient_lvlh
from ._dynamics import mean_element_rates as mean_element_rates
from ._dynamics import mean_elements as mean_elements
from ._dynamics import mean_state as mean_state
from ._dynamics import propagate_chief as propagate_chief
from ._dynamics import propagate_relative as propagate_relative
from ._dynamics import relative_eci_rhs as relative_eci_rhs
from ._dynamics import thesis_relative_rhs as thesis_relative_rhs
from ._elements import J2_EARTH as J2_EARTH
from ._elements import J2_THESIS as J2_THESIS
from ._elements import MU_EARTH as MU_EARTH
from ._elements import OMEGA_EARTH as OMEGA_EARTH
from ._elements import R_EARTH as R_EARTH
from ._elements import ChiefOrbit as ChiefOrbit
from ._elements import deputy_elements as deputy_elements
from ._elements import eci_to_ecef as eci_to_ecef
from ._elements import eci_to_lvlh as eci_to_lvlh
from ._elements import elements_to_state as elements_to_state
from ._elements import kepler_eccentric_anomaly as kepler_eccentric_anomaly
from ._elements import lvlh_frame as lvlh_frame
from ._elements import lvlh_rate as lvlh_rate
from ._elements import lvlh_to_eci as lvlh_to_eci
from ._elements import perifocal_to_eci as perifocal_to_eci
from ._elements import state_to_elements as state_to_elements
from ._keeping import LEOKeepingResult as LEOKeepingResult
from ._keeping import energy_matching_dv as energy_matching_dv
from ._keeping import formation_keeping as formation_keeping


def _register() -> None:
    # Savable with jaxff.save / jaxff.load (registered here, not at the class definitions).
    from .._io import register_result

    for t in (LEODesign, RelativeTrajectory, LEOKeepingResult):
        register_result(t)


_register()
