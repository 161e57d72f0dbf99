"""Thesis 3.2.1 (eq. 3-7, Table 3.1): the x–z-plane mirror symmetry of the CR3BP."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HALO_L1_TABLE_3_3, HALO_PERIOD_APPROX, MU

import jaxff

X0 = jnp.array(HALO_L1_TABLE_3_3)


@pytest.mark.parametrize("fraction", [0.25, 1 / 3, 0.5, 1.0])
def test_table_3_1_forward_backward_symmetry(fraction):
    # Table 3.1 lists X(t) and X(−t) at T/4, T/3, T/2, T: mirror images under
    # (x, −y, z, −ẋ, ẏ, −ż). The thesis does not print the initial state behind the
    # table, so the Table 3.3 halo state (also on the x–z plane) stands in.
    fwd, bwd = jaxff.symmetric_pair(X0, fraction * HALO_PERIOD_APPROX, MU)
    # Both legs carry integrator error amplified by the unstable mode (≤ 1.6e3 per
    # period), so the mirror identity holds to ~1e-10 at t = T.
    np.testing.assert_allclose(bwd, jaxff.mirror_state(fwd), atol=1e-10)


def test_symmetry_fails_off_the_plane():
    # Control: a state with ẋ ≠ 0 is not its own mirror image, so the identity breaks.
    x0 = X0.at[3].set(1e-3)
    fwd, bwd = jaxff.symmetric_pair(x0, 0.5, MU)
    assert np.max(np.abs(bwd - jaxff.mirror_state(fwd))) > 1e-4


def test_half_period_crossing_perpendicular():
    # Table 3.1 at T/2: y ≈ 0, ẋ ≈ 0, ż ≈ 0 for the corrected halo (thesis ~1e-11).
    ts = jnp.linspace(0.0, HALO_PERIOD_APPROX, 3001)
    ys = np.asarray(jaxff.propagate(jaxff.cr3bp_rhs, X0, 0.0, ts[-1], MU, ts=ts).ys)
    i = int(np.argmin(np.abs(ys[1000:2000, 1]))) + 1000
    assert abs(ys[i, 3]) < 1e-5 and abs(ys[i, 5]) < 1e-5
