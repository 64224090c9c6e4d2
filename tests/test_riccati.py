"""DARE by doubling against scipy.linalg.solve_discrete_are; unstabilisable models fall back safely."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from lapsrl_mjx.planners.riccati import dare_residual, lqr_action, solve_dare

Q = np.diag([1.0, 1.0, 10.0, 1.0])
R = np.array([[1.0]])


def _random_systems(rng, num):
    """Random (A, B), 4x4 / 4x1; generic B makes them controllable, many have unstable A."""
    As = rng.normal(size=(num, 4, 4)) * 0.5 + np.eye(4) * 0.3
    Bs = rng.normal(size=(num, 4, 1))
    return As, Bs


def test_matches_scipy_on_random_stabilisable_systems():
    rng = np.random.default_rng(0)
    As, Bs = _random_systems(rng, 64)
    idx, refs = [], []
    for i, (A, B) in enumerate(zip(As, Bs, strict=True)):
        P_ref = scipy.linalg.solve_discrete_are(A, B, Q, R)
        # float32 accuracy of P is ~ cond(P) * 1e-7: compare tightly on cond(P) <= 1e4 only
        if np.linalg.cond(P_ref) <= 1e4:
            idx.append(i)
            refs.append(P_ref)
    assert len(idx) >= 30
    solve = jax.jit(jax.vmap(lambda a, b: solve_dare(a, b, jnp.asarray(Q), jnp.asarray(R))))
    P, K, ok = solve(jnp.asarray(As, jnp.float32), jnp.asarray(Bs, jnp.float32))
    # all 64 (ill-conditioned ones included) are certified and stabilise their model
    assert bool(jnp.all(ok))
    rho = np.abs(np.linalg.eigvals(As - Bs @ np.asarray(K, np.float64))).max(axis=-1)
    assert np.all(rho < 1.0)
    num_unstable = 0
    for j, i in enumerate(idx):
        P_ref = refs[j]
        K_ref = np.linalg.solve(R + Bs[i].T @ P_ref @ Bs[i], Bs[i].T @ P_ref @ As[i])
        rel = np.linalg.norm(np.asarray(P[i]) - P_ref) / np.linalg.norm(P_ref)
        assert rel < 1e-3, (i, rel)
        np.testing.assert_allclose(np.asarray(K[i]), K_ref, rtol=2e-3, atol=2e-3 * np.abs(K_ref).max())
        num_unstable += np.max(np.abs(np.linalg.eigvals(As[i]))) > 1.0
    assert num_unstable >= 5  # the check covers open-loop unstable systems


def test_lqr_action_and_residual():
    A = jnp.array([[1.0, 0.1], [0.0, 1.0]])
    B = jnp.array([[0.0], [0.1]])
    Q2, R1 = jnp.eye(2), jnp.eye(1)
    P, K, ok = solve_dare(A, B, Q2, R1)
    assert bool(ok) and float(dare_residual(A, B, Q2, R1, P)) < 1e-4
    s = jnp.array([1.0, -2.0])
    np.testing.assert_allclose(np.asarray(lqr_action(K, s)), -np.asarray(K) @ np.asarray(s), rtol=1e-6)
    P_ref = scipy.linalg.solve_discrete_are(np.asarray(A), np.asarray(B), np.eye(2), np.eye(1))
    np.testing.assert_allclose(np.asarray(P), P_ref, rtol=1e-4)


def test_unstabilisable_model_falls_back_without_nans():
    """B = 0 with unstable A (e.g. a sampled model): converged=False, zero P and K, no NaN."""
    A_unstable = jnp.diag(jnp.array([1.5, 0.5, 2.0, -1.2]))
    B_zero = jnp.zeros((4, 1))
    solve = jax.jit(lambda a, b: solve_dare(a, b, jnp.asarray(Q), jnp.asarray(R)))
    P, K, ok = solve(A_unstable, B_zero)
    assert not bool(ok)
    assert bool(jnp.all(P == 0)) and bool(jnp.all(K == 0))
    assert bool(jnp.all(lqr_action(K, jnp.ones(4)) == 0))  # fallback: zero action
    # uncontrollable unstable mode with a nonzero B: still no crash, flag set
    B_partial = jnp.array([[1.0], [0.0], [0.0], [0.0]])
    P, K, ok = solve(A_unstable, B_partial)
    assert not bool(ok) and bool(jnp.all(jnp.isfinite(P))) and bool(jnp.all(jnp.isfinite(K)))
    # a huge sampled model overflows float32: same outcome
    P, K, ok = solve(jnp.full((4, 4), 1e20), jnp.full((4, 1), 1e-30))
    assert not bool(ok) and bool(jnp.all(jnp.isfinite(K)))
    # NaN in the model itself
    P, K, ok = solve(A_unstable.at[0, 0].set(jnp.nan), B_partial)
    assert not bool(ok) and bool(jnp.all(K == 0))
    # B = 0 with a stable A is solvable (K = 0, P = Lyapunov solution)
    A_stable = jnp.diag(jnp.array([0.5, 0.2, -0.3, 0.9]))
    P, K, ok = solve(A_stable, B_zero)
    assert bool(ok) and bool(jnp.all(K == 0))
    P_ref = scipy.linalg.solve_discrete_lyapunov(np.asarray(A_stable).T, Q)
    np.testing.assert_allclose(np.asarray(P), P_ref, rtol=1e-4)


def test_vmap_mixed_batch():
    """A batch mixing solvable and unsolvable models: per-element flags, all finite."""
    rng = np.random.default_rng(1)
    As, Bs = _random_systems(rng, 4)
    As = np.concatenate([As, np.diag([1.5, 0.5, 2.0, -1.2])[None]])
    Bs = np.concatenate([Bs, np.zeros((1, 4, 1))])
    P, K, ok = jax.vmap(lambda a, b: solve_dare(a, b, jnp.asarray(Q), jnp.asarray(R)))(
        jnp.asarray(As, jnp.float32), jnp.asarray(Bs, jnp.float32)
    )
    assert ok.shape == (5,) and not bool(ok[-1])
    assert bool(jnp.all(jnp.isfinite(P))) and bool(jnp.all(jnp.isfinite(K)))
