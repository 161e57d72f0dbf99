"""The base of every solver result: what a solve reports besides its answer.

Every result that comes out of a Newton-type solve (a corrected orbit, an OPTICs
design, a LEO design, a continuation member, a keeping burn) stores the same five
fields, always (NaN where a quantity is unknown), so that results can be stacked,
saved and compared alike:

- `converged`: `status == Status.CONVERGED` — the residual met the tolerance *and* every
  independent check the solver makes passed (non-degeneracy, closure);
- `iterations`: Newton steps taken;
- `residual`: the solver's merit at the answer (max-norm of the residual, in the
  residual's units; +inf when not finite);
- `status`: a `jaxff.Status` code, set by the solver;
- `condition`: the 2-norm condition number of the Jacobian at the answer.
"""

import equinox as eqx
from equinox import AbstractVar
from jaxtyping import Array

__all__ = ["SolverResult"]


class SolverResult(eqx.Module):
    """Abstract base of solver results (see the module docstring for the fields)."""

    converged: AbstractVar[Array]
    iterations: AbstractVar[Array]
    residual: AbstractVar[Array]
    status: AbstractVar[Array]
    condition: AbstractVar[Array]
