"""Libration points L1..L5, their linearised modes and stability (thesis 2.3).

Sources: thesis 2.3.1 (Table 2.1 quintics), 2.3.2 (linearisation);
Szebehely, *Theory of Orbits* (1967) ch. 4–5; Koon, Lo, Marsden & Ross,
*Dynamical Systems, the Three-Body Problem and Space Mission Design* (2011) §2.5.
"""

from __future__ import annotations

import functools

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
    check_x64()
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
    check_x64()
    p = check_point(point)
    if p > 3:
        raise ValueError("collinear_gamma is defined for points 1..3 only")
    x, mu = libration_points(mu)[p - 1, 0], jnp.asarray(mu)
    return (1.0 - mu) / jnp.abs(x + mu) ** 3 + mu / jnp.abs(x - 1.0 + mu) ** 3


def _lambda_squared(mu, p: int):
    """λ² of the three mode pairs at L`p`: `(s_z, s_a, s_b)`, complex.

    At an equilibrium in the plane z = 0 the linearised flow (thesis eq. 2-80) has
    A = [[0, I], [H, 2J]] with H the Hessian of the effective potential U (H_xz = H_yz = 0)
    and J = [[0, 1, 0], [−1, 0, 0], [0, 0, 0]], so its characteristic polynomial factors
    exactly as (λ² − U_zz)(λ⁴ + bλ² + c) with b = 4 − U_xx − U_yy and
    c = U_xx U_yy − U_xy² (Szebehely 1967, §4.5 and §5.5).

    - Collinear points: U_xx, U_yy, U_zz are read from the autodiff Jacobian
      (`cr3bp_jacobian`, rows 3..5, columns 0..2), independently of the γ closed form. At
      L3, U_yy = 1 − k₁ − k₂ (k_i = m_i/r_i³) is a difference of nearly equal numbers
      (= −7μ/8 + O(μ²)); it is taken from the equilibrium condition instead,
      U_yy = (μ k₁ − (1−μ) k₂)/x, which is accurate to rounding for any μ, so the weak
      saddle λ ≈ ±√(21μ/8) keeps its sign down to μ = 1e-16.
    - L4/L5: b = 1, c = 27μ(1−μ)/4, U_zz = −1 in closed form (Szebehely §5.5): from the
      Jacobian, c would be the difference 27/16 − 27/16 (1 − 2μ)², lost to rounding below
      μ ≈ 1e-15 (the slow pair λ ≈ ±i√(27μ/4) would then come out real).

    The roots of s² + bs + c are taken without cancellation (q = −(b + sign(b)√Δ)/2,
    s = q and c/q). jit/vmap-able in `mu`; `p` is static.
    """
    mu = jnp.asarray(mu, dtype=float)
    if p in (4, 5):
        b = jnp.ones_like(mu)
        c = 6.75 * mu * (1.0 - mu)
        s_z = -jnp.ones_like(mu)
    else:
        pos = _libration_points(mu)[p - 1]
        h = cr3bp_jacobian(jnp.concatenate([pos, jnp.zeros(3)]), mu)[3:, :3]
        uxx, uyy, s_z = h[0, 0], h[1, 1], h[2, 2]
        if p == 3:
            x = pos[0]
            k1 = (1.0 - mu) / jnp.abs(x + mu) ** 3
            k2 = mu / jnp.abs(x - 1.0 + mu) ** 3
            uyy = (mu * k1 - (1.0 - mu) * k2) / x
            s_z = -(k1 + k2)  # U_zz = −k₁ − k₂ exactly
        b = 4.0 - uxx - uyy
        c = uxx * uyy  # U_xy = 0 on the x axis
    disc = (b * b - 4.0 * c).astype(complex)
    root = jnp.sqrt(disc)
    q = -0.5 * (b + jnp.where(b >= 0, 1.0, -1.0) * root)
    return s_z.astype(complex), q, c / q


def _pair(s):
    """(+λ, −λ) with λ² = s: +λ the root with a positive real part, or +iω for s < 0."""
    s = jnp.asarray(s, dtype=complex)
    on_axis = (jnp.imag(s) == 0) & (jnp.real(s) <= 0)
    lam = jnp.where(on_axis, 1j * jnp.sqrt(jnp.maximum(-jnp.real(s), 0.0)), jnp.sqrt(s))
    return jnp.stack([lam, -lam])


@functools.partial(jax.jit, static_argnums=1)
def _eigenvalues(mu, p: int):
    s_z, s_a, s_b = _lambda_squared(mu, p)
    pairs = jnp.stack([_pair(s_z), _pair(s_a), _pair(s_b)])  # (3, 2)
    s = jnp.stack([s_z, s_a, s_b])
    # Real pairs first, then imaginary, each by decreasing modulus (the thesis's tables).
    real_pair = (jnp.imag(s) == 0) & (jnp.real(s) > 0)
    order = jnp.lexsort((-jnp.abs(s), jnp.where(real_pair, 0, 1)))
    sorted_pairs = pairs[order].reshape(6)
    # Complex quartet (L4/L5 above Routh's μ: Δ < 0): ±a ± ib, a, b > 0, ordered by
    # decreasing real part then decreasing imaginary part, the z centre pair between.
    lam = jnp.sqrt(s_a)
    a, bb = jnp.abs(jnp.real(lam)), jnp.abs(jnp.imag(lam))
    wz = _pair(s_z)
    quartet = jnp.stack([a + 1j * bb, a - 1j * bb, wz[0], wz[1], -a + 1j * bb, -a - 1j * bb])
    return jnp.where(jnp.imag(s_a) != 0, quartet, sorted_pairs)


def libration_eigenvalues(mu: ArrayLike, point: int) -> Complex[Array, "6"]:
    """Eigenvalues of the CR3BP flow linearised at L`point` (thesis 2.3.2).

    From the exact factorisation of the characteristic polynomial of A = ∂f/∂X at the
    equilibrium, (λ² − U_zz)(λ⁴ + (4 − U_xx − U_yy)λ² + U_xx U_yy − U_xy²) = 0 (see
    `_lambda_squared`): at L1–L3 with the potential's second derivatives from the autodiff
    Jacobian, at L4/L5 in closed form. No general eigen-solve, so it works under `jit`
    and `vmap` in `mu` (with `point` a Python int: `jax.jit(..., static_argnums=1)`), on
    any backend, and stays accurate for μ down to 1e-16 (an eigen-solve of the 6×6
    Jacobian has errors ~ √ε ≈ 1e-8 in the slow L4/L5 pair, itself only ≈ √(27μ/4)).

    Ordered as the thesis's tables: real pairs first (largest first), then imaginary
    pairs, each as (+λ, −λ); above Routh's μ at L4/L5 the complex quartet
    (a+ib, a−ib, iω_z, −iω_z, −a+ib, −a−ib).

    **Arguments:**

    - `mu`: mass ratio in (0, 0.5].
    - `point`: 1..5 (static).

    **Returns:** complex array `(6,)`, in units of the inverse nondimensional time.
    """
    check_x64()
    p = check_point(point)
    check_mu(mu)
    return _eigenvalues(jnp.asarray(mu, dtype=float), p)


def collinear_eigenvalues_closed_form(mu: ArrayLike, point: int) -> Complex[Array, "6"]:
    """Closed-form eigenvalues at a collinear point (thesis eq. 2-90 to 2-93, corrected).

    With γ from `collinear_gamma`: the characteristic polynomial factors as
    (λ² + γ)(λ⁴ + (2 − γ)λ² + (1 + 2γ)(1 − γ)) = 0, so

    - λ² = −γ (out-of-plane oscillation),
    - λ² = (γ − 2)/2 ± √(γ(9γ − 8))/2 (one saddle, one in-plane oscillation).

    **Returns:** `[+λ_s, −λ_s, +iω_xy, −iω_xy, +iω_z, −iω_z]`.
    """
    check_x64()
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

    An eigenvalue counts as off the imaginary axis when |Re λ| > 1e-9 |λ|: the tolerance is
    relative to the eigenvalue itself, so it scales with √μ for the slow L4/L5 pair
    (|λ| ≈ √(27μ/4)) and for the weak L3 saddle (|λ| ≈ √(21μ/8)); a tolerance relative to
    the largest eigenvalue (≈ 1) would call any pair below 1e-9 a centre, and one from an
    eigen-solve (errors ≈ 1e-8) would call L4 a saddle at μ = 1e-16.
    """
    check_x64()
    p = check_point(point)
    eigs = np.asarray(libration_eigenvalues(mu, p))
    off_axis = np.abs(np.real(eigs)) > 1e-9 * np.abs(eigs)
    n_real = int(np.sum(off_axis))
    n_center = int(np.sum(~off_axis)) // 2
    if n_real == 0:
        kind = " x ".join(["center"] * 3)
    elif n_real == 2:
        kind = " x ".join(["saddle"] + ["center"] * n_center)
    else:
        kind = "complex saddle" + " x center" * n_center
    return LibrationStability(point=p, eigenvalues=jnp.asarray(eigs), stable=n_real == 0, kind=kind)
