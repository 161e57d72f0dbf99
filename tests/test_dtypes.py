"""Issue 22 item 6: every dtype below float64 is refused with one `JaxffInputError`.

Before the fix a bfloat16 state, a float32 μ inside `args`, a float32 `t1` and a float32
`ts` were all silently accepted (the state upcast after rounding, μ left float32 inside the
vector field): the Table 3.3 halo propagated one period from a bfloat16 state ends
~10⁵–10⁶ km from the float64 answer, and μ rounded to float32 alone moves it ~30 km. The checks are
dtype checks, so they also work on tracers (inside `jit`), where values are unknown.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import HALO_L1_TABLE_3_3, HALO_PERIOD_APPROX, MU

import jaxff

S0 = jnp.asarray(HALO_L1_TABLE_3_3)
LOW = [jnp.bfloat16, jnp.float16, jnp.float32]
KM = jaxff.SUN_EARTH_THESIS.length_km


def _flow(state0=S0, t0=0.0, t1=HALO_PERIOD_APPROX, args=MU, **kw):
    return jaxff.flow(jaxff.cr3bp_rhs, state0, t0, t1, args, **kw)


def test_the_harm_is_real():
    # Why these are refused: the rounding alone moves the answer by far more than the
    # kilometre-level accuracy jaxff promises (independent of the checks: the rounded
    # values are passed as float64, which is accepted).
    ref = np.asarray(_flow())
    s_bf16 = jnp.asarray(S0.astype(jnp.bfloat16), dtype=float)
    mu_f32 = float(np.float32(MU))
    assert np.linalg.norm(np.asarray(_flow(state0=s_bf16))[:3] - ref[:3]) * KM > 1e5
    assert np.linalg.norm(np.asarray(_flow(args=mu_f32))[:3] - ref[:3]) * KM > 10  # 28 km: μ alone, rounded


@pytest.mark.parametrize("dtype", LOW, ids=lambda d: np.dtype(d).name)
@pytest.mark.parametrize("entry", ["flow", "propagate", "flow_stm"])
def test_low_precision_state_refused(entry, dtype):
    fn = {"flow": jaxff.flow, "propagate": jaxff.propagate, "flow_stm": jaxff.flow_stm}[entry]
    with pytest.raises(jaxff.JaxffInputError, match=rf"state0 was given as {np.dtype(dtype).name}.*float64"):
        fn(jaxff.cr3bp_rhs, S0.astype(dtype), 0.0, 1.0, MU)


@pytest.mark.parametrize(
    "args, where",
    [
        (jnp.float32(MU), r"args was given as float32"),
        (np.float32(MU), r"args was given as float32"),
        (jnp.bfloat16(MU), r"args was given as bfloat16"),
    ],
    ids=["jnp-float32", "np-float32", "bfloat16"],
)
def test_low_precision_mu_in_args_refused(args, where):
    with pytest.raises(jaxff.JaxffInputError, match=where):
        _flow(args=args)


def test_low_precision_leaf_deep_in_args_is_named():
    # cr3bp_rhs_centered takes (mu, Lx): the float32 leaf is found and named by its path.
    lx = float(jaxff.libration_points(MU)[0, 0])
    s = S0.at[0].add(-lx)
    jaxff.flow(jaxff.cr3bp_rhs_centered, s, 0.0, 0.1, (MU, lx))  # float64: accepted
    with pytest.raises(jaxff.JaxffInputError, match=r"args\[1\] was given as float32"):
        jaxff.flow(jaxff.cr3bp_rhs_centered, s, 0.0, 0.1, (MU, np.float32(lx)))
    with pytest.raises(jaxff.JaxffInputError, match=r"args\[0\] was given as float16"):
        jaxff.propagate(jaxff.cr3bp_rhs_centered, s, 0.0, 0.1, (jnp.float16(MU), lx))


def test_check_precision_walks_every_leaf():
    from jaxff._errors import check_precision, low_precision  # the one helper every entry uses

    class Params(eqx.Module):
        mu: jax.Array
        label: str = eqx.field(static=True, default="x")

    check_precision({"a": [1.0, 2, jnp.zeros(3)], "f": jaxff.cr3bp_rhs, "p": Params(jnp.asarray(MU))})
    with pytest.raises(jaxff.JaxffInputError, match=r"args\['b'\]\.mu was given as float32"):
        check_precision({"a": 1.0, "b": Params(jnp.asarray(MU, dtype=jnp.float32))})
    assert low_precision(jnp.zeros(2, jnp.complex64)) and not low_precision(jnp.zeros(2, jnp.complex128))
    assert low_precision(jnp.zeros(2, jnp.float8_e4m3fn)) and not low_precision(jnp.zeros(2, int))


@pytest.mark.parametrize("name", ["t0", "t1"])
def test_low_precision_times_refused(name):
    with pytest.raises(jaxff.JaxffInputError, match=rf"{name} was given as float32"):
        _flow(**{name: jnp.float32(0.0 if name == "t0" else HALO_PERIOD_APPROX)})


def test_low_precision_ts_refused():
    ts = jnp.linspace(0.0, 1.0, 5)
    assert jaxff.propagate(jaxff.cr3bp_rhs, S0, 0.0, 1.0, MU, ts=ts).ys.shape == (5, 6)
    with pytest.raises(jaxff.JaxffInputError, match=r"ts was given as float32"):
        jaxff.propagate(jaxff.cr3bp_rhs, S0, 0.0, 1.0, MU, ts=ts.astype(jnp.float32))


def test_refused_under_jit_too():
    # Tracers carry their dtype: a float32 state inside a jitted function is refused at
    # trace time, a float64 one runs.
    @jax.jit
    def f(s):
        return jaxff.flow(jaxff.cr3bp_rhs, s, 0.0, 0.5, MU)

    assert f(S0).dtype == jnp.float64
    with pytest.raises(jaxff.JaxffInputError, match="state0 was given as float32"):
        f(S0.astype(jnp.float32))


@pytest.mark.parametrize("dtype", [jnp.bfloat16, jnp.float16], ids=lambda d: np.dtype(d).name)
def test_low_precision_mu_refused_at_public_entries(dtype):
    # check_mu refused float32 before; bfloat16 and float16 were accepted.
    mu = jnp.asarray(MU, dtype=dtype)
    for call in (
        lambda: jaxff.libration_points(mu),
        lambda: jaxff.jacobi_constant(S0, mu),
        lambda: jaxff.richardson_halo(mu, 1, 1e-3),
    ):
        with pytest.raises(jaxff.JaxffInputError, match=rf"mu was given as {np.dtype(dtype).name}"):
            call()


def test_low_precision_state_refused_by_jacobi_constant():
    with pytest.raises(jaxff.JaxffInputError, match="state was given as bfloat16"):
        jaxff.jacobi_constant(S0.astype(jnp.bfloat16), MU)


def test_float64_and_python_numbers_still_accepted():
    y = _flow(state0=np.asarray(HALO_L1_TABLE_3_3), t1=3, args=float(MU))
    assert y.dtype == jnp.float64 and np.all(np.isfinite(np.asarray(y)))


@pytest.mark.parametrize("dtype", [jnp.bfloat16, jnp.float16], ids=lambda d: np.dtype(d).name)
def test_low_precision_state_refused_by_solvers_through_the_shared_check(dtype):
    # The solvers of other modules call the same check_state: bfloat16/float16 states were
    # accepted there too (only float32/float16 NumPy dtypes were compared before).
    s = S0.astype(dtype)
    with pytest.raises(jaxff.JaxffInputError, match=rf"was given as {np.dtype(dtype).name}"):
        jaxff.correct_halo(MU, s, HALO_PERIOD_APPROX / 2)
    with pytest.raises(jaxff.JaxffInputError, match=rf"was given as {np.dtype(dtype).name}"):
        jaxff.first_crossing(jaxff.cr3bp_rhs, s, MU, t_max=3.0)


def test_float32_mu_in_a_chiefs_args_refused_by_optics():
    # Every solver integrates through Integrator.flow, which checks its args' leaves: a
    # float32 μ handed to a Chief is refused at trace time, before any Newton step.
    chief = jaxff.Chief(S0, HALO_PERIOD_APPROX, args=np.float32(MU))
    with pytest.raises(jaxff.JaxffInputError, match=r"args was given as float32"):
        jaxff.optics(chief, np.array([1e-8, 0.0, 0.0]))
