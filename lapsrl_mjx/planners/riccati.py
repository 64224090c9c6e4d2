"""Discrete-time infinite-horizon LQR through the discrete algebraic Riccati equation (DARE).

For ``s' = A s + B a`` and stage cost ``s'Qs + a'Ra`` the optimal policy is ``a = -K s`` with

    P = Q + A'PA - A'PB (R + B'PB)^{-1} B'PA,        K = (R + B'PB)^{-1} B'PA.

``solve_dare`` runs the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin & Wang 2004): with
``A_0 = A``, ``G_0 = B R^{-1} B'``, ``H_0 = Q``,

    W_k     = (I + G_k H_k)^{-1}
    A_{k+1} = A_k W_k A_k
    G_{k+1} = G_k + A_k W_k G_k A_k'
    H_{k+1} = H_k + A_k' H_k W_k A_k          (H_k -> P, the 2^k-step value)

in a bounded ``lax.while_loop``, then ``newton_steps`` Newton (Hewer 1971) steps refine its float32 ``P``:
``P <- P + X`` with ``X - A_cl' X A_cl = res(P)`` (a Stein equation, one LU of the ``n^2 x n^2`` Kronecker
matrix), each kept only if it lowers the relative residual. Jittable and vmappable.

It never raises nor returns NaN: ``converged=True`` certifies that the doubling stayed finite, ``P`` and
``K`` are finite, the relative residual (:func:`dare_residual`) is at most ``residual_tol``, ``P`` is
positive definite and the closed loop ``A - BK`` is stable (``max|A_cl^N| < 1/n``, ``N = 2^20``);
otherwise ``P = K = 0``, so the policy is the safe fallback, the **zero action**. Some sampled models (a
mode ``B`` barely reaches) have gains whose float32 rounding no certificate can show to be stabilising.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

# squarings of A_cl in the stability test: rho(A_cl) < 1 is certified up to about 1 - 1e-5
_SQUARINGS = 20


def _float32_products(fn):
    """Trace ``fn``'s matrix products at full float32 precision: XLA's default on a GPU may take TF32
    (10-bit mantissa) products, too coarse for the residuals and the certificate (a no-op on a CPU)."""

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with jax.default_matmul_precision("highest"):
            return fn(*args, **kwargs)

    return wrapped


def _sym(x: jax.Array) -> jax.Array:
    return 0.5 * (x + x.T)


def _maxabs(x: jax.Array) -> jax.Array:
    # max-abs norm: unlike the Frobenius norm it cannot overflow for finite entries
    return jnp.max(jnp.abs(x))


def _residual(A, B, Q, R, P):
    """``(res, size, K, A_cl)``: the DARE residual in closed-loop form ``Q + K'RK + A_cl' P A_cl - P`` (the
    DARE's in exact arithmetic, stationary in ``K``) with ``K = K(P)``, ``A_cl = A - BK``, and ``size``, the
    largest entry of ``|Q| + |K|'|R||K| + |A_cl|'|P||A_cl| + |P|`` (the scale of the terms' rounding)."""
    BtP = B.T @ P
    K = jnp.linalg.solve(R + BtP @ B, BtP @ A)
    A_cl = A - B @ K
    res = _sym(Q + K.T @ R @ K + A_cl.T @ P @ A_cl - P)
    absK, absA = jnp.abs(K), jnp.abs(A_cl)
    size = _maxabs(jnp.abs(Q) + absK.T @ jnp.abs(R) @ absK + absA.T @ jnp.abs(P) @ absA + jnp.abs(P))
    return res, size, K, A_cl


@_float32_products
def dare_residual(A: jax.Array, B: jax.Array, Q: jax.Array, R: jax.Array, P: jax.Array) -> jax.Array:
    """Relative DARE residual ``max|res| / size`` (:func:`_residual`), computed on ``P / max|P|`` (``Q``,
    ``R`` scaled alike) so that a large ``P`` cannot overflow: a backward error (the exact ``P`` rounded to
    float32 scores about 1e-7 whatever ``cond(P)``)."""
    scale = jnp.maximum(_maxabs(P), jnp.finfo(P.dtype).tiny)
    res, size, _, _ = _residual(A, B, Q / scale, R / scale, P / scale)
    return _maxabs(res) / size


def _stein_solve(A_cl: jax.Array, C: jax.Array) -> jax.Array:
    """``X`` with ``X - A_cl' X A_cl = C`` (``[n, n]``), by LU of the ``n^2 x n^2`` matrix
    ``I - A_cl' (x) A_cl'`` (row-major ``vec(A_cl' X A_cl) = (A_cl' (x) A_cl') vec(X)``)."""
    n = A_cl.shape[0]
    M = jnp.eye(n * n, dtype=A_cl.dtype) - jnp.kron(A_cl.T, A_cl.T)
    return _sym(jnp.linalg.solve(M, C.reshape(n * n)).reshape(n, n))


def _is_stable(A_cl: jax.Array) -> jax.Array:
    """``max|A_cl^N| < 1/n`` for ``N = 2^_SQUARINGS`` (then ``rho(A_cl)^N <= |A_cl^N|_inf < 1``);
    an unstable ``A_cl`` overflows to inf or NaN, which fails the test."""
    M = jax.lax.fori_loop(0, _SQUARINGS, lambda _, M: M @ M, A_cl)
    return A_cl.shape[0] * _maxabs(M) < 1.0


def _doubling(A, B, Q, R, max_iters: int, tol: float):
    """SDA (module docstring): ``(H, finite)``, ``H`` the last iterate and ``finite`` whether every
    iterate stayed finite."""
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
    _, _, _, H, _, finite = jax.lax.while_loop(cond, body, init)
    return H, finite


@_float32_products
def solve_dare(
    A: jax.Array,
    B: jax.Array,
    Q: jax.Array,
    R: jax.Array,
    *,
    max_iters: int = 60,
    tol: float = 1e-6,
    newton_steps: int = 2,
    residual_tol: float = 1e-3,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Stabilising DARE solution and LQR gain: doubling (SDA), then Newton refinement.

    Args:
        A: ``[n, n]`` dynamics matrix.
        B: ``[n, m]`` input matrix.
        Q: ``[n, n]`` state cost, symmetric positive definite.
        R: ``[m, m]`` input cost, symmetric positive definite.
        max_iters: static bound on doubling steps (step ``k`` covers a ``2^k``-step horizon).
        tol: the doubling stops early once ``max|H_{k+1} - H_k| <= tol * max|H_{k+1}|``.
        newton_steps: static number of Newton steps after the doubling (each one ``n^2 x n^2`` solve).
        residual_tol: accepted relative DARE residual (:func:`dare_residual`) of the returned ``P``.

    Returns:
        ``(P, K, converged)``: ``P`` ``[n, n]``, ``K`` ``[m, n]`` (policy ``a = -K s``) and a bool
        scalar. When ``converged`` is false, ``P`` and ``K`` are zeros (safe fallback: zero action).
    """
    n = A.shape[0]
    eye = jnp.eye(n, dtype=A.dtype)
    H, finite = _doubling(A, B, Q, R, max_iters, tol)

    # From here on P / max|P| (Q and R scaled alike, K unchanged), from a sanitised iterate.
    P = jnp.where(finite, H, eye)
    scale = jnp.maximum(_maxabs(P), jnp.finfo(P.dtype).tiny)
    P, Qs, Rs = P / scale, Q / scale, R / scale

    def newton(_, c):
        P, res, size, _, A_cl = c
        P_new = _sym(P + _stein_solve(A_cl, res))
        c_new = (P_new, *_residual(A, B, Qs, Rs, P_new))
        # keep the step only if it lowers the relative residual (float32 may not resolve the correction)
        better = jnp.all(jnp.isfinite(P_new)) & (_maxabs(c_new[1]) * size < _maxabs(res) * c_new[2])
        return jax.tree.map(lambda n, o: jnp.where(better, n, o), c_new, c)

    P, res, size, K, A_cl = jax.lax.fori_loop(0, newton_steps, newton, (P, *_residual(A, B, Qs, Rs, P)))

    # Certificate of the returned P and K.
    small = (_maxabs(res) <= residual_tol * size) & jnp.isfinite(size)
    pos_def = jnp.all(jnp.isfinite(jnp.linalg.cholesky(P)))
    finite_out = jnp.all(jnp.isfinite(P)) & jnp.all(jnp.isfinite(K))
    ok = finite & finite_out & small & pos_def & _is_stable(A_cl)
    P_out = jnp.where(ok, P * scale, jnp.zeros_like(P))
    K_out = jnp.where(ok, K, jnp.zeros_like(K))
    return P_out, K_out, ok


def lqr_action(K: jax.Array, state: jax.Array) -> jax.Array:
    """The LQR policy ``a = -K s`` (``K`` ``[m, n]``, ``state`` ``[n]`` -> ``[m]``)."""
    return -K @ state
