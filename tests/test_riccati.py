"""DARE by doubling and Newton against scipy's solve_discrete_are; unstabilisable models fall back safely."""

import inspect
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from lapsrl_mjx.planners.riccati import dare_residual, lqr_action, solve_dare

Q = np.diag([1.0, 1.0, 10.0, 1.0])
R = np.array([[1.0]])
RESIDUAL_TOL = inspect.signature(solve_dare).parameters["residual_tol"].default
EPS = float(np.finfo(np.float32).eps)

# Two models PSRL sampled in the Cartpole sweep (sweeps/cartpole.toml, psrl, rerun on a 2-core AMD EPYC with
# AVX-512): seed 12, episode 6 (that seed's run equals the record's up to episode 31) and seed 38, episode 30.
# Stabilisable, cond(P) 8.2e4 and 7.7e4; the doubling alone left them a relative residual (max|P|
# normalisation) of 2.7e-2 and 1.2e-2 against its bound of 1e-2, so both episodes fell back to the zero
# action, there and in the record (benchmarks/studies/riccati_fallbacks.py lists them).
CARTPOLE_SAMPLES = [
    (
        [
            [1.4813732, -0.19209631, -0.01811169, -0.17071107],
            [-0.045471977, 1.5658722, -0.9292283, 0.4508469],
            [-0.09867234, 0.17481741, 1.6476433, 0.09969309],
            [0.16920424, 0.34455, 0.40795323, 1.11859],
        ],
        [0.17306083, 0.47754467, -0.12660041, -0.7024585],
    ),
    (
        [
            [0.97891384, 0.052807957, -0.2714176, 0.01208384],
            [-0.052748464, 1.0392683, 0.09932445, 0.030458206],
            [0.3576364, -0.32276204, 1.5691457, -0.23092946],
            [-0.16354515, 0.1788284, -0.43240666, 1.1582854],
        ],
        [-0.026937427, 0.25170556, 0.0055371122, -0.26422805],
    ),
]


def _random_systems(rng, num):
    """Random (A, B), 4x4 / 4x1; generic B makes them controllable, many have unstable A."""
    As = rng.normal(size=(num, 4, 4)) * 0.5 + np.eye(4) * 0.3
    Bs = rng.normal(size=(num, 4, 1))
    return As, Bs


def _hard_system(rng, m):
    """A stabilisable (A, B), 4 x 4 / 4 x m, of one of three kinds: generic; an unstable real mode that B
    barely reaches (its left eigenvector's part of B scaled by 10^-U(0, 4)); a complex pair of radius
    U(0.97, 1.03) that B barely reaches (scaled by 10^-U(0, 3))."""
    kind = rng.integers(3)
    if kind == 0:
        return rng.normal(size=(4, 4)) * 0.5 + np.eye(4) * 0.3, rng.normal(size=(4, m))
    V = rng.normal(size=(4, 4))
    D = np.diag(rng.uniform(-1.2, 1.2, size=4))
    if kind == 1:
        D[0, 0] = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 1.4)
        weak, delta = 1, 10 ** rng.uniform(-4, 0)
    else:
        r, th = rng.uniform(0.97, 1.03), rng.uniform(0.05, 1.0)
        D[:2, :2] = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        weak, delta = 2, 10 ** rng.uniform(-3, 0)
    W = np.linalg.inv(V)[:weak]  # left (real Schur) basis of the weak modes
    B = rng.normal(size=(4, m))
    B = B - (1 - delta) * W.T @ np.linalg.solve(W @ W.T, W @ B)
    return V @ D @ np.linalg.inv(V), B


def _stabilisable_systems(rng, num, Q, R, cond_max=1e5):
    """``(As, Bs, Ps)``: ``num`` float32 systems of ``_hard_system``'s kinds with a stabilising solution of
    cond(P) <= cond_max (scipy, float64, on the float32 values), at most a quarter with cond(P) < 1e3."""
    As, Bs, Ps = [], [], []
    easy = 0  # systems with cond(P) < 1e3, at most a quarter
    while len(As) < num:
        A, B = (x.astype(np.float32).astype(np.float64) for x in _hard_system(rng, R.shape[0]))
        try:
            P = scipy.linalg.solve_discrete_are(A, B, Q, R)
        except (np.linalg.LinAlgError, ValueError):
            continue
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        c = np.linalg.cond(P)
        if np.abs(np.linalg.eigvals(A - B @ K)).max() < 1 and c <= cond_max and (c >= 1e3 or easy < num // 4):
            easy += c < 1e3
            As.append(A), Bs.append(B), Ps.append(P)
    return np.array(As), np.array(Bs), np.array(Ps)


def _closed_loop(A, B, Q, R, P):
    """``(K, A_cl, size)`` of P in float64; ``size`` is the largest entry of ``|Q| + |K|'|R||K| +
    |A_cl|'|P||A_cl| + |P|``, the magnitude of the DARE's terms in closed-loop form."""
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    A_cl = A - B @ K
    absK, absA = np.abs(K), np.abs(A_cl)
    return K, A_cl, (np.abs(Q) + absK.T @ np.abs(R) @ absK + absA.T @ np.abs(P) @ absA + np.abs(P)).max()


def _residual64(A, B, Q, R, P):
    """``dare_residual`` in float64: the closed-loop residual over the size of the equation's terms."""
    K, A_cl, size = _closed_loop(A, B, Q, R, P)
    return np.abs(Q + K.T @ R @ K + A_cl.T @ P @ A_cl - P).max() / size


def _condition(A, B, Q, R, P):
    """Condition number of the DARE at its solution P (float64): a residual of relative size ``e`` (as
    ``dare_residual``) moves P by up to about ``_condition * e`` relative, ``||(I - A_cl' (x) A_cl')^{-1}||``
    times the terms' size over ``max|P|``. Near cond(P) for a near-normal closed loop; on the systems
    below up to 1e4 times cond(P), so cond(P) * eps alone does not bound a float32 solution's error."""
    _, A_cl, size = _closed_loop(A, B, Q, R, P)
    L = np.eye(A.shape[0] ** 2) - np.kron(A_cl.T, A_cl.T)
    return np.linalg.norm(np.linalg.inv(L), 2) * size / np.abs(P).max()


def _check_against_scipy(As, Bs, Qm, Rm, Ps):
    """Every system certified, also with its entries moved by a few ulps, with a residual <= residual_tol /
    10 (float32 and float64), a stable closed loop, and P and K within the DARE's condition number times
    float32's eps of scipy's."""
    solve = jax.jit(
        jax.vmap(lambda a, b: solve_dare(a, b, jnp.asarray(Qm, jnp.float32), jnp.asarray(Rm, jnp.float32)))
    )
    A32, B32 = jnp.asarray(As, jnp.float32), jnp.asarray(Bs, jnp.float32)
    P, K, ok = solve(A32, B32)
    assert bool(jnp.all(ok)), np.nonzero(~np.asarray(ok))[0]
    # the certificate does not hang on the last bits: two copies of the systems with every entry moved by up
    # to 2 units in the last place (as another CPU's rounding might move them) are all certified too
    rng = np.random.default_rng(0)

    def nudged(x):
        copies = [x * (1 + rng.integers(-2, 3, x.shape) * 2.0**-23) for _ in range(2)]
        return jnp.asarray(np.concatenate(copies), jnp.float32)

    assert bool(jnp.all(solve(nudged(As), nudged(Bs))[2]))
    res32 = np.asarray(
        jax.vmap(
            lambda a, b, p: dare_residual(a, b, jnp.asarray(Qm, jnp.float32), jnp.asarray(Rm, jnp.float32), p)
        )(A32, B32, P)
    )
    assert res32.max() <= RESIDUAL_TOL / 10, res32.max()
    P, K = np.asarray(P, np.float64), np.asarray(K, np.float64)
    for A, B, P_ref, P_i, K_i in zip(As, Bs, Ps, P, K, strict=True):
        assert _residual64(A, B, Qm, Rm, P_i) <= RESIDUAL_TOL / 10
        assert np.abs(np.linalg.eigvals(A - B @ K_i)).max() < 1.0
        K_ref = np.linalg.solve(Rm + B.T @ P_ref @ B, B.T @ P_ref @ A)
        tol = _condition(A, B, Qm, Rm, P_ref) * EPS
        assert np.linalg.norm(P_i - P_ref) <= tol * np.linalg.norm(P_ref)
        assert np.linalg.norm(K_i - K_ref) <= tol * np.linalg.norm(K_ref)
    return res32


@pytest.mark.parametrize("m", [1, 2])
def test_ill_conditioned_systems_certified_with_margin(m):
    """Near-uncontrollable and near-unit-circle modes up to cond(P) = 1e5: all certified, with a residual a
    tenth of the bound or less, and as accurate as float32 allows (margins that no CPU's rounding moves)."""
    Qm, Rm = (Q, R) if m == 1 else (np.eye(4), np.diag([0.1, 1.0]))
    As, Bs, Ps = _stabilisable_systems(np.random.default_rng(10 + m), 100, Qm, Rm)
    conds = np.linalg.cond(Ps)
    assert (conds > 1e4).sum() >= 15 and conds.max() > 5e4  # the ill-conditioned range is covered
    _check_against_scipy(As, Bs, Qm, Rm, Ps)


def test_cartpole_samples_rejected_before_are_certified():
    """The two Cartpole samples that the doubling alone left above its residual bound (issue 62, part 4)."""
    As = np.array([np.asarray(a, np.float32) for a, _ in CARTPOLE_SAMPLES], np.float64)
    Bs = np.array([np.asarray(b, np.float32)[:, None] for _, b in CARTPOLE_SAMPLES], np.float64)
    Ps = np.array([scipy.linalg.solve_discrete_are(a, b, Q, R) for a, b in zip(As, Bs, strict=True)])
    assert np.all((np.linalg.cond(Ps) > 5e4) & (np.linalg.cond(Ps) < 1e5))
    _check_against_scipy(As, Bs, Q, R, Ps)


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
    # modes on the unit circle that B cannot reach (a rotation, the identity): the doubling stays finite
    # (H_k grows like 2^k), but no gain stabilises them
    rot = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    A_rot = jnp.asarray(scipy.linalg.block_diag(rot, np.diag([0.5, 1.5])), jnp.float32)
    for A_marginal, B_m in [(A_rot, jnp.array([[0.0], [0.0], [1.0], [1.0]])), (jnp.eye(4), B_zero)]:
        P, K, ok = solve(A_marginal, B_m)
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


def test_products_at_full_float32_precision():
    """XLA's default may take TF32 products on a GPU: every product of the solver asks for HIGHEST."""
    solve = jax.jit(lambda a, b: solve_dare(a, b, jnp.asarray(Q, jnp.float32), jnp.asarray(R, jnp.float32)))
    dots = re.findall(r"dot_general[^\n]*", solve.lower(jnp.eye(4), jnp.ones((4, 1))).as_text())
    assert len(dots) > 10 and all("precision = [HIGHEST, HIGHEST]" in d for d in dots)
