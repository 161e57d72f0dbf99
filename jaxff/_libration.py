"""Libration points L1..L5, their linearised modes and stability (thesis 2.3).

Sources: thesis 2.3.1 (Table 2.1 quintics), 2.3.2 (linearisation);
Szebehely, *Theory of Orbits* (1967) ch. 4–5; Koon, Lo, Marsden & Ross,
*Dynamical Systems, the Three-Body Problem and Space Mission Design* (2011) §2.5.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Complex, Float

from ._cr3bp import _grad_u, cr3bp_jacobian
from ._errors import check_mu, check_point, check_x64

__all__ = [
    "libration_points",
    "libration_eigenvalues",
    "collinear_gamma",
    "collinear_eigenvalues_closed_form",
    "collinear_quintic_coefficients",
    "libration_stability",
    "LibrationStability",
    "ROUTH_MU",
]

#: Routh's critical mass ratio: L4/L5 are linearly stable for μ < (1 − √(23/27))/2.
ROUTH_MU = 0.5 * (1.0 - np.sqrt(23.0 / 27.0))


def _collinear_force(x, mu):
    # ∂U/∂x on the x axis (thesis eq. 2-75 with y = z = 0); strictly increasing on
    # each of the three intervals, since its derivative is 1 + 2(1−μ)/r₁³ + 2μ/r₂³.
    return _grad_u(x, 0.0, 0.0, mu)[0]


def _solve_collinear(mu, lo, hi):
    # Bisection (robust: the function is monotone on the bracket), then two Newton
    # polishing steps. 90 halvings of a bracket ≤ 2 wide reach below float64 spacing.
    def body(_, bracket):
        a, b = bracket
        m = 0.5 * (a + b)
        fm = _collinear_force(m, mu)
        return jnp.where(fm > 0, a, m), jnp.where(fm > 0, m, b)

    a, b = jax.lax.fori_loop(0, 90, body, (lo, hi))
    x = 0.5 * (a + b)
    df = jax.grad(_collinear_force)
    for _ in range(2):
        x = jnp.clip(x - _collinear_force(x, mu) / df(x, mu), a, b)
    return x


@jax.jit
def _libration_points(mu):
    eps = 1e-15
    x1 = _solve_collinear(mu, -mu + eps, 1.0 - mu - eps)
    x2 = _solve_collinear(mu, 1.0 - mu + eps, 3.0)
    x3 = _solve_collinear(mu, -3.0, -mu - eps)
    h = jnp.sqrt(3.0) / 2.0
    zero = jnp.zeros_like(mu)
    return jnp.array(
        [
            [x1, zero, zero],
            [x2, zero, zero],
            [x3, zero, zero],
            [0.5 - mu, h + zero, zero],
            [0.5 - mu, -h + zero, zero],
        ]
    )


def libration_points(mu: ArrayLike) -> Float[Array, "5 3"]:
    """Positions of L1..L5 in the barycentric synodic frame (thesis 2.3.1, Table 2.2).

    The collinear points are the roots of ∂U/∂x = 0 on the x axis (equivalently the
    quintics of thesis Table 2.1; see `collinear_quintic_coefficients`), found by
    bracketed bisection and Newton polishing, accurate to float64 rounding.
    L1 lies between the primaries, L2 beyond the smaller one, L3 beyond the larger;
    L4/L5 are the equilateral points (½ − μ, ±√3/2, 0).

    **Arguments:** `mu`, the mass ratio in (0, 0.5].

    **Returns:** array `(5, 3)`, rows L1..L5, nondimensional.
    """
    check_x64()
    check_mu(mu)
    return _libration_points(jnp.asarray(mu, dtype=float))


def collinear_quintic_coefficients(mu: float, point: int) -> np.ndarray:
    """Coefficients [a5, …, a0] of the thesis's Table 2.1 quintic in x for L1/L2/L3.

    The real root in the point's interval is the libration point's x (eq. 2-76/2-77).
    Provided to cross-check `libration_points`; NumPy, not JAX.
    """
    check_mu(mu)
    p = check_point(point)
    if p > 3:
        raise ValueError("the Table 2.1 quintics exist only for the collinear points 1..3")
    m = float(mu)
    n = 1.0 - m
    a5, a4, a3 = 1.0, 2.0 * (2.0 * m - 1.0), n**2 - 4.0 * m * n + m**2
    base2 = 2.0 * m * n * (1.0 - 2.0 * m)
    a2 = {1: base2 - 1.0 + 2.0 * m, 2: base2 - 1.0, 3: base2 + 1.0}[p]
    a1 = {
        1: m**2 * n**2 + 2.0 * (m**2 + n**2),
        2: m**2 * n**2 + 2.0 * (-(m**2) + n**2),
        3: m**2 * n**2 + 2.0 * (m**2 - n**2),
    }[p]
    a0 = {1: -(n**3) + m**3, 2: -(n**3) - m**3, 3: n**3 + m**3}[p]
    return np.array([a5, a4, a3, a2, a1, a0])


def collinear_gamma(mu: ArrayLike, point: int) -> Array:
    """γ = (1−μ)/|x+μ|³ + μ/|x−1+μ|³ at a collinear point (thesis eq. 2-88, corrected).

    The thesis wrote the cubes without absolute values, which gives γ < 0 at L1
    and L3 (Table 2.3); the distances r₁, r₂ are positive, so γ > 1 always.
    """
    p = check_point(point)
    if p > 3:
        raise ValueError("collinear_gamma is defined for points 1..3 only")
    x, mu = libration_points(mu)[p - 1, 0], jnp.asarray(mu)
    return (1.0 - mu) / jnp.abs(x + mu) ** 3 + mu / jnp.abs(x - 1.0 + mu) ** 3


def _sort_pairs(eigs: np.ndarray) -> np.ndarray:
    # Order: real pairs by decreasing modulus, then imaginary pairs by decreasing
    # modulus; each pair as (+, −). Values within 1e-9 relative of the axis snap.
    eigs = np.asarray(eigs, dtype=complex)
    scale = max(np.max(np.abs(eigs)), 1e-300)
    real = sorted([e.real for e in eigs if abs(e.imag) <= 1e-9 * scale and e.real > 0], reverse=True)
    imag = sorted([e.imag for e in eigs if abs(e.real) <= 1e-9 * scale and e.imag > 0], reverse=True)
    out = []
    for r in real:
        out += [r + 0j, -r + 0j]
    for i in imag:
        out += [1j * i, -1j * i]
    if len(out) != 6:  # complex quartet (μ above Routh's value at L4/L5): keep as is
        return eigs[np.lexsort((-np.imag(eigs), -np.real(eigs)))]
    return np.array(out)


def libration_eigenvalues(mu: ArrayLike, point: int) -> Complex[Array, "6"]:
    """Eigenvalues of the CR3BP flow linearised at L`point` (thesis 2.3.2).

    An eigen-solve of the autodiff Jacobian A = ∂f/∂X at the equilibrium. Ordered as
    the thesis's tables: real pairs first (largest first), then imaginary pairs,
    each as (+λ, −λ).

    **Arguments:**

    - `mu`: mass ratio in (0, 0.5].
    - `point`: 1..5.

    **Returns:** complex array `(6,)`.
    """
    p = check_point(point)
    pos = libration_points(mu)[p - 1]
    state = jnp.concatenate([pos, jnp.zeros(3)])
    a = np.asarray(cr3bp_jacobian(state, mu))
    return jnp.asarray(_sort_pairs(np.linalg.eigvals(a)))


def collinear_eigenvalues_closed_form(mu: ArrayLike, point: int) -> Complex[Array, "6"]:
    """Closed-form eigenvalues at a collinear point (thesis eq. 2-90 to 2-93, corrected).

    With γ from `collinear_gamma`: the characteristic polynomial factors as
    (λ² + γ)(λ⁴ + (2 − γ)λ² + (1 + 2γ)(1 − γ)) = 0, so

    - λ² = −γ (out-of-plane oscillation),
    - λ² = (γ − 2)/2 ± √(γ(9γ − 8))/2 (one saddle, one in-plane oscillation).

    **Returns:** `[+λ_s, −λ_s, +iω_xy, −iω_xy, +iω_z, −iω_z]`.
    """
    g = collinear_gamma(mu, point)
    disc = jnp.sqrt(g * (9.0 * g - 8.0))
    lam_s = jnp.sqrt((g - 2.0) / 2.0 + disc / 2.0)
    w_xy = jnp.sqrt(-((g - 2.0) / 2.0 - disc / 2.0))
    w_z = jnp.sqrt(g)
    return jnp.array([lam_s, -lam_s, 1j * w_xy, -1j * w_xy, 1j * w_z, -1j * w_z])


class LibrationStability(eqx.Module):
    """Linear stability of one libration point.

    **Fields:** `point` (1..5), `eigenvalues` `(6,)`, `stable` (all eigenvalues on the
    imaginary axis), `kind` (e.g. "saddle x center x center").
    """

    point: int = eqx.field(static=True)
    eigenvalues: Array
    stable: bool = eqx.field(static=True)
    kind: str = eqx.field(static=True)


def libration_stability(mu: ArrayLike, point: int) -> LibrationStability:
    """Classify L`point` as in thesis Tables 2.3/2.4.

    The collinear points are always of type saddle × center × center (unstable);
    L4/L5 are linearly stable iff μ < `ROUTH_MU` ≈ 0.03852 (Routh's criterion).
    """
    p = check_point(point)
    eigs = np.asarray(libration_eigenvalues(mu, p))
    scale = np.max(np.abs(eigs))
    n_real = int(np.sum(np.abs(np.real(eigs)) > 1e-9 * scale))
    n_center = int(np.sum(np.abs(np.real(eigs)) <= 1e-9 * scale)) // 2
    if n_real == 0:
        kind = " x ".join(["center"] * 3)
    elif n_real == 2:
        kind = " x ".join(["saddle"] + ["center"] * n_center)
    else:
        kind = "complex saddle" + " x center" * n_center
    return LibrationStability(point=p, eigenvalues=jnp.asarray(eigs), stable=n_real == 0, kind=kind)
