"""Families of halo and Lyapunov orbits: continuation, per-member properties, bifurcations.

- Natural-parameter continuation (thesis 3.2.3.3 and 3.2.4.2): step x (or z) by a
  fixed increment and re-correct from the previous member. The thesis steps x by
  2e-5 towards the Earth at L1 (Fig. 3-8) and z by 2e-5 at L2 (Fig. 3-20).
- Pseudo-arclength continuation (Keller 1977; Doedel et al. 1991), which the thesis
  lacks: the unknowns u = (x, z, ẏ, τ) move along the family's tangent, the null
  vector of the 3×4 Jacobian of (ẋ, ż, y)(τ), so families pass folds in x or z.
  (The thesis's "curve integration" of method 2 is the same idea in (x, z, ẏ); its
  tangent formula has a sign error, see `docs/errata.md`.)
- A family from Richardson guesses: every member corrected at once under `vmap`.

Members are stacked in an `OrbitFamily`; `family_properties` gives period, A_x,
A_y, A_z, Jacobi constant, monodromy eigenvalues (moduli in reciprocal pairs),
stability indices and bifurcation flags, batched over the members.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Complex, Float

from .._cr3bp import cr3bp_rhs, jacobi_constant
from .._errors import JaxffInputError, check_mu, check_x64, is_concrete
from .._propagate import _sampled, flow_stm
from .._status import solver_status
from ._correct import _KINDS, PeriodicOrbit, _dyn, _newton, _symmetric_residual, correct_halo
from ._richardson import _coefficients, _point_index, _state_and_period
from ._stability import _pair

__all__ = [
    "OrbitFamily",
    "FamilyProperties",
    "continue_natural",
    "continue_arclength",
    "halo_family_richardson",
    "family_properties",
]


class OrbitFamily(eqx.Module):
    """Members of one family of symmetric periodic orbits, stacked.

    **Fields:** `state0` `(n, 6)`, `period` `(n,)`, `mu`, `converged` `(n,)`,
    `iterations` `(n,)`, `residual` `(n,)`, `method` (static label).
    `family[i]` is the i-th member as a `PeriodicOrbit`.
    """

    state0: Float[Array, "n 6"]
    period: Float[Array, " n"]
    mu: Array
    converged: Bool[Array, " n"]
    iterations: Array
    residual: Array
    method: str = eqx.field(static=True, default="")

    def __len__(self) -> int:
        return int(self.state0.shape[0])

    @property
    def status(self) -> Array:
        """`jaxff.Status` code of every member (as data)."""
        return solver_status(self.converged, self.residual)

    def __getitem__(self, i) -> PeriodicOrbit:
        return PeriodicOrbit(
            state0=self.state0[i],
            period=self.period[i],
            mu=self.mu,
            converged=self.converged[i],
            iterations=self.iterations[i],
            residual=self.residual[i],
            method=self.method,
        )


def _check_orbit(orbit):
    check_x64()
    if not isinstance(orbit, PeriodicOrbit):
        raise JaxffInputError(f"expected a PeriodicOrbit; got {type(orbit).__name__}")
    if is_concrete(orbit.converged) and not bool(orbit.converged):
        raise JaxffInputError("the starting orbit is not converged; correct it first")


def continue_natural(
    orbit: PeriodicOrbit,
    *,
    parameter: str = "x",
    step: float = 2e-5,
    n_members: int = 20,
    predictor: str = "constant",
    planar: bool | None = None,
    tol: float = 1e-12,
    max_iter: int = 30,
    rtol: float = 1e-13,
    atol: float = 1e-13,
) -> OrbitFamily:
    """Natural-parameter continuation of a symmetric orbit (thesis 3.2.3.3, 3.2.4.2).

    Member k has x₀ (or z₀) = that of `orbit` + k·`step` and is corrected with the
    other coordinate, ẏ and τ free (`correct_halo`, or `correct_lyapunov` for planar
    orbits). The members are solved in one compiled `lax.scan`.

    **Arguments:**

    - `orbit`: a converged starting member (on the x–z plane).
    - `parameter`: `"x"` (thesis Fig. 3-8: L1 towards the Earth is `step > 0`) or `"z"`
      (thesis Fig. 3-20/3-23, L2).
    - `step`: increment of the parameter, nondimensional (2e-5 ≈ 2 992 km Sun–Earth).
    - `n_members`: members returned, the starting orbit included.
    - `predictor`: `"constant"` (the thesis: the previous member with the parameter
      stepped) or `"secant"` (extrapolate from the last two members; larger steps).
    - `planar`: continue as planar Lyapunov orbits; default: when z₀ = 0.
    - `tol`, `max_iter`, `rtol`, `atol`: as `correct_halo`.

    **Returns:** an `OrbitFamily`. A member that fails is flagged `converged=False`;
    continuation goes on from the last converged member.
    """
    _check_orbit(orbit)
    if parameter not in ("x", "z"):
        raise JaxffInputError(f"parameter must be 'x' or 'z'; got {parameter!r}")
    if predictor not in ("constant", "secant"):
        raise JaxffInputError(f"predictor must be 'constant' or 'secant'; got {predictor!r}")
    if not (np.isfinite(step) and step != 0):
        raise JaxffInputError(f"step must be finite and non-zero; got {step!r}")
    if int(n_members) < 1:
        raise JaxffInputError(f"n_members must be >= 1; got {n_members!r}")
    if planar is None:
        planar = bool(np.asarray(orbit.state0)[2] == 0.0)
    if planar and parameter != "x":
        raise JaxffInputError("planar (Lyapunov) families are continued in x")
    kind = "lyapunov-x" if planar else f"halo-{parameter}"
    states, taus, conv, iters, res = _natural(
        orbit.mu,
        orbit.state0,
        0.5 * orbit.period,
        kind=kind,
        step=_dyn(step),
        n=int(n_members),
        secant=predictor == "secant",
        tol=_dyn(tol),
        max_iter=_dyn(max_iter, int),
        rtol=rtol,
        atol=atol,
    )
    return OrbitFamily(
        state0=states,
        period=2.0 * taus,
        mu=orbit.mu,
        converged=conv,
        iterations=iters,
        residual=res,
        method=f"natural-parameter continuation in {parameter}, step {step:g} ({kind})",
    )


@eqx.filter_jit
def _natural(mu, state0, tau, *, kind, step, n, secant, tol, max_iter, rtol, atol):
    free = jnp.array(_KINDS[kind][0])
    p = 0 if kind in ("halo-x", "lyapunov-x") else 2  # the stepped coordinate

    def body(carry, _):
        s, t, ds, dt = carry
        guess = s.at[p].add(step)
        tg = t
        if secant:
            guess = (s + ds).at[p].set(s[p] + step)
            tg = t + dt
        residual = _symmetric_residual((cr3bp_rhs, mu), guess, kind, rtol, atol)
        u0 = jnp.concatenate([guess[free], tg[None]])
        u, k, r = _newton(residual, u0, tol, max_iter)
        new_s = guess.at[free].set(u[:-1])
        ok = r <= tol
        # Keep stepping the parameter from a failed member's guess, but predict
        # from the last good pair.
        s_next = jnp.where(ok, new_s, guess)
        t_next = jnp.where(ok, u[-1], tg)
        ds_n = jnp.where(ok, new_s - s, ds)
        dt_n = jnp.where(ok, u[-1] - t, dt)
        return (s_next, t_next, ds_n, dt_n), (new_s, u[-1], ok, k, r)

    init = (state0, tau, jnp.zeros(6).at[p].set(step), jnp.zeros(()))
    _, (ss, ts, ok, ks, rs) = jax.lax.scan(body, init, None, length=n - 1)
    return _with_start(state0, tau, ss, ts, ok, ks, rs)


def _with_start(state0, tau, states, taus, ok, iters, res):
    # Prepend the starting member (converged, 0 iterations) to the scanned ones.
    first = (state0, tau, jnp.asarray(True), jnp.asarray(0), jnp.asarray(0.0))
    rest = (states, taus, ok, iters, res)
    return tuple(jnp.concatenate([a[None], b.astype(jnp.asarray(a).dtype)]) for a, b in zip(first, rest))


def continue_arclength(
    orbit: PeriodicOrbit,
    *,
    step: float = 1e-3,
    n_members: int = 20,
    direction: str = "+x",
    tol: float = 1e-12,
    max_iter: int = 30,
    rtol: float = 1e-13,
    atol: float = 1e-13,
) -> OrbitFamily:
    """Pseudo-arclength continuation of a symmetric halo family (Keller 1977).

    Unknowns u = (x, z, ẏ, τ); equations (ẋ, ż, y)(τ) = 0 and the arclength
    condition (u − u_k)·t_k = Δs, where t_k is the unit null vector of the 3×4
    Jacobian at member k (oriented to keep going the same way). Unlike natural
    continuation this passes folds, where x or z turns back.

    **Arguments:**

    - `orbit`: converged starting member (x–z plane crossing).
    - `step`: Δs, in the Euclidean norm of (x, z, ẏ, τ), nondimensional.
      τ changes slowly along halo families, so Δs ≈ the change in (x, z, ẏ).
    - `n_members`: members returned, the start included.
    - `direction`: initial sense of the tangent: `"+x"`, `"-x"`, `"+z"`, `"-z"`.
    - `tol`, `max_iter`, `rtol`, `atol`: as `correct_halo`.

    **Returns:** an `OrbitFamily`.
    """
    _check_orbit(orbit)
    if direction not in ("+x", "-x", "+z", "-z"):
        raise JaxffInputError(f"direction must be '+x', '-x', '+z' or '-z'; got {direction!r}")
    if not (np.isfinite(step) and step > 0):
        raise JaxffInputError(f"step must be > 0; got {step!r}")
    axis = 0 if direction[1] == "x" else 1
    sign = 1.0 if direction[0] == "+" else -1.0
    states, taus, conv, iters, res = _arclength(
        orbit.mu,
        orbit.state0,
        0.5 * orbit.period,
        step=_dyn(step),
        n=int(n_members),
        axis=axis,
        sign=sign,
        tol=_dyn(tol),
        max_iter=_dyn(max_iter, int),
        rtol=rtol,
        atol=atol,
    )
    return OrbitFamily(
        state0=states,
        period=2.0 * taus,
        mu=orbit.mu,
        converged=conv,
        iterations=iters,
        residual=res,
        method=f"pseudo-arclength continuation, step {step:g}",
    )


_U = jnp.array(_KINDS["halo-free"][0])  # (x, z, ẏ) in the state


def _tangent(jac, prev):
    # Null vector of the 3×4 Jacobian: last right-singular vector, oriented along prev.
    t = jnp.linalg.svd(jac)[2][-1]
    return jnp.where(jnp.dot(t, prev) < 0, -t, t)


@eqx.filter_jit
def _arclength(mu, state0, tau, *, step, n, axis, sign, tol, max_iter, rtol, atol):
    residual = _symmetric_residual((cr3bp_rhs, mu), jnp.zeros(6), "halo-free", rtol, atol)
    u_start = jnp.concatenate([state0[_U], tau[None]])
    t_start = _tangent(jax.jacfwd(residual)(u_start), jnp.zeros(4).at[axis].set(sign))

    def body(carry, _):
        u, t = carry
        pred = u + step * t

        def augmented(v):
            return jnp.concatenate([residual(v), jnp.dot(v - u, t)[None] - step])

        v, k, r = _newton(augmented, pred, tol, max_iter)
        ok = r <= tol
        t_new = _tangent(jax.jacfwd(residual)(v), t)
        return (jnp.where(ok, v, u), jnp.where(ok, t_new, t)), (v, ok, k, r)

    _, (us, ok, ks, rs) = jax.lax.scan(body, (u_start, t_start), None, length=n - 1)
    return _with_start(state0, tau, jnp.zeros((n - 1, 6)).at[:, _U].set(us[:, :3]), us[:, 3], ok, ks, rs)


@eqx.filter_jit
def _richardson_batch(mu, point_index, azs, *, northern, fix, tol, max_iter, rtol, atol, steps):
    # One compiled program for the guesses and all corrections (run eagerly under vmap,
    # the Richardson coefficients alone cost ~80 small compilations).
    co = _coefficients(mu, point_index)

    def one(az):
        s0, period = _state_and_period(co, az, None, northern)
        o = correct_halo(
            mu, s0, 0.5 * period, fix=fix, tol=tol, max_iter=max_iter, rtol=rtol, atol=atol, throw=False, steps=steps
        )
        return o.state0, o.period, o.converged, o.iterations, o.residual

    return jax.vmap(one)(azs)


def halo_family_richardson(
    mu: ArrayLike,
    point: int,
    azs: Float[Array, " n"],
    *,
    northern: bool = True,
    fix: str = "z",
    tol: float = 1e-12,
    max_iter: int = 50,
    rtol: float = 1e-13,
    atol: float = 1e-13,
    steps: int | None = None,
) -> OrbitFamily:
    """A halo family from Richardson guesses, every member corrected at once (`vmap`).

    **Arguments:**

    - `mu`: mass ratio; `point`: 1 or 2.
    - `azs`: `(n,)` Richardson amplitudes A_z, nondimensional.
    - `northern`: as `richardson_halo`.
    - `fix`: coordinate held at the Richardson value during correction (`"z"`
      default: it stays well-posed towards the bifurcation, where z → 0).
    - `tol`, `max_iter`, `rtol`, `atol`, `steps`: as `correct_halo` (`steps`: fixed
      Dopri8 steps per half period instead of the adaptive solve).

    **Returns:** an `OrbitFamily` ordered like `azs`.
    """
    check_x64()
    check_mu(mu)
    azs = jnp.atleast_1d(jnp.asarray(azs, dtype=float))
    if is_concrete(azs) and (not np.all(np.isfinite(azs)) or np.any(np.asarray(azs) < 0)):
        raise JaxffInputError(f"azs must be finite and >= 0; got {np.asarray(azs)}")
    state0, period, conv, iters, res = _richardson_batch(
        jnp.asarray(mu, dtype=float),
        _point_index(point),
        azs,
        northern=northern,
        fix=fix,
        tol=tol,
        max_iter=max_iter,
        rtol=rtol,
        atol=atol,
        steps=None if steps is None else int(steps),
    )
    return OrbitFamily(
        state0=state0,
        period=period,
        mu=jnp.asarray(mu, dtype=float),
        converged=conv,
        iterations=iters,
        residual=res,
        method=f"Richardson guesses corrected under vmap, {fix} fixed",
    )


class FamilyProperties(eqx.Module):
    """Per-member quantities of an `OrbitFamily` (all nondimensional CR3BP units).

    **Fields:**

    - `period` `(n,)`; `ax`, `ay`, `az` `(n,)`: half the x extent, max |y|, max |z|.
    - `jacobi` `(n,)`: Jacobi constant C (eq. 2-67).
    - `eigenvalues` `(n, 6)`: monodromy eigenvalues in reciprocal pairs,
      the pair nearest 1 (the trivial pair) last.
    - `moduli` `(n, 6)`: their |λ| (thesis Fig. 3-9, 3-10).
    - `stability_indices` `(n, 2)`: ν = ½(λ + 1/λ) of the two non-trivial pairs
      (complex only for a complex quartet).
    - `stable` `(n,)`: linearly stable (every non-trivial |ν| ≤ 1, ν real).
    - `det_error` `(n,)`: |det M − 1|, a check of the monodromy (det Φ = 1 for a
      Hamiltonian flow).
    - `bifurcations`: `(k, 2)` int array of (member i, pair j): ν_j crosses ±1 between
      members i and i+1 (tangent or period-doubling bifurcation, e.g. the
      Lyapunov → halo switch of thesis Fig. 3-12 to 3-14).
    """

    period: Array
    ax: Array
    ay: Array
    az: Array
    jacobi: Array
    eigenvalues: Complex[Array, "n 6"]
    moduli: Array
    stability_indices: Complex[Array, "n 2"]
    stable: Array
    det_error: Array
    bifurcations: Array


@eqx.filter_jit
def _batch_geometry(mu, states, periods, n_samples, rtol, atol):
    def one(s, period):
        ts = jnp.linspace(0.0, period, n_samples)
        ys = _sampled(cr3bp_rhs, s, jnp.asarray(0.0), period, mu, ts, rtol=rtol, atol=atol).ys
        _, stm = flow_stm(cr3bp_rhs, s, 0.0, period, mu, rtol=rtol, atol=atol, throw=False)
        return (
            0.5 * (jnp.max(ys[:, 0]) - jnp.min(ys[:, 0])),
            jnp.max(jnp.abs(ys[:, 1])),
            jnp.max(jnp.abs(ys[:, 2])),
            jacobi_constant(s, mu),
            stm,
        )

    return jax.vmap(one)(states, periods)


def _sort_pairs(eigs):
    # Reciprocal pairs, with the pair nearest λ = 1 (the trivial pair) moved last.
    p = _pair(eigs).reshape(3, 2)
    d = [abs(a - 1) + abs(b - 1) for a, b in p]
    j = int(np.argmin(d))
    order = [i for i in range(3) if i != j] + [j]
    return p[order].reshape(6)


def family_properties(
    family: OrbitFamily, *, n_samples: int = 400, rtol: float = 1e-13, atol: float = 1e-13
) -> FamilyProperties:
    """Period, amplitudes, Jacobi constant, monodromy eigenvalues, stability indices
    and bifurcation flags of every member (batched: one `vmap`-ed propagation and
    monodromy per member; eigenvalues with numpy).

    **Arguments:**

    - `family`: an `OrbitFamily` (members not converged get NaN rows).
    - `n_samples`: samples per period for the amplitudes.
    - `rtol`, `atol`: integrator tolerances.

    **Returns:** a `FamilyProperties`.
    """
    check_x64()
    ax, ay, az, jac, stm = _batch_geometry(family.mu, family.state0, family.period, int(n_samples), rtol, atol)
    stm = np.asarray(stm)
    conv = np.asarray(family.converged)
    n = stm.shape[0]
    eig = np.full((n, 6), np.nan + 0j)
    for i in range(n):
        if conv[i] and np.all(np.isfinite(stm[i])):
            eig[i] = _sort_pairs(np.linalg.eigvals(stm[i]))
    lam = eig[:, [0, 2]]
    nu = 0.5 * (lam + 1.0 / lam)
    real = np.abs(nu.imag) < 1e-9 * np.maximum(1.0, np.abs(nu.real))
    stable = np.all(real & (np.abs(nu.real) <= 1.0 + 1e-9), axis=1) & conv
    # Flag a bifurcation where a non-trivial ν crosses +1 or −1 between neighbours.
    # The two non-trivial pairs are matched between members by sorting ν by real part.
    nur = np.sort(nu.real, axis=1)
    flags = []
    for i in range(n - 1):
        if not (conv[i] and conv[i + 1]):
            continue
        for j in range(2):
            a, b = nur[i, j], nur[i + 1, j]
            if (a - 1) * (b - 1) < 0 or (a + 1) * (b + 1) < 0:
                flags.append((i, j))
    det_err = np.abs(np.linalg.det(stm) - 1.0)
    nanif = lambda a: np.where(conv, np.asarray(a), np.nan)  # noqa: E731
    return FamilyProperties(
        period=nanif(family.period),
        ax=nanif(ax),
        ay=nanif(ay),
        az=nanif(az),
        jacobi=nanif(jac),
        eigenvalues=eig,
        moduli=np.abs(eig),
        stability_indices=nu,
        stable=stable,
        det_error=nanif(det_err),
        bifurcations=np.array(flags, dtype=int).reshape(-1, 2),
    )
