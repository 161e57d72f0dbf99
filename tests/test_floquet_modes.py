"""`floquet_modes`: the chief's monodromy in Floquet modes (Barden & Howell 1998; Howell &
Marchand 2005), checked against an independent monodromy (the variational equations,
`flow_stm_variational`, not `jax.jacfwd`) and the symplectic structure of the CR3BP."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import MU

import jaxff

TABLE_4_1_CHIEF = [0.988863916985417, 0.0, 0.002283164826074, 0.0, 0.009797574474637, 0.0]


@pytest.fixture(scope="module")
def orbit():
    return jaxff.correct_halo(MU, jnp.array(TABLE_4_1_CHIEF), 1.53, fix="z")


@pytest.fixture(scope="module")
def chief(orbit):
    return jaxff.Chief.from_orbit(orbit)


@pytest.fixture(scope="module")
def modes(chief):
    return jaxff.floquet_modes(chief)


def test_modes_diagonalise_an_independent_monodromy(chief, modes):
    # M from the variational equations (42-state ODE, adaptive Dopri8 at 1e-13): an
    # integration independent of the jacfwd monodromy the modes were computed from.
    _, m = jaxff.flow_stm_variational(jaxff.cr3bp_rhs, chief.state0, 0.0, chief.period, MU, rtol=1e-13, atol=1e-13)
    b, bi = np.asarray(modes.basis), np.asarray(modes.dual)
    block = bi @ np.asarray(m) @ b
    lam_u, lam_s = np.asarray(modes.eigenvalues[:2]).real
    nu = float(modes.rotation)
    expect = np.zeros((6, 6))
    expect[0, 0], expect[1, 1] = lam_u, lam_s
    expect[2:4, 2:4] = [[1.0, 1.0], [0.0, 1.0]]  # the Jordan block: M g = g + e_f
    expect[4:, 4:] = [[np.cos(nu), np.sin(nu)], [-np.sin(nu), np.cos(nu)]]
    # Tolerance: the two monodromies differ by their integration errors, ~1e-13 relative to
    # |M| ≈ 1.5e3, i.e. ~1e-10 absolute; cond(B) ≈ 70 amplifies that to ~1e-8 in B⁻¹ M B.
    assert np.max(np.abs(block - expect)) < 1e-6 * lam_u
    assert np.max(np.abs(np.delete(block, 0, axis=1)[1:] - np.delete(expect, 0, axis=1)[1:])) < 1e-6


def test_reciprocal_pairs_and_stability_index(orbit, modes):
    lam = np.asarray(modes.eigenvalues)
    assert abs(lam[0] * lam[1] - 1) < 1e-8  # symplectic: λ_u λ_s = 1
    assert np.allclose(np.abs(lam[2:]), 1.0, atol=1e-6)  # periodic and centre pairs on |λ| = 1
    assert abs(float(modes.unstable_growth) - lam[0].real) < 1e-9 * lam[0].real
    # ν is the angle of the centre pair: cos ν = its stability index ½(λ + 1/λ) (thesis 3.2.3.2)
    idx = np.asarray(jaxff.stability_indices(orbit))
    centre = idx[np.argmin(np.abs(idx.real - np.cos(float(modes.rotation))))]
    assert abs(centre.real - np.cos(float(modes.rotation))) < 1e-8 and 0 < float(modes.rotation) < np.pi


def test_flow_direction_and_unstable_coordinate(chief, modes):
    f = np.asarray(jaxff.cr3bp_rhs(0.0, chief.state0, MU))
    assert np.linalg.norm(np.asarray(modes.basis[:, 2]) - f / np.linalg.norm(f)) < 1e-8
    # w_u picks out the unstable coordinate: one period multiplies it by λ_u exactly.
    m = np.asarray(modes.monodromy)
    x = np.asarray(modes.basis) @ np.array([1e-9, 2e-9, -1e-9, 0.5e-9, 3e-9, 1e-9])
    c0, c1 = np.asarray(modes.coordinates(x)), np.asarray(modes.coordinates(m @ x))
    assert abs(c1[0] - float(modes.unstable_growth) * c0[0]) < 1e-9 * abs(c1[0])


def test_not_unstable_is_refused():
    # A planar Lyapunov orbit is unstable too; a state at rest at L4 is no periodic chief:
    # its "monodromy" over any time has no eigenvalue > 1 (L4 is linearly stable for μ < μ_Routh).
    l4 = np.asarray(jaxff.libration_points(0.01)[3])
    chief = jaxff.Chief(jnp.concatenate([jnp.asarray(l4), jnp.zeros(3)]), 1.0, args=0.01)
    with pytest.raises(jaxff.JaxffInputError, match="no unstable eigenvalue"):
        jaxff.floquet_modes(chief)
