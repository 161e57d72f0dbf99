"""Third-order analytic halo and Lyapunov orbits (Richardson 1980), used as first guesses.

Source: D. L. Richardson, "Analytic construction of periodic orbits about the
collinear points", *Celestial Mechanics* 22 (1980) 241–253, eq. (2)–(20) and the
coefficient list of its appendix. Implementations disagree on a31, written with
``3 c3 (2 a23 − k b21)`` or ``2 c3 (2 a23 − k b21)``; `docs/periodic.md` shows by
harmonic balance of the third-order equations that ``3 c3`` is right, and
`tests/test_richardson.py` re-derives every second- and third-order x/y coefficient
that way.

Coordinates. Richardson's frame is centred on the libration point, with length unit
γ_L (the distance of the point from the smaller primary) and the synodic axes:
X = x_L + γ_L x, Y = γ_L y, Z = γ_L z. Time is the synodic time (unit 1/ω).
The equations of motion are expanded in Legendre polynomials,

    ẍ − 2ẏ − (1 + 2c₂)x = ∂/∂x Σ_{n≥3} c_n ρⁿ P_n(x/ρ),
    ÿ + 2ẋ + (c₂ − 1)y = ∂/∂y Σ …,     z̈ + c₂ z = ∂/∂z Σ …,

with c_n = (1/γ³)[(±1)ⁿ μ + (−1)ⁿ (1−μ) γⁿ⁺¹/(1∓γ)ⁿ⁺¹] (upper sign L1, lower L2).
"""

from __future__ import annotations

import functools
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._errors import JaxffInputError, JaxffWarning, check_finite_scalar, check_mu, check_x64, is_concrete
from .._libration import libration_points

__all__ = [
    "RichardsonCoefficients",
    "richardson_coefficients",
    "richardson_halo",
    "richardson_lyapunov",
    "richardson_orbit",
]


class RichardsonCoefficients(eqx.Module):
    """Coefficients of Richardson's (1980) third-order halo solution about L1 or L2.

    All are dimensionless (lengths in units of `gamma`). Names follow Richardson.
    """

    gamma: Array  # distance of the libration point from the smaller primary
    x_point: Array  # synodic x of the libration point
    c2: Array
    c3: Array
    c4: Array
    lam: Array  # in-plane frequency λ (eq. 8)
    k: Array
    delta: Array  # Δ = λ² − c₂
    a21: Array
    a22: Array
    a23: Array
    a24: Array
    b21: Array
    b22: Array
    d21: Array
    a31: Array
    a32: Array
    b31: Array
    b32: Array
    d31: Array
    d32: Array
    s1: Array
    s2: Array
    l1: Array
    l2: Array


def _point_index(point) -> int:
    if point not in (1, 2):
        raise JaxffInputError(f"Richardson's expansion is implemented for L1 and L2 (point=1 or 2); got {point!r}")
    return int(point)


def _coefficients(mu, point: int, a31_c3_factor: float = 3.0) -> RichardsonCoefficients:
    xl = libration_points(mu)[point - 1, 0]
    gamma = jnp.abs(xl - (1.0 - mu))
    pm = 1.0 if point == 1 else -1.0

    def c(n):
        # Richardson eq. (8a)/(8b): L1 upper sign, L2 lower sign.
        return (pm**n * mu + (-1.0) ** n * (1.0 - mu) * gamma ** (n + 1) / (1.0 - pm * gamma) ** (n + 1)) / gamma**3

    c2, c3, c4 = c(2), c(3), c(4)
    lam = jnp.sqrt(0.5 * (2.0 - c2 + jnp.sqrt(9.0 * c2**2 - 8.0 * c2)))  # positive root of λ⁴+(c₂−2)λ²−(c₂−1)(1+2c₂)=0
    k = (lam**2 + 1.0 + 2.0 * c2) / (2.0 * lam)
    d1 = 3.0 * lam**2 / k * (k * (6.0 * lam**2 - 1.0) - 2.0 * lam)
    d2 = 8.0 * lam**2 / k * (k * (11.0 * lam**2 - 1.0) - 2.0 * lam)
    a21 = 3.0 * c3 * (k**2 - 2.0) / (4.0 * (1.0 + 2.0 * c2))
    a22 = 3.0 * c3 / (4.0 * (1.0 + 2.0 * c2))
    a23 = -3.0 * c3 * lam / (4.0 * k * d1) * (3.0 * k**3 * lam - 6.0 * k * (k - lam) + 4.0)
    a24 = -3.0 * c3 * lam / (4.0 * k * d1) * (2.0 + 3.0 * k * lam)
    b21 = -3.0 * c3 * lam / (2.0 * d1) * (3.0 * k * lam - 4.0)
    b22 = 3.0 * c3 * lam / d1
    d21 = -c3 / (2.0 * lam**2)
    a31 = -9.0 * lam / (4.0 * d2) * (4.0 * c3 * (k * a23 - b21) + k * c4 * (4.0 + k**2)) + (9.0 * lam**2 + 1.0 - c2) / (
        2.0 * d2
    ) * (a31_c3_factor * c3 * (2.0 * a23 - k * b21) + c4 * (2.0 + 3.0 * k**2))
    a32 = (
        -1.0
        / d2
        * (
            9.0 * lam / 4.0 * (4.0 * c3 * (k * a24 - b22) + k * c4)
            + 1.5 * (9.0 * lam**2 + 1.0 - c2) * (c3 * (k * b22 + d21 - 2.0 * a24) - c4)
        )
    )
    b31 = (
        3.0
        / (8.0 * d2)
        * (
            8.0 * lam * (3.0 * c3 * (k * b21 - 2.0 * a23) - c4 * (2.0 + 3.0 * k**2))
            + (9.0 * lam**2 + 1.0 + 2.0 * c2) * (4.0 * c3 * (k * a23 - b21) + k * c4 * (4.0 + k**2))
        )
    )
    b32 = (
        1.0
        / d2
        * (
            9.0 * lam * (c3 * (k * b22 + d21 - 2.0 * a24) - c4)
            + 3.0 / 8.0 * (9.0 * lam**2 + 1.0 + 2.0 * c2) * (4.0 * c3 * (k * a24 - b22) + k * c4)
        )
    )
    d31 = 3.0 / (64.0 * lam**2) * (4.0 * c3 * a24 + c4)
    d32 = 3.0 / (64.0 * lam**2) * (4.0 * c3 * (a23 - d21) + c4 * (4.0 + k**2))
    den = 2.0 * lam * (lam * (1.0 + k**2) - 2.0 * k)
    s1 = (
        1.5 * c3 * (2.0 * a21 * (k**2 - 2.0) - a23 * (k**2 + 2.0) - 2.0 * k * b21)
        - 3.0 / 8.0 * c4 * (3.0 * k**4 - 8.0 * k**2 + 8.0)
    ) / den
    s2 = (
        1.5 * c3 * (2.0 * a22 * (k**2 - 2.0) + a24 * (k**2 + 2.0) + 2.0 * k * b22 + 5.0 * d21)
        + 3.0 / 8.0 * c4 * (12.0 - k**2)
    ) / den
    a1 = -1.5 * c3 * (2.0 * a21 + a23 + 5.0 * d21) - 3.0 / 8.0 * c4 * (12.0 - k**2)
    a2 = 1.5 * c3 * (a24 - 2.0 * a22) + 9.0 / 8.0 * c4
    l1 = a1 + 2.0 * lam**2 * s1
    l2 = a2 + 2.0 * lam**2 * s2
    return RichardsonCoefficients(
        gamma=gamma,
        x_point=xl,
        c2=c2,
        c3=c3,
        c4=c4,
        lam=lam,
        k=k,
        delta=lam**2 - c2,
        a21=a21,
        a22=a22,
        a23=a23,
        a24=a24,
        b21=b21,
        b22=b22,
        d21=d21,
        a31=a31,
        a32=a32,
        b31=b31,
        b32=b32,
        d31=d31,
        d32=d32,
        s1=s1,
        s2=s2,
        l1=l1,
        l2=l2,
    )


def richardson_coefficients(mu: ArrayLike, point: int) -> RichardsonCoefficients:
    """Richardson's (1980) third-order coefficients for L1 (`point=1`) or L2 (`point=2`).

    **Arguments:**

    - `mu`: mass ratio.
    - `point`: 1 or 2.

    **Returns:** a `RichardsonCoefficients` (dimensionless; lengths in units of γ_L).
    """
    check_x64()
    check_mu(mu)
    return _coefficients(jnp.asarray(mu, dtype=float), _point_index(point))


def _amplitudes(co: RichardsonCoefficients, az_g, ax_g):
    if ax_g is None:
        # Amplitude constraint l₁Ax² + l₂Az² + Δ = 0 (Richardson eq. 18).
        ax2 = -(co.l2 * az_g**2 + co.delta) / co.l1
        ax_g = jnp.sqrt(jnp.maximum(ax2, 0.0))
    return ax_g


def _series(co: RichardsonCoefficients, ax, az, dn, tau1):
    """Richardson eq. (20): position and d/dτ₁ of position, Richardson units."""
    c1, s1_ = jnp.cos(tau1), jnp.sin(tau1)
    c2_, s2_ = jnp.cos(2 * tau1), jnp.sin(2 * tau1)
    c3_, s3_ = jnp.cos(3 * tau1), jnp.sin(3 * tau1)
    x = (
        co.a21 * ax**2
        + co.a22 * az**2
        - ax * c1
        + (co.a23 * ax**2 - co.a24 * az**2) * c2_
        + (co.a31 * ax**3 - co.a32 * ax * az**2) * c3_
    )
    y = co.k * ax * s1_ + (co.b21 * ax**2 - co.b22 * az**2) * s2_ + (co.b31 * ax**3 - co.b32 * ax * az**2) * s3_
    z = dn * az * c1 + dn * co.d21 * ax * az * (c2_ - 3.0) + dn * (co.d32 * az * ax**2 - co.d31 * az**3) * c3_
    dx = ax * s1_ - 2.0 * (co.a23 * ax**2 - co.a24 * az**2) * s2_ - 3.0 * (co.a31 * ax**3 - co.a32 * ax * az**2) * s3_
    dy = (
        co.k * ax * c1
        + 2.0 * (co.b21 * ax**2 - co.b22 * az**2) * c2_
        + 3.0 * (co.b31 * ax**3 - co.b32 * ax * az**2) * c3_
    )
    dz = -dn * az * s1_ - 2.0 * dn * co.d21 * ax * az * s2_ - 3.0 * dn * (co.d32 * az * ax**2 - co.d31 * az**3) * s3_
    return jnp.stack([x, y, z]), jnp.stack([dx, dy, dz])


def _to_synodic(co, pos, dpos_dtau1, rate):
    # With the c_n above, Richardson's axes are the synodic axes at both points:
    # c₃ = γ ∂³U/∂X³ / 6 at L1 and at L2 (checked by autodiff in the tests).
    r = jnp.stack([co.x_point, 0.0, 0.0]) + co.gamma * pos
    v = co.gamma * dpos_dtau1 * rate
    return jnp.concatenate([r, v])


def richardson_orbit(
    mu: ArrayLike,
    point: int,
    az: ArrayLike,
    t: Float[Array, " n"],
    *,
    northern: bool = True,
    ax: ArrayLike | None = None,
) -> Float[Array, "n 6"]:
    """States of Richardson's third-order halo (or, with `az=0` and `ax`, Lyapunov) orbit.

    **Arguments:**

    - `mu`: mass ratio; `point`: 1 or 2.
    - `az`: out-of-plane amplitude A_z, nondimensional (units of the primaries'
      distance). For Sun–Earth, 110 000 km is `az = 110000 / 149597870.66`.
    - `t`: synodic times, nondimensional; t = 0 is the crossing of the x–z plane
      with ẏ of the sign of the linear mode (τ₁ = 0 in Richardson eq. 20).
    - `northern`: the orbit's largest excursion from the x–y plane is towards +z
      (Howell's "northern" halo). At L1 this is Richardson's class I (δₙ = +1), at
      L2 class II (δₙ = −1), because the sign of c₃ — and so of d₂₁ — differs.
    - `ax`: in-plane amplitude A_x, nondimensional; by default it follows from the
      halo amplitude constraint l₁A_x² + l₂A_z² + Δ = 0 (Richardson eq. 18).

    **Returns:** `(n, 6)` synodic barycentric states.
    """
    check_x64()
    check_mu(mu)
    co = _coefficients(jnp.asarray(mu, dtype=float), _point_index(point))
    check_range(co, az, ax, what="richardson_orbit")
    return _orbit(co, jnp.asarray(az, dtype=float), jnp.atleast_1d(jnp.asarray(t, dtype=float)), northern, ax)


def _frequency(co, az, ax):
    """(A_x, A_z) in units of γ and the in-plane rate λω (ω: Richardson eq. 17)."""
    az_g = az / co.gamma
    ax_g = _amplitudes(co, az_g, None if ax is None else jnp.asarray(ax, dtype=float) / co.gamma)
    return ax_g, az_g, co.lam * (1.0 + co.s1 * ax_g**2 + co.s2 * az_g**2)


def _orbit(co, az, t, northern, ax):
    ax_g, az_g, rate = _frequency(co, az, ax)
    # δₙ = ±1 (Richardson eq. 20); the larger |z| is at τ₁ = 0 where d₂₁ < 0 (L1)
    # and at τ₁ = π where d₂₁ > 0 (L2).
    dn = jnp.where(co.d21 < 0, 1.0, -1.0) * (1.0 if northern else -1.0)

    def one(ti):
        pos, dpos = _series(co, ax_g, az_g, dn, rate * ti)
        return _to_synodic(co, pos, dpos, rate)

    return jax.vmap(one)(t)


def _state_and_period(co, az, ax, northern):
    state = _orbit(co, az, jnp.zeros(1), northern, ax)[0]
    return state, 2.0 * jnp.pi / _frequency(co, az, ax)[2]


def _check_amplitude(a, name):
    if is_concrete(a):
        check_finite_scalar(a, name)
        if float(a) < 0:
            raise JaxffInputError(f"{name} must be >= 0 (an amplitude, nondimensional); got {float(a)}")


#: Amplitudes above this fraction of γ_L warn: the third-order truncation error grows as
#: (A/γ)⁴ and the guesses stop converging (Earth–Moon L2 at A_z/γ = 0.7 corrects to a
#: degenerate orbit; tests/test_status.py).
WARN_FRACTION = 0.5


def check_range(co: RichardsonCoefficients, az, ax=None, *, what: str = "richardson_halo") -> None:
    """Refuse amplitudes at or beyond γ_L and warn above `WARN_FRACTION` γ_L (concrete input only).

    Richardson's expansion is a Legendre series of the primaries' potential about L1/L2 in
    powers of ρ/γ_L (ρ the distance from the point, γ_L that of the smaller primary): it
    converges only for ρ < γ_L, the sphere that reaches the smaller primary. At A ≥ γ_L the
    "orbit" is the value of a divergent series (for Sun–Earth L1 at A_z = 100 γ: x = 62,
    T = 0.8 d). `A` is the larger of A_z and A_x (given, or from the amplitude constraint).
    """
    if not (is_concrete(co) and is_concrete(az) and is_concrete(ax)):
        return
    az_g = jnp.asarray(az, dtype=float) / co.gamma
    ax_g = _amplitudes(co, az_g, None if ax is None else jnp.asarray(ax, dtype=float) / co.gamma)
    a_g = float(np.max(np.maximum(np.asarray(az_g), np.asarray(ax_g))))
    _range_verdict(float(co.gamma), a_g, what, stacklevel=4)


def _range_verdict(gamma: float, a_g: float, what: str, stacklevel: int) -> None:
    """`check_range`'s verdict on the largest amplitude `a_g` (units of γ_L = `gamma`)."""
    if not np.isfinite(a_g):
        return  # non-finite amplitudes are refused by _check_amplitude
    if a_g >= 1.0:
        raise JaxffInputError(
            f"{what}: amplitude max(A_x, A_z) = {a_g * gamma:.6g} (= {a_g:.3g} γ_L) is beyond the range of "
            f"Richardson's expansion, which converges only below γ_L = {gamma:.6g} (the distance from the "
            "libration point to the smaller primary; amplitudes are nondimensional, in units of the primaries' "
            "distance). Use a smaller amplitude, then continue the family (continue_natural/continue_arclength)."
        )
    if a_g > WARN_FRACTION:
        warnings.warn(
            f"{what}: amplitude max(A_x, A_z) = {a_g:.3g} γ_L is above {WARN_FRACTION} γ_L (γ_L = {gamma:.6g}): "
            "Richardson's third-order guess is poor there and may not correct to the intended orbit; "
            "continue the family from a smaller amplitude instead.",
            JaxffWarning,
            stacklevel=stacklevel,
        )


@functools.partial(jax.jit, static_argnames=("point", "northern"))
def _halo_guess(mu, az, *, point: int, northern: bool):
    """`richardson_halo` as one compiled program: (state0, period, γ_L, max(A_x, A_z)/γ_L).
    Run eagerly, the coefficients and the libration point were ~100 small dispatches
    (19 ms a call, 2.3 s the first; issue 19)."""
    co = _coefficients(mu, point)
    state, period = _state_and_period(co, az, None, northern)
    az_g = az / co.gamma
    return state, period, co.gamma, jnp.maximum(az_g, _amplitudes(co, az_g, None))


def richardson_halo(
    mu: ArrayLike, point: int, az: ArrayLike, *, northern: bool = True
) -> tuple[Float[Array, "6"], Array]:
    """Richardson's (1980) third-order halo orbit: initial state and period.

    The state is on the x–z plane with ẋ = ż = 0 (τ₁ = 0, the crossing nearer the
    larger primary), the form `correct_halo` expects:
    `state0, T = richardson_halo(mu, 1, az); correct_halo(mu, state0, T / 2, fix="z")`.
    For the Sun–Earth L1 at A_z = 110 000 km the corrected orbit differs from this
    guess by 5 500 km in x and its period by 0.15 d (`tests/test_richardson.py`).

    **Arguments:**

    - `mu`: mass ratio; `point`: 1 (L1) or 2 (L2).
    - `az`: out-of-plane amplitude A_z ≥ 0, nondimensional (units of the primaries'
      distance). A_x follows from the amplitude constraint (Richardson eq. 18).
      The expansion converges only for amplitudes below γ_L (the point's distance from
      the smaller primary): max(A_x, A_z) ≥ γ_L raises `JaxffInputError`, above γ_L/2 a
      `JaxffWarning` says the guess is poor (`check_range`).
    - `northern`: largest excursion towards +z (see `richardson_orbit`).

    **Returns:** `(state0, period)`: `(6,)` synodic barycentric state and T = 2π/(λω),
    nondimensional (Richardson eq. 17–20).
    """
    check_x64()
    check_mu(mu)
    _check_amplitude(az, "az")
    mu_a, az_a = jnp.asarray(mu, dtype=float), jnp.asarray(az, dtype=float)
    state, period, gamma, a_g = _halo_guess(mu_a, az_a, point=_point_index(point), northern=bool(northern))
    if is_concrete((mu_a, az_a)):
        _range_verdict(float(gamma), float(a_g), "richardson_halo", stacklevel=3)
    return state, period


def richardson_lyapunov(mu: ArrayLike, point: int, ax: ArrayLike) -> tuple[Float[Array, "6"], Array]:
    """Third-order planar Lyapunov orbit (Richardson's series with A_z = 0).

    **Arguments:**

    - `mu`: mass ratio; `point`: 1 or 2.
    - `ax`: in-plane amplitude A_x ≥ 0, nondimensional. Below the halo bifurcation
      amplitude (A_x ≈ 0.00139, 208 000 km for Sun–Earth L1) these are the
      Lyapunov orbits that `correct_lyapunov` refines.

    **Returns:** `(state0, period)` as `richardson_halo`, with z = ż = 0.
    """
    check_x64()
    check_mu(mu)
    _check_amplitude(ax, "ax")
    co = _coefficients(jnp.asarray(mu, dtype=float), _point_index(point))
    check_range(co, 0.0, ax, what="richardson_lyapunov")
    return _state_and_period(co, jnp.asarray(0.0), jnp.asarray(ax, dtype=float), True)
