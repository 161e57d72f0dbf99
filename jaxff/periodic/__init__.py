"""Periodic orbits of the CR3BP (thesis 3.2): differential correction and stability."""

from ._correct import PeriodicOrbit as PeriodicOrbit
from ._correct import correct_halo as correct_halo
from ._stability import monodromy as monodromy
from ._stability import monodromy_eigenvalues as monodromy_eigenvalues
from ._stability import stability_indices as stability_indices
