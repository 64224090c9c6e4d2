"""Discrete-time infinite-horizon LQR through the discrete algebraic Riccati equation (DARE).

For ``s' = A s + B a`` and stage cost ``s'Qs + a'Ra`` the optimal policy is ``a = -K s`` with

    P = Q + A'PA - A'PB (R + B'PB)^{-1} B'PA,        K = (R + B'PB)^{-1} B'PA.

``solve_dare`` uses the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin & Wang 2004):
with ``A_0 = A``, ``G_0 = B R^{-1} B'``, ``H_0 = Q``,

    W_k     = (I + G_k H_k)^{-1}
    A_{k+1} = A_k W_k A_k
    G_{k+1} = G_k + A_k W_k G_k A_k'
    H_{k+1} = H_k + A_k' H_k W_k A_k          (H_k -> P)

Iteration ``k`` holds the ``2^k``-step Riccati value, so convergence is quadratic for stabilisable
``(A, B)`` with ``Q > 0``; it runs in a ``lax.while_loop`` bounded by ``max_iters`` that stops early on
convergence or on a non-finite iterate. Everything is jittable and vmappable (e.g. over seeds).

Sampled models may be unstabilisable (e.g. ``B ~ 0`` with unstable ``A``): ``H_k`` then blows up or
never settles. ``solve_dare`` never raises and never returns NaN: it returns ``converged=False``
with ``P = 0`` and ``K = 0``, so the policy ``a = -K s`` is the documented safe fallback, the
**zero action** (no push). ``converged=True`` certifies: the iteration settled (relative change
``< tol``), all values are finite, the DARE residual is small relative to ``|P|`` and ``P`` is
positive definite (Cholesky); with ``Q > 0`` the Lyapunov identity
``P - A_cl' P A_cl = Q + K'RK > 0`` then implies that ``A_cl = A - BK`` is stable for the model.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _sym(x: jax.Array) -> jax.Array:
    return 0.5 * (x + x.T)


def _maxabs(x: jax.Array) -> jax.Array:
    # max-abs norm: unlike the Frobenius norm it cannot overflow for finite entries
    return jnp.max(jnp.abs(x))


def dare_residual(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array, P: jax.Array) -> jax.Array:
    """Relative residual ``max|Q + A'PA - A'PB (R + B'PB)^{-1} B'PA - P| / max|P|``.

    Computed on ``P / max|P|`` (with ``Q``, ``R`` scaled alike) so that large ``P`` cannot overflow.
    """
    scale = jnp.maximum(_maxabs(P), jnp.finfo(P.dtype).tiny)
    Ps, Qs, Rs = P / scale, Q / scale, R / scale
    BtPA = B.T @ Ps @ A
    rhs = Qs + A.T @ Ps @ A - BtPA.T @ jnp.linalg.solve(Rs + B.T @ Ps @ B, BtPA)
    return _maxabs(rhs - Ps)


def solve_dare(
    A: jax.Array,
    B: jax.Array,
    Q: jax.Array,
    R: jax.Array,
    *,
    max_iters: int = 60,
    tol: float = 1e-6,
    residual_tol: float = 1e-2,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Stabilising DARE solution and LQR gain by doubling (SDA).

    Args:
        A: ``[n, n]`` dynamics matrix.
        B: ``[n, m]`` input matrix.
        Q: ``[n, n]`` state cost, symmetric positive definite.
        R: ``[m, m]`` input cost, symmetric positive definite.
        max_iters: static bound on doubling steps (step ``k`` covers a ``2^k``-step horizon).
        tol: convergence when ``max|H_{k+1} - H_k| <= tol * max|H_{k+1}|``.
        residual_tol: accepted relative DARE residual (``dare_residual``) of the returned ``P``; in
            float32 even the exact ``P`` of a problem with ``cond(P) ~ 1e5`` has a residual ~1e-3.

    Returns:
        ``(P, K, converged)``: ``P`` ``[n, n]``, ``K`` ``[m, n]`` (policy ``a = -K s``) and a bool
        scalar. When ``converged`` is false, ``P`` and ``K`` are zeros (safe fallback: zero action).
    """
    n = A.shape[0]
    eye = jnp.eye(n, dtype=A.dtype)
    G0 = _sym(B @ jnp.linalg.solve(R, B.T))
    H0 = _sym(Q)

    def cond(c):
        k, _, _, _, done, finite = c
        return (k < max_iters) & ~done & finite

    def body(c):
        k, Ak, Gk, Hk, _, _ = c
        M = eye + Gk @ Hk
        WA = jnp.linalg.solve(M, Ak)  # (I + G H)^{-1} A
        WG = jnp.linalg.solve(M, Gk)  # (I + G H)^{-1} G
        A_new = Ak @ WA
        G_new = _sym(Gk + Ak @ WG @ Ak.T)
        H_new = _sym(Hk + Ak.T @ Hk @ WA)
        done = _maxabs(H_new - Hk) <= tol * _maxabs(H_new)
        finite = jnp.all(jnp.isfinite(H_new)) & jnp.all(jnp.isfinite(A_new)) & jnp.all(jnp.isfinite(G_new))
        return k + 1, A_new, G_new, H_new, done, finite

    init = (jnp.zeros((), jnp.int32), A, G0, H0, jnp.zeros((), bool), jnp.ones((), bool))
    _, _, _, P, done, finite = jax.lax.while_loop(cond, body, init)

    # Certificate; computed on a sanitised P so that no NaN can leak through the arithmetic.
    P_safe = jnp.where(finite, P, eye)
    BtPA = B.T @ P_safe @ A
    K = jnp.linalg.solve(R + B.T @ P_safe @ B, BtPA)
    res = dare_residual(A, B, Q, R, P_safe)  # relative; NaN/inf fail the test below
    chol = jnp.linalg.cholesky(P_safe)
    pos_def = jnp.all(jnp.isfinite(chol))
    ok = done & finite & pos_def & jnp.all(jnp.isfinite(K)) & (res <= residual_tol)
    P_out = jnp.where(ok, P_safe, jnp.zeros_like(P_safe))
    K_out = jnp.where(ok, K, jnp.zeros_like(K))
    return P_out, K_out, ok


def lqr_action(K: jax.Array, state: jax.Array) -> jax.Array:
    """The LQR policy ``a = -K s`` (``K`` ``[m, n]``, ``state`` ``[n]`` -> ``[m]``)."""
    return -K @ state
