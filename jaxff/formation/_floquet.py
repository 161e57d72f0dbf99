"""Floquet modes of the chief's monodromy matrix (Barden & Howell 1998; Howell & Marchand 2005).

Over one period the chief's state transition matrix M = Φ(t₀ + T, t₀) (the monodromy of a
periodic chief) maps a deputy's relative state δx(t₀) to δx(t₀ + T) to first order. A halo's
M is symplectic, so its eigenvalues come in reciprocal pairs (thesis 3.2.3.2):

- the hyperbolic pair λ_u > 1 (unstable: 1 535 for the thesis's L1 chief), λ_s = 1/λ_u;
- the periodic pair at 1: the flow direction f(X₀) (a deputy displaced along the chief's own
  orbit) and a generalised eigenvector g with (M − I) g = f(X₀)/|f(X₀)| (a Jordan block: a
  neighbouring orbit of another period, which drifts along track linearly in time);
- the centre pair e^{±iν} on the unit circle: a rotation by ν per period in the plane of the
  real and imaginary parts of its eigenvector, the linearisation of the quasi-halo tori.

In the real basis B = [e_u, e_s, e_f, g, Re v_c, Im v_c] (columns) M is block diagonal,

    B⁻¹ M B = diag(λ_u, λ_s, [[1, 1], [0, 1]], [[cos ν, sin ν], [−sin ν, cos ν]]),

and the rows of B⁻¹ (`dual`) give a relative state's modal coordinates c = B⁻¹ δx: c[0] is its
unstable component (the left eigenvector w_u, normalised w_u·e_u = 1). A deputy with c[0] = 0
does not leave the chief at the rate λ_u per period (Barden & Howell 1998, "Fundamental motions
near collinear libration points and their transitions", J. Astronaut. Sci. 46(4); Howell &
Marchand 2005, "Natural and non-natural spacecraft formations near the L1 and L2 libration
points in the Sun–Earth/Moon ephemeris system", Dyn. Syst. 20(1)).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, check_x64
from ._optics import Chief

__all__ = ["FloquetModes", "floquet_modes"]

#: Names of the six modal coordinates, in the order of `FloquetModes.basis`' columns.
MODE_NAMES = ("unstable", "stable", "flow", "period", "centre_re", "centre_im")


class FloquetModes(eqx.Module):
    """The chief's one-period Floquet modes (`floquet_modes`). CR3BP units: nondimensional,
    synodic; the relative state is δx = X_deputy − X_chief at the chief's `t0`.

    **Fields:**

    - `monodromy` `(6, 6)`: M = Φ(t₀ + T, t₀).
    - `eigenvalues` `(6,)` complex: λ_u, λ_s, the two of the periodic pair, e^{iν}, e^{−iν}.
    - `basis` `(6, 6)` real: columns e_u, e_s (unit eigenvectors), e_f = f(X₀)/|f(X₀)|,
      g ((M − I) g = e_f, in the periodic pair's invariant plane, minimum norm), Re v_c, Im v_c
      (v_c the unit eigenvector of e^{iν}, its phase chosen so that Re v_c ⊥ Im v_c).
    - `dual` `(6, 6)`: B⁻¹; `dual @ δx` are the modal coordinates (`MODE_NAMES` order).
    - `block` `(6, 6)`: B⁻¹ M B as computed (block diagonal to rounding: the check of the
      decomposition).
    - `rotation`: ν = arg e^{iν} ∈ (0, π), radians per period; NaN when the second pair is
      not on the unit circle (a chief past a bifurcation: then `eigenvalues[4:]` are that
      pair and `basis[:, 4:]` its real eigenvectors).
    - `unstable_growth`: |λ_u|, the factor by which the unstable coordinate grows per period.
    - `period`, `t0`: the chief's (nondimensional).
    """

    monodromy: Float[Array, "6 6"]
    eigenvalues: Array
    basis: Float[Array, "6 6"]
    dual: Float[Array, "6 6"]
    block: Float[Array, "6 6"]
    rotation: Array
    unstable_growth: Array
    period: Array
    t0: Array

    @property
    def unstable_left(self) -> Float[Array, "6"]:
        """w_u (row of `dual`): w_u·δx is a relative state's unstable component."""
        return self.dual[0]

    def coordinates(self, rel_state: Float[ArrayLike, "... 6"]) -> Float[Array, "... 6"]:
        """Modal coordinates B⁻¹ δx of relative states (deputy − chief), `MODE_NAMES` order."""
        return jnp.asarray(rel_state, dtype=float) @ self.dual.T


def _unit(v):
    return v / np.linalg.norm(v)


def floquet_modes(chief) -> FloquetModes:
    """The Floquet modes of a chief's monodromy matrix (module docstring; Barden & Howell
    1998, Howell & Marchand 2005).

    **Arguments:** `chief`: a `Chief` (its `stm` is used when attached, else computed by
    `jax.jacfwd` through its `integrator`) or a CR3BP `PeriodicOrbit`. For a chief that is
    not periodic (one revolution of an ephemeris quasi-halo, `EphemerisOrbit.chief`) M is
    its one-revolution transition matrix and the "periodic pair" the two eigenvalues nearest
    1; the unstable coordinate is as meaningful as for a periodic chief.

    **Returns:** `FloquetModes`. Raises `JaxffInputError` when M is not finite or has no
    eigenvalue of modulus > 1 + 1e-6 (no unstable mode: not a halo or Lyapunov orbit).
    """
    check_x64()
    if not isinstance(chief, Chief):
        chief = Chief.from_orbit(chief)
    if chief.stm is None:
        chief = chief.with_stm()
    m = np.asarray(chief.stm, dtype=float)
    if not np.all(np.isfinite(m)):
        raise JaxffInputError("the chief's monodromy matrix is not finite: its period's integration failed")
    lam, vec = np.linalg.eig(m)
    iu = int(np.argmax(np.abs(lam)))
    if not abs(lam[iu]) > 1 + 1e-6:
        raise JaxffInputError(f"the chief's monodromy has no unstable eigenvalue (largest |λ| = {abs(lam[iu]):.6g})")
    rest = [k for k in range(6) if k != iu]
    is_ = min(rest, key=lambda k: abs(lam[k] - 1 / lam[iu]))
    rest.remove(is_)
    periodic = sorted(rest, key=lambda k: abs(lam[k] - 1))[:2]
    centre = [k for k in rest if k not in periodic]
    e_u, e_s = _unit(np.real(vec[:, iu])), _unit(np.real(vec[:, is_]))
    lam_c = lam[centre]
    on_circle = abs(abs(lam_c[0]) - 1) < 1e-6 and abs(np.imag(lam_c[0])) > 1e-12
    if on_circle:
        k = centre[int(np.argmax(np.imag(lam_c)))]
        v = vec[:, k]
        # Phase making Re v ⊥ Im v (the principal axes of the eigen-ellipse): v ← v e^{iφ}.
        a, b = np.real(v), np.imag(v)
        phi = 0.5 * np.arctan2(-2 * a @ b, a @ a - b @ b)
        v = v * np.exp(1j * phi)
        v = v / np.linalg.norm(v)
        c1, c2 = np.real(v), np.imag(v)
        lam_c = np.array([lam[k], np.conj(lam[k])])
        rotation = float(np.angle(lam[k]))
    else:
        c1, c2 = _unit(np.real(vec[:, centre[0]])), _unit(np.real(vec[:, centre[1]]))
        rotation = float("nan")
    # The periodic pair's invariant plane: the oblique projector along the other four modes,
    # P = I − Σ v_k w_kᵀ over them (w_k their left eigenvectors, w_k·v_k = 1; well defined,
    # unlike the periodic pair's own nearly parallel eigenvectors of a Jordan block).
    lam_left, vec_left = np.linalg.eig(m.T)
    p_per = np.eye(6, dtype=complex)
    for k in (iu, is_, *centre):
        w = vec_left[:, int(np.argmin(np.abs(lam_left - lam[k])))]
        p_per -= np.outer(vec[:, k], w) / (w @ vec[:, k])
    p_per = np.real(p_per)
    f = np.asarray(chief.vector_field(chief.t0, chief.state0, chief.args), dtype=float)
    e_f = _unit(p_per @ f)
    g = np.linalg.lstsq((m - np.eye(6)) @ p_per, e_f, rcond=None)[0]
    g = p_per @ g
    g = g - (g @ e_f) * e_f  # the minimum-norm choice (g is defined up to multiples of e_f)
    basis = np.stack([e_u, e_s, e_f, g, c1, c2], axis=1)
    if not np.all(np.isfinite(basis)) or np.linalg.cond(basis) > 1e12:
        raise JaxffInputError("the chief's Floquet basis is singular: its monodromy's modes are not separable")
    dual = np.linalg.inv(basis)
    eig = np.array([lam[iu], lam[is_], lam[periodic[0]], lam[periodic[1]], lam_c[0], lam_c[1]])
    return FloquetModes(
        monodromy=jnp.asarray(m),
        eigenvalues=jnp.asarray(eig),
        basis=jnp.asarray(basis),
        dual=jnp.asarray(dual),
        block=jnp.asarray(dual @ m @ basis),
        rotation=jnp.asarray(rotation),
        unstable_growth=jnp.asarray(abs(lam[iu])),
        period=chief.period,
        t0=chief.t0,
    )
