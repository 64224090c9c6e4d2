"""The Reacher MLP model (models/dynamics' likelihood, envs/reacher_model's arm): likelihood and prior
against scipy's closed forms, the fingertip's forward kinematics against MJX body positions, and a short
chained SARAH-LD run that lowers the training NLL."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from lapsrl_mjx.agents import model_based
from lapsrl_mjx.envs import reacher_model
from lapsrl_mjx.experiments import reacher
from lapsrl_mjx.models import dynamics, mlp, priors
from lapsrl_mjx.settings import build


def _tiny(key, out=4):
    return mlp.init(key, (reacher_model.IN_DIM, 3, out), "normal", std=0.7)


def test_log_likelihood_and_prior_match_closed_forms():
    theta = _tiny(jax.random.key(0))
    rng = np.random.default_rng(0)
    x = rng.normal(size=8).astype(np.float32)
    y = rng.normal(size=4).astype(np.float32)
    w1, b1 = np.asarray(theta[0].w, np.float64), np.asarray(theta[0].b, np.float64)
    w2, b2 = np.asarray(theta[1].w, np.float64), np.asarray(theta[1].b, np.float64)
    mean = np.tanh(x @ w1 + b1) @ w2 + b2
    want = stats.multivariate_normal(mean, 0.25 * np.eye(4)).logpdf(y)
    got = dynamics.log_likelihood(theta, {"x": jnp.asarray(x), "y": jnp.asarray(y)}, 0.5, "tanh")
    np.testing.assert_allclose(float(got), want, rtol=1e-5)
    flat = np.concatenate([w1.ravel(), b1, w2.ravel(), b2])
    want_prior = stats.norm(0.0, math.sqrt(0.1)).logpdf(flat).sum()
    got_prior = priors.log_prior(priors.Gaussian(0.0, math.sqrt(0.1)), theta)
    np.testing.assert_allclose(float(got_prior), want_prior, rtol=1e-5)
    # the experiment's config reads the paper's N(0, 0.1) as a variance
    assert reacher.Config().prior.record() == priors.Gaussian(0.0, math.sqrt(0.1))


def test_fingertip_matches_mjx_body_positions():
    from mujoco import mjx

    from lapsrl_mjx.experiments.reacher_common import environment

    env = environment()
    rng = np.random.default_rng(1)
    q = rng.uniform(-3.0, 3.0, size=(16, 2)).astype(np.float32)
    target = rng.uniform(-0.2, 0.2, size=(16, 2)).astype(np.float32)
    qpos = jnp.asarray(np.concatenate([q, target], axis=1))
    xpos = jax.jit(jax.vmap(lambda p: mjx.kinematics(env.model, env._data0.replace(qpos=p)).xpos))(qpos)
    tip_mjx = np.asarray(xpos[:, env._tip_id, :2])
    np.testing.assert_allclose(np.asarray(reacher_model.fingertip(jnp.asarray(q))), tip_mjx, atol=1e-6)
    # and the model's reward is Reacher-v5's: distance of that fingertip to the target plus control
    s = reacher_model.ArmState(jnp.asarray(q[0]), jnp.zeros(2), jnp.asarray(target[0]))
    a = jnp.asarray([0.3, -0.4])
    r = reacher_model.reward(s, a, s)
    np.testing.assert_allclose(float(r), -np.linalg.norm(tip_mjx[0] - target[0]) - 0.25, rtol=1e-5)


def test_delta_targets_invert_to_the_next_state():
    rng = np.random.default_rng(2)
    q, qv, qn, qvn = (jnp.asarray(rng.uniform(-1, 1, size=(5, 2)), jnp.float32) for _ in range(4))
    a = jnp.zeros((5, 2))
    y = reacher_model.targets(q, qv, qn, qvn)
    # a "network" that outputs exactly y: zero weights, bias y (one transition at a time)
    for i in range(5):
        net = (mlp.Dense(jnp.zeros((8, reacher_model.OUT_DIM)), y[i]),)
        q1, v1 = reacher_model.predict(net, q[i], qv[i], a[i], "tanh")
        np.testing.assert_allclose(np.asarray(q1), np.asarray(qn[i]), atol=1e-5)
        np.testing.assert_allclose(np.asarray(v1), np.asarray(qvn[i]), atol=1e-5)


def test_nonfinite_sample_falls_back_to_the_previous_one():
    old = _tiny(jax.random.key(3))
    new = jax.tree.map(lambda x: x + 1.0, old)
    bad = (new[0]._replace(w=new[0].w.at[0, 0].set(jnp.nan)), new[1])
    kept, finite = model_based.keep_finite(bad, old)
    assert not bool(finite)
    for a, b in zip(jax.tree.leaves(kept), jax.tree.leaves(old), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    kept, finite = model_based.keep_finite(new, old)
    assert bool(finite)
    np.testing.assert_array_equal(np.asarray(kept[1].b), np.asarray(new[1].b))


def test_short_chained_run_lowers_the_training_nll():
    cfg = build(
        reacher.Config, episodes=1, hidden=16, layers=2, fixed_steps=3000, max_steps=3000, step_size=2e-3
    )
    rng = np.random.default_rng(4)
    n = 20
    x = rng.uniform(-1, 1, size=(n, 8)).astype(np.float32)
    y = np.stack([x[:, 4], x[:, 5], 0.5 * x[:, 6], -0.5 * x[:, 7]], axis=1).astype(np.float32)
    carry = reacher.init(jax.random.key(5), build(reacher.Config, episodes=1, episode_length=n, hidden=16))
    from lapsrl_mjx.data import buffer

    data = buffer.add(carry.data, {"x": jnp.asarray(x), "y": jnp.asarray(y)})
    carry = carry._replace(data=data)

    def nll(th):
        return float(dynamics.mean_nll(th, data.data, data.count, 0.5, "tanh"))

    sample = jax.jit(lambda k, c: model_based.posterior_sample(k, c, cfg, reacher.spec(cfg)))
    first, info, nll_first = sample(jax.random.key(6), carry)
    second, _, _ = sample(jax.random.key(7), carry._replace(theta=first))
    start, after1, after2 = nll(carry.theta), nll(first), nll(second)
    print(f"training NLL: prior draw {start:.2f}, after one chain {after1:.2f}, chained {after2:.2f}")
    assert int(info["langevin_steps"]) == 3000
    np.testing.assert_allclose(float(nll_first), after1, rtol=1e-5)  # the train_nll metric is this NLL
    assert after1 < start - 1.0 and after2 < start - 1.0
    # the second chain starts where the first ended: it stays in the low-NLL region
    assert after2 < 0.5 * (start + after1)


def test_the_model_s_matmul_precision_reaches_the_sampler_and_the_planner():
    # "default" (TF32 where the GPU has it) and "highest" (float32): the setting is in the programs of
    # the likelihood's gradient and the planner's model step
    theta = _tiny(jax.random.key(0))
    row = {"x": jnp.ones(8), "y": jnp.ones(4)}
    arm = reacher_model.ArmState(jnp.zeros(2), jnp.zeros(2), jnp.zeros(2))
    for precision in ("default", "highest"):
        cfg = build(reacher.Config, episodes=2, hidden=3, layers=1, **{"model.precision": precision})
        grad = jax.jit(jax.grad(model_based.log_likelihood(cfg))).lower(theta, row).as_text()
        step = jax.jit(lambda th, s, a, c=cfg: model_based.model_step(th, c, reacher.spec(c))(s, a))
        planned = step.lower(theta, arm, jnp.zeros(2)).as_text()
        for text in (grad, planned):
            assert ("HIGHEST" in text) == (precision == "highest")
            assert "dot_general" in text
    if jax.default_backend() != "cpu":
        return  # elsewhere "default" may be TF32: other numbers
    # on the CPU both are float32: the same numbers
    values = [
        float(
            model_based.log_likelihood(build(reacher.Config, episodes=2, **{"model.precision": p}))(
                mlp.init(jax.random.key(1), (reacher_model.IN_DIM, 128, 128, 4), "normal", std=0.3), row
            )
        )
        for p in ("default", "highest")
    ]
    assert values[0] == values[1]
