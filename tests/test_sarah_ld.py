"""SARAH-LD (Algorithm 4) against exact posteriors.

Moment checks over many independent vmapped chains. Tolerances: each chain's last iterate is one
(approximately independent) draw, so the sample mean has Monte-Carlo standard error sd/sqrt(N) and
the sample variance var*sqrt(2/(N-1)) (Gaussian case). We allow 4 standard errors plus the known
discretisation bias of unadjusted Langevin with effective step h = eta/n on a Gaussian of precision
lam: stationary variance 1/(lam (1 - h lam / 2)), i.e. a relative bias of about h lam / 2.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.models import priors
from lapsrl_mjx.samplers import sarah_ld
from lapsrl_mjx.settings import build

NOISE = 0.5


def gaussian_ll(theta, x):
    z = (x - theta["mu"]) / NOISE
    return -0.5 * z * z


def _data(n, capacity, mean=0.3, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros(capacity, np.float32)
    x[:n] = rng.normal(mean, NOISE, n)
    return x


def _run(prior, x, n, eta, steps, chains, init=0.0, max_steps=None, seed=1):
    lp = lambda th: priors.log_prior(prior, th)

    def one(key):
        th, info = sarah_ld.sample(
            key,
            gaussian_ll,
            lp,
            jnp.asarray(x),
            n,
            {"mu": jnp.asarray(init, jnp.float32)},
            step_size=eta,
            num_steps=steps,
            max_steps=max_steps or steps,
        )
        return th["mu"], info

    keys = jax.random.split(jax.random.key(seed), chains)
    return jax.jit(jax.vmap(one))(keys)


def test_gaussian_posterior_moments():
    n, cap, chains = 50, 64, 4000
    x = _data(n, cap)
    lam = 1.0 + n / NOISE**2  # posterior precision
    post_mean = (x[:n].sum() / NOISE**2) / lam
    post_var = 1.0 / lam
    h_lam = 0.02
    eta = h_lam * n / lam  # effective step h = eta / n = h_lam / lam
    steps = int(8 / h_lam)  # contraction exp(-8) from the start at 0
    mu, info = _run(priors.Gaussian(0.0, 1.0), x, n, eta, steps, chains)
    mu = np.asarray(mu, np.float64)
    se_mean = math.sqrt(post_var / chains)
    assert abs(mu.mean() - post_mean) < 4 * se_mean + 1e-3 * abs(post_mean)
    rel_bias = h_lam / 2
    se_var = post_var * math.sqrt(2 / (chains - 1))
    assert abs(mu.var(ddof=1) - post_var) < 4 * se_var + 1.5 * rel_bias * post_var
    assert int(info.num_steps[0]) == steps and not bool(info.capped[0])


def test_bimodal_prior_matches_quadrature():
    # few data so that the posterior keeps both prior modes: prior 0.5 N(0, 0.5^2) + 0.5 N(1, 1)
    prior = priors.Mixture((0.5, 0.5), (0.0, 1.0), (0.5, 1.0))
    n, cap, chains = 3, 8, 4000
    x = _data(n, cap, mean=0.6, seed=3)
    grid = np.linspace(-4, 5, 20001)
    logp = np.log(0.5 * np.exp(-0.5 * (grid / 0.5) ** 2) / 0.5 + 0.5 * np.exp(-0.5 * (grid - 1) ** 2))
    logp += (-0.5 * ((x[:n, None] - grid[None]) / NOISE) ** 2).sum(0)
    w = np.exp(logp - logp.max())
    w /= w.sum()
    q_mean = (w * grid).sum()
    q_var = (w * (grid - q_mean) ** 2).sum()
    q_tail = w[grid > 1.0].sum()
    lam_max = 1 / 0.25 + n / NOISE**2  # largest curvature of -log posterior
    h_lam = 0.02
    eta = h_lam * n / lam_max
    steps = 4000
    mu, _ = _run(prior, x, n, eta, steps, chains, init=0.5)
    mu = np.asarray(mu, np.float64)
    sd = math.sqrt(q_var)
    assert abs(mu.mean() - q_mean) < 4 * sd / math.sqrt(chains) + 0.01 * sd
    # non-Gaussian: se of the variance estimate from the fourth moment, plus the discretisation bias
    m4 = (w * (grid - q_mean) ** 4).sum()
    se_var = math.sqrt((m4 - q_var**2) / chains)
    assert abs(mu.var(ddof=1) - q_var) < 4 * se_var + h_lam * q_var
    se_tail = math.sqrt(q_tail * (1 - q_tail) / chains)
    assert abs((mu > 1.0).mean() - q_tail) < 4 * se_tail + 0.01


def test_no_data_samples_the_prior():
    x = np.zeros(8, np.float32)
    mu, info = _run(priors.Gaussian(2.0, 0.5), x, 0, 0.01, 3000, 3000)
    mu = np.asarray(mu, np.float64)
    assert abs(mu.mean() - 2.0) < 4 * 0.5 / math.sqrt(3000)
    assert abs(mu.std() - 0.5) < 0.05
    assert int(info.grad_evals[0]) == 0  # no per-datum gradients without data


def test_cap_and_traced_steps_do_not_retrace():
    x = _data(20, 32)
    traces = []

    def f(key, n, eta, steps):
        traces.append(1)
        return sarah_ld.sample(
            key,
            gaussian_ll,
            lambda th: priors.log_prior(priors.Gaussian(), th),
            jnp.asarray(x),
            n,
            {"mu": jnp.zeros(())},
            step_size=eta,
            num_steps=steps,
            max_steps=50,
        )

    g = jax.jit(f)
    _, i1 = g(jax.random.key(0), 20, 1e-3, 30.0)
    _, i2 = g(jax.random.key(1), 10, 2e-3, 1e6)
    assert len(traces) == 1  # n, step size and steps are traced
    assert int(i1.num_steps) == 30 and not bool(i1.capped)
    assert int(i2.num_steps) == 50 and bool(i2.capped) and float(i2.requested_steps) == 1e6


def test_pytree_parameters_and_padding_ignored():
    # a two-leaf parameter pytree; padding rows hold garbage and must not change the result
    x_clean = _data(10, 16)
    x_dirty = x_clean.copy()
    x_dirty[10:] = 1e6

    def ll(theta, xi):
        return -0.5 * ((xi - theta["a"] - theta["b"][0]) / NOISE) ** 2

    def run(x):
        return sarah_ld.sample(
            jax.random.key(0),
            ll,
            lambda th: priors.log_prior(priors.Gaussian(), th),
            jnp.asarray(x),
            10,
            {"a": jnp.zeros(()), "b": jnp.zeros((1,))},
            step_size=1e-3,
            num_steps=200,
            max_steps=200,
        )[0]

    a, b = run(x_clean), run(x_dirty)
    assert jax.tree.structure(a) == jax.tree.structure({"a": 0, "b": 0})
    np.testing.assert_array_equal(np.asarray(a["a"]), np.asarray(b["a"]))
    assert np.isfinite(np.asarray(a["b"])).all()


@pytest.mark.parametrize("n,want", [(1, 1), (4, 2), (5, 3), (400, 20), (401, 21)])
def test_ceil_sqrt(n, want):
    assert int(sarah_ld._ceil_sqrt(jnp.asarray(n))) == want


# --- Tests where SARAH's minibatch recursion matters -----------------------------------------------
#
# In the Gaussian-mean model above every datum's log-likelihood has the same Hessian, so SARAH's
# minibatch difference cancels the data exactly: the tests below use models where it does not (the
# bandit's one-hot design, a random regression design), check the exact equality with plain Langevin
# where it must hold, the padding rows, and count gradient evaluations independently of the sampler.


def test_equal_hessian_model_equals_hand_written_langevin():
    # theta in R^3, x_i ~ N(theta, NOISE^2 I), prior N(m0, s0^2 I): grad f_i(a) - grad f_i(b) is
    # (a - b) / NOISE^2 plus the prior part for every i, so the SARAH estimate v_k is the full gradient
    # at theta_k and the chain is unadjusted Langevin with noise fold_in(key, 2k), whatever the epoch
    # length or the minibatches.
    n, cap, steps, eta = 10, 16, 25, 0.05
    m0, s0 = 0.2, 1.5
    rng = np.random.default_rng(5)
    x = np.zeros((cap, 3), np.float32)
    x[:n] = rng.normal(0.7, NOISE, (n, 3))
    key = jax.random.key(42)

    def ll(theta, xi):
        return -0.5 * jnp.sum(((xi - theta) / NOISE) ** 2)

    def lp(theta):
        return -0.5 * jnp.sum(((theta - m0) / s0) ** 2)

    def sarah(epoch_length):
        th, _ = sarah_ld.sample(
            key,
            ll,
            lp,
            jnp.asarray(x),
            n,
            jnp.zeros(3, jnp.float32),
            step_size=eta,
            num_steps=steps,
            max_steps=steps,
            epoch_length=epoch_length,
        )
        return np.asarray(th, np.float64)

    # the hand-written chain (float64): theta <- theta + (eta/n) grad log posterior + sqrt(2 eta / n) eps_k
    theta = np.zeros(3)
    for k in range(steps):
        grad_log_post = (x[:n] - theta).sum(0) / NOISE**2 + (m0 - theta) / s0**2
        eps = np.asarray(jax.random.normal(jax.random.fold_in(key, 2 * k), (3,), jnp.float32), np.float64)
        theta = theta + eta / n * grad_log_post + math.sqrt(2 * eta / n) * eps
    for m in (None, 1, 4, 100):  # default ceil(sqrt(10)) = 4; 1: full gradients only; 100: one epoch
        np.testing.assert_allclose(sarah(m), theta, rtol=2e-5, atol=2e-5, err_msg=f"epoch_length={m}")


def _vmapped(ll, lp, data, n, init, eta, steps, chains, seed=11, epoch_length=None):
    def one(key):
        return sarah_ld.sample(
            key,
            ll,
            lp,
            data,
            n,
            init,
            step_size=eta,
            num_steps=steps,
            max_steps=steps,
            epoch_length=epoch_length,
        )[0]

    data = jax.tree.map(jnp.asarray, data)
    keys = jax.random.split(jax.random.key(seed), chains)
    return np.asarray(jax.jit(jax.vmap(one))(keys), np.float64)


def _ula_cov(precision: np.ndarray, h: float) -> np.ndarray:
    """Stationary covariance of unadjusted Langevin, step h, on a Gaussian of this precision:
    S = (I - h P) S (I - h P) + 2 h I  gives  S = (P - h P^2 / 2)^{-1}."""
    return np.linalg.inv(precision - h * precision @ precision / 2)


def _check_gaussian_moments(samples, mean, cov, slack):
    """Mean and covariance of N iid chains' last iterates against a Gaussian target.

    The bandit's and the regression's tests below failed when the minibatch was the buffer's first rows
    instead of a uniform draw, or when the recursion's old iterate was the new one (checked by hand).

    Each chain is an independent draw (effective sample size N = number of chains), so the sample mean
    has standard error sqrt(diag(cov) / N) and the (i, j) sample covariance sqrt((S_ii S_jj + S_ij^2) / N).
    Allowed: 4 standard errors plus ``slack`` * the marginal sd (mean) or variance scale (cov), the bias
    of SARAH-LD's step-size-dependent gradient error beyond plain Langevin's, which the target already has.
    """
    N = samples.shape[0]
    sd = np.sqrt(np.diag(cov))
    np.testing.assert_array_less(np.abs(samples.mean(0) - mean), 4 * sd / math.sqrt(N) + slack * sd)
    emp = np.cov(samples, rowvar=False)
    se = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / N)
    np.testing.assert_array_less(np.abs(emp - cov), 4 * se + slack * np.outer(sd, sd))


@pytest.mark.parametrize("epoch_length", [None, 50])
def test_bandit_one_hot_likelihood_matches_conjugate_posterior(epoch_length):
    # two arms pulled unequally (28 then 7 rows, in blocks as a bandit's episodes add them): datum i's
    # Hessian is e_arm e_arm' / sigma^2, so minibatch differences do not cancel. The paper's epoch
    # length ceil(sqrt(n)) = 6 and a long one (50), where v rests on the minibatch recursion longer.
    from lapsrl_mjx.experiments import bandit

    ll = bandit.log_likelihood(build(bandit.Config, likelihood_std=NOISE))
    arms = np.array([0] * 28 + [1] * 7, np.int32)
    n, cap = len(arms), 48
    rng = np.random.default_rng(2)
    rewards = np.where(arms == 0, 0.0, 0.1) + NOISE * rng.normal(size=n)
    data = {"arm": np.zeros(cap, np.int32), "reward": np.zeros(cap, np.float32)}
    data["arm"][:n], data["reward"][:n] = arms, rewards
    s0 = 1.0
    lp = lambda th: priors.log_prior(priors.Gaussian(0.0, s0), th)
    # exact posterior, per arm (independent): precision 1/s0^2 + n_a/sigma^2, mean sum_a/sigma^2 / precision
    count = np.array([(arms == a).sum() for a in (0, 1)])
    total = np.array([rewards[arms == a].sum() for a in (0, 1)])
    prec = 1 / s0**2 + count / NOISE**2
    mean = total / NOISE**2 / prec
    h = 0.05 / prec.max()  # effective step eta / n: h * lambda_max = 0.05
    steps = int(8 * prec.max() / (0.05 * prec.min()))  # contraction exp(-8) on the flattest arm
    th = _vmapped(ll, lp, data, n, jnp.zeros(2, jnp.float32), h * n, steps, 4000, epoch_length=epoch_length)
    _check_gaussian_moments(th, mean, _ula_cov(np.diag(prec), h), slack=0.01)


def test_linear_regression_random_design_matches_exact_posterior():
    # y_i = w . x_i + e, e ~ N(0, sigma^2), x_i with unequal scales: Hessians x_i x_i' / sigma^2 differ
    p, n, cap = 3, 40, 64
    rng = np.random.default_rng(4)
    X = np.zeros((cap, p), np.float32)
    X[:n] = rng.normal(size=(n, p)) * np.array([1.0, 0.6, 0.4]) + np.array([0.3, 0.0, 0.0])
    w_true = np.array([0.5, -1.0, 2.0])
    y = np.zeros(cap, np.float32)
    y[:n] = X[:n] @ w_true + NOISE * rng.normal(size=n)
    Xn, yn = X[:n].astype(np.float64), y[:n].astype(np.float64)
    prec = np.eye(p) + Xn.T @ Xn / NOISE**2  # prior N(0, I)
    mean = np.linalg.solve(prec, Xn.T @ yn / NOISE**2)

    def ll(w, row):
        return -0.5 * ((row["y"] - w @ row["x"]) / NOISE) ** 2

    lp = lambda w: priors.log_prior(priors.Gaussian(0.0, 1.0), w)
    eig = np.linalg.eigvalsh(prec)
    h = 0.05 / eig.max()
    steps = int(8 * eig.max() / (0.05 * eig.min()))
    data = {"x": jnp.asarray(X), "y": jnp.asarray(y)}
    w = _vmapped(ll, lp, data, n, jnp.zeros(p, jnp.float32), h * n, steps, 4000)
    _check_gaussian_moments(w, mean, _ula_cov(prec, h), slack=0.01)


def test_padding_rows_are_never_drawn():
    # 6 valid rows in a buffer of 64. Padding that would move the chain if it were ever drawn into a
    # minibatch or the full gradient (the other arm, a huge reward) against zero padding: bit-equal.
    from lapsrl_mjx.experiments import bandit

    ll = bandit.log_likelihood(build(bandit.Config, likelihood_std=NOISE))
    n, cap = 6, 64
    clean = {"arm": np.zeros(cap, np.int32), "reward": np.zeros(cap, np.float32)}
    clean["arm"][:n] = [0, 0, 1, 0, 1, 0]
    clean["reward"][:n] = [0.1, -0.2, 0.3, 0.0, 0.5, 0.2]
    dirty = {"arm": clean["arm"].copy(), "reward": clean["reward"].copy()}
    dirty["arm"][n:], dirty["reward"][n:] = 1, 1e6
    lp = lambda th: priors.log_prior(priors.Gaussian(), th)
    a = _vmapped(ll, lp, clean, n, jnp.zeros(2, jnp.float32), 0.01, 300, 16)
    b = _vmapped(ll, lp, dirty, n, jnp.zeros(2, jnp.float32), 0.01, 300, 16)
    assert np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    "n,cap,steps,epoch_length", [(9, 9, 10, None), (16, 16, 7, None), (5, 5, 12, 3), (0, 4, 5, None)]
)
def test_grad_evals_counts_every_per_datum_gradient(n, cap, steps, epoch_length):
    # Count the likelihood's evaluations inside the sampler with a host callback. With capacity == n
    # every evaluated row is a real datum (the full gradient's masked rows are all valid and the
    # minibatch cap ceil(sqrt(capacity)) equals B), so the count is the paper's gradient complexity.
    calls = [0]

    def ll(theta, xi):
        jax.debug.callback(lambda _: calls.__setitem__(0, calls[0] + 1), xi)
        return -0.5 * ((xi - theta["mu"]) / NOISE) ** 2

    x = jnp.linspace(-1.0, 1.0, cap)
    _, info = jax.jit(
        lambda key: sarah_ld.sample(
            key,
            ll,
            lambda th: priors.log_prior(priors.Gaussian(), th),
            x,
            n,
            {"mu": jnp.zeros(())},
            step_size=1e-3,
            num_steps=steps,
            max_steps=steps,
            epoch_length=epoch_length,
        )
    )(jax.random.key(0))
    jax.effects_barrier()
    want = calls[0] if n > 0 else 0  # with no data the rows evaluated are padding, weighted zero
    assert int(info.grad_evals) == want and (n == 0 or want > 0)
