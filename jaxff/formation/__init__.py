"""Formation flight near L1/L2 (thesis ch 4–5): offsets, OPTICs, metrics, α×β scans."""

from ._optics import Chief as Chief
from ._optics import FormationDesign as FormationDesign
from ._optics import formation_offset as formation_offset
from ._optics import optics as optics
from ._scan import FormationMetrics as FormationMetrics
from ._scan import FormationScan as FormationScan
from ._scan import formation_metrics as formation_metrics
from ._scan import formation_scan as formation_scan
from ._relative import from_orbital as from_orbital
from ._relative import orbital_frame as orbital_frame
from ._relative import orbital_frame_rates as orbital_frame_rates
from ._relative import relative_rhs as relative_rhs
from ._relative import to_orbital as to_orbital
