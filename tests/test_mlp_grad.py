"""The hand-written MLP log-likelihood gradient against jax.grad, and SARAH-LD chains that use it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from lapsrl_mjx.models import dynamics, mlp, mlp_grad, priors
from lapsrl_mjx.samplers import sarah_ld


def _reference(flats, unravel, x, y, w, std, activation):
    """jax.grad of the per-datum Gaussian log-likelihood (the Reacher model's), weighted and summed."""

    def total(flat):
        theta = unravel(flat)
        ll = jax.vmap(lambda xr, yr: dynamics.log_likelihood(theta, {"x": xr, "y": yr}, std, activation))
        return jnp.sum(w * ll(x, y))

    return jax.vmap(jax.grad(total))(flats)


def _problem(sizes, rows, points, seed):
    rng = np.random.default_rng(seed)
    like = mlp.init(jax.random.key(seed), sizes, "normal", std=0.3)
    _, unravel = ravel_pytree(like)
    d = mlp.num_params(like)
    flats = jnp.asarray(rng.normal(0, 0.3, (points, d)), jnp.float32)
    x = jnp.asarray(rng.normal(size=(rows, sizes[0])), jnp.float32)
    y = jnp.asarray(rng.normal(size=(rows, sizes[-1])), jnp.float32)
    w = jnp.asarray(rng.uniform(size=rows) * (rng.uniform(size=rows) > 0.3), jnp.float32)
    return flats, unravel, x, y, w


@pytest.mark.parametrize(
    "sizes,activation",
    [
        ((8, 128, 128, 4), "tanh"),
        ((8, 32, 32, 6), "relu"),
        ((3, 20, 2), "tanh"),
        ((5, 24, 40, 24, 3), "tanh"),
    ],
)
@pytest.mark.parametrize("thin", [0, mlp_grad.THIN])
def test_equals_jax_grad(sizes, activation, thin):
    # thin 0: every layer a matrix product (the CPU's form); THIN: the layers with a side of at most 16
    # as multiply-and-reduce (the GPU's form, which the Reacher sweep runs there)
    flats, unravel, x, y, w = _problem(sizes, rows=37, points=2, seed=len(sizes))
    got = jax.jit(
        lambda f: mlp_grad.gaussian_loglik_grad(
            f, x, y, w, sizes=sizes, std=0.5, activation=activation, thin=thin
        )
    )(flats)
    want = _reference(flats, unravel, x, y, w, 0.5, activation)
    assert got.shape == want.shape == flats.shape
    rel = float(jnp.linalg.norm(got - want) / jnp.linalg.norm(want))
    assert rel < 1e-5, rel
    # each point has its own gradient (a mix-up of the two points would be far off)
    swapped = _reference(flats[::-1], unravel, x, y, w, 0.5, activation)
    assert float(jnp.linalg.norm(got - swapped) / jnp.linalg.norm(want)) > 0.1
    # signs (1, -1): SARAH's minibatch difference formed inside the pass, one product over both points'
    # rows per layer: jax.grad's difference to float32 rounding; the other order is its negative
    diff = jax.jit(
        lambda f: mlp_grad.gaussian_loglik_grad(
            f, x, y, w, sizes=sizes, std=0.5, activation=activation, thin=thin, signs=(1.0, -1.0)
        )
    )(flats)
    want_diff = want[0] - want[1]
    assert diff.shape == want_diff.shape == flats.shape[1:]
    rel = float(jnp.linalg.norm(diff - want_diff) / jnp.linalg.norm(want_diff))
    assert rel < 1e-5, rel
    assert float(jnp.linalg.norm(diff + want_diff) / jnp.linalg.norm(want_diff)) > 1.0


def test_default_precision_is_close_and_bad_options_are_refused():
    sizes = (8, 128, 128, 4)
    flats, unravel, x, y, w = _problem(sizes, rows=50, points=2, seed=3)
    want = _reference(flats, unravel, x, y, w, 0.5, "tanh")
    got = mlp_grad.gaussian_loglik_grad(flats, x, y, w, sizes=sizes, std=0.5, precision="default")
    assert float(jnp.linalg.norm(got - want) / jnp.linalg.norm(want)) < 1e-2  # TF32 where the card has it
    with pytest.raises(ValueError, match="activation"):
        mlp_grad.gaussian_loglik_grad(flats, x, y, w, sizes=sizes, std=0.5, activation="gelu")
    with pytest.raises(ValueError, match="precision"):
        mlp_grad.gaussian_loglik_grad(flats, x, y, w, sizes=sizes, std=0.5, precision="fp8")
    with pytest.raises(ValueError, match="3 signs for 2 points"):
        mlp_grad.gaussian_loglik_grad(flats, x, y, w, sizes=sizes, std=0.5, signs=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="parameters for layer sizes"):
        mlp_grad.gaussian_loglik_grad(flats[:, :-1], x, y, w, sizes=sizes, std=0.5)
    with pytest.raises(ValueError, match="layer sizes"):
        mlp_grad.loglik_grad_fn((8,), 0.5, "tanh")


SIZES, CAP, STD = (8, 16, 16, 4), 60, 0.5


def _chain_inputs():
    rng = np.random.default_rng(7)
    data = {
        "x": jnp.asarray(rng.normal(size=(CAP, SIZES[0])), jnp.float32),
        "y": jnp.asarray(rng.normal(0, 0.5, size=(CAP, SIZES[-1])), jnp.float32),
    }
    like = mlp.init(jax.random.key(0), SIZES, "normal", std=0.3)
    return data, like


def _chains(keys, steps, n, manual, grad_block=None, difference=False, thin=None, unroll=1, draws="step"):
    data, like = _chain_inputs()
    prior = priors.Gaussian(0.0, 1.0)
    grad = mlp_grad.loglik_grad_fn(SIZES, STD, "tanh", thin=thin) if manual else None
    diff = mlp_grad.loglik_grad_fn(SIZES, STD, "tanh", thin=thin, signs=(1.0, -1.0)) if difference else None

    def one(key):
        theta, info = sarah_ld.sample(
            key,
            lambda th, r: dynamics.log_likelihood(th, r, STD, "tanh"),
            lambda th: priors.log_prior(prior, th),
            data,
            n,
            like,
            step_size=2e-3,
            num_steps=steps,
            max_steps=400,
            grad_block=grad_block,
            loglik_grad=grad,
            loglik_grad_difference=diff,
            unroll=unroll,
            draws=draws,
        )
        return ravel_pytree(theta)[0], info.num_steps

    return jax.jit(jax.vmap(one))(keys)


def test_the_accelerator_s_sampler_settings_follow_the_autodiff_chain():
    # what the Reacher sweep runs on a GPU ("auto": the hand-written gradient with the minibatch difference
    # in one pass, its thin layers multiply-and-reduce; 8 minibatch steps an iteration, each block's rows
    # and noise drawn before its steps) against jax.grad's step by step: the same chains to float32
    # rounding over 300 steps; one step more moves them far beyond that
    keys = jax.random.split(jax.random.key(12), 3)
    ref, steps_ref = _chains(keys, 300, 57, manual=False, grad_block=16)
    gpu = {"manual": True, "difference": True, "thin": 8, "unroll": 8, "draws": "block", "grad_block": 16}
    got, steps_got = _chains(keys, 300, 57, **gpu)
    np.testing.assert_array_equal(np.asarray(steps_got), np.asarray(steps_ref))
    tol = 1e-4
    assert float(jnp.max(jnp.abs(got - ref))) < tol
    longer, _ = _chains(keys, 301, 57, **gpu)
    assert float(jnp.max(jnp.abs(longer - ref))) > 100 * tol


@pytest.mark.parametrize("chains", [1, 3])
def test_sarah_ld_with_the_manual_gradient_follows_the_autodiff_chain(chains):
    # 300 steps (15 epochs of m = 8 at n = 57, and full gradients by blocks): the same chain to float32
    # rounding; one step more moves it far beyond that tolerance
    keys = jax.random.split(jax.random.key(11), chains)
    ref, steps_ref = _chains(keys, 300, 57, manual=False, grad_block=16)
    got, steps_got = _chains(keys, 300, 57, manual=True, grad_block=16)
    np.testing.assert_array_equal(np.asarray(steps_got), np.asarray(steps_ref))
    tol = 1e-4
    err = float(jnp.max(jnp.abs(got - ref)))
    assert err < tol, err
    longer, _ = _chains(keys, 301, 57, manual=True, grad_block=16)
    assert float(jnp.max(jnp.abs(longer - ref))) > 100 * tol
    assert bool(jnp.all(jnp.isfinite(got)))


def test_the_reacher_s_manual_kernel_setting_is_its_xla_chain_also_with_a_traced_std():
    # sampler.kernel = "manual_difference" on the Reacher: the same posterior sample as jax.grad's chain
    # (same noise) to float32 rounding, for two likelihood stds vmapped as a variant group traces them;
    # another key moves it far beyond that. The setting needs an activation the hand-written gradient knows
    from programs import assert_moved, assert_same_function

    from lapsrl_mjx.agents import model_based
    from lapsrl_mjx.data import buffer
    from lapsrl_mjx.experiments import bandit, reacher
    from lapsrl_mjx.settings import build, update, with_unchecked

    cfg = build(
        reacher.Config, episodes=3, episode_length=5, hidden=8, fixed_steps=60, max_steps=60, step_size=2e-3
    )
    cfg = update(cfg, **{"prior.std": 0.5})
    carry = reacher.init(jax.random.key(0), cfg)
    rng = np.random.default_rng(1)
    rows = {"x": jnp.asarray(rng.normal(size=(12, 8)), jnp.float32)}
    rows["y"] = jnp.asarray(rng.normal(0, 0.3, size=(12, 4)), jnp.float32)
    carry = carry._replace(data=buffer.add(carry.data, rows), episode=jnp.asarray(2, jnp.int32))
    stds = jnp.asarray([0.3, 0.6], jnp.float32)

    def samples(kernel, key):
        def one(std):
            c = with_unchecked(update(cfg, **{"sampler.kernel": kernel}), {"likelihood_std": std})
            theta, info, _ = model_based.posterior_sample(key, carry, c, reacher.spec(c))
            return ravel_pytree(theta)[0], info["langevin_steps"]

        return jax.jit(jax.vmap(one))(stds)

    got, steps = samples("manual_difference", jax.random.key(3))
    want, steps_want = samples("xla", jax.random.key(3))
    other, _ = samples("manual_difference", jax.random.key(4))
    np.testing.assert_array_equal(np.asarray(steps), [60, 60])
    np.testing.assert_array_equal(np.asarray(steps), np.asarray(steps_want))
    assert_same_function(got, want, rtol=1e-4, atol=1e-5, err_msg="manual_difference against jax.grad")
    assert_moved(other, want, rtol=1e-4, atol=1e-5, err_msg="another key")
    assert_moved(got[1], got[0], rtol=1e-4, atol=1e-5, err_msg="another std")
    with pytest.raises(ValueError, match="sampler.kernel 'manual_difference' is the MLP model's"):
        build(bandit.Config, **{"sampler.kernel": "manual_difference"})
    with pytest.raises(ValueError, match="needs model.activation in"):
        update(cfg, **{"sampler.kernel": "manual_difference", "model.activation": "silu"})
    for removed in ("manual", "pallas"):  # the benchmarks' (benchmarks/studies/mlp_chain.py --grad)
        with pytest.raises(ValueError, match="must be one of 'xla', 'manual_difference', 'auto'"):
            update(cfg, **{"sampler.kernel": removed})
    # "auto" (the sweep's): the hand-written gradient with its difference in one pass on an accelerator,
    # jax.grad's on the CPU
    auto = update(cfg, **{"sampler.kernel": "auto"})
    want_on = ["xla", "manual_difference", "manual_difference"]
    assert [auto.sampler.kernel_on(b) for b in ("cpu", "gpu", "tpu")] == want_on
    want_auto = {} if jax.default_backend() == "cpu" else {"loglik_grad", "loglik_grad_difference"}
    assert set(model_based.kernel_options(auto, reacher.spec(auto))) == set(want_auto)


def test_named_dot_algorithms_reach_the_wide_layers():
    """Each name of ``mlp.PRECISIONS`` lowers to its dot algorithm in the wide layers (``tf32`` to float32
    on the CPU, which refuses TF32), so here every name gives float32's gradient."""
    sizes = (8, 128, 128, 4)
    flats, unravel, x, y, w = _problem(sizes, rows=50, points=2, seed=4)

    def grad(precision):
        def g(f):
            return mlp_grad.gaussian_loglik_grad(
                f, x, y, w, sizes=sizes, std=0.5, precision=precision, thin=0
            )

        return jax.jit(g)

    want = grad("highest")(flats)
    marks = {"highest": "HIGHEST", "tf32": "HIGHEST"}
    for name, mark in marks.items():
        text = grad(name).lower(flats).as_text()
        assert text.count(mark) >= 3, (name, mark)  # the wide layer's forward, backward and weight products
        got = grad(name)(flats)
        assert float(jnp.linalg.norm(got - want) / jnp.linalg.norm(want)) < 1e-5, name
    assert mlp.dot_precision("tf32", "gpu") == jax.lax.DotAlgorithmPreset.TF32_TF32_F32
    assert mlp.dot_precision("tf32", "cpu") == jax.lax.Precision.HIGHEST
    for removed in ("half", "bf16", "bf16_3x"):
        with pytest.raises(ValueError, match="precision"):
            mlp.dot_precision(removed)
