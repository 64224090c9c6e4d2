"""Ring buffer: overwrite of the oldest row, count/position, uniform sampling among valid rows."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lapsrl_mjx.data import buffer


def _row(i):
    return {"x": jnp.asarray([i, -i], jnp.float32), "t": jnp.asarray(i, jnp.int32)}


def test_ring_overwrites_oldest_and_counts():
    buf = buffer.ring_init(_row(0), capacity=3)
    assert int(buf.count) == 0 and int(buf.position) == 0 and buffer.capacity(buf) == 3
    for i in range(1, 6):  # rows 1..5 into 3 slots
        buf = buffer.ring_add(buf, _row(i))
    assert int(buf.count) == 3 and int(buf.position) == 5 % 3
    # slots: 4, 5, 3 (rows 1 and 2 overwritten)
    np.testing.assert_array_equal(np.asarray(buf.data["t"]), [4, 5, 3])
    np.testing.assert_array_equal(np.asarray(buf.data["x"])[:, 1], [-4, -5, -3])


def test_sample_draws_only_valid_rows_uniformly():
    buf = buffer.ring_init(_row(0), capacity=10)
    for i in range(1, 5):  # 4 valid rows: t = 1..4
        buf = buffer.ring_add(buf, _row(i))
    rows = buffer.sample(jax.random.key(0), buf, 4000)
    t = np.asarray(rows["t"])
    assert rows["x"].shape == (4000, 2)
    assert set(np.unique(t)) == {1, 2, 3, 4}
    freq = np.bincount(t, minlength=5)[1:] / t.size
    np.testing.assert_allclose(freq, 0.25, atol=0.03)  # 4 sigma of a binomial share at n=4000
    np.testing.assert_array_equal(np.asarray(rows["x"])[:, 0], t)  # leaves gathered together


def test_uniform_indices_is_the_shared_randint_draw():
    key = jax.random.key(3)
    for count in (0, 1, 7, 1000):
        idx = buffer.uniform_indices(key, jnp.asarray(count, jnp.int32), 64)
        ref = jax.random.randint(key, (64,), 0, max(count, 1))
        assert idx.dtype == jnp.int32 and idx.shape == (64,)
        np.testing.assert_array_equal(np.asarray(idx), np.asarray(ref))


def test_ring_refuses_empty_capacity():
    with pytest.raises(ValueError, match="positive capacity"):
        buffer.ring_init(_row(0), 0)


def test_capacity_at_least_the_rows_added_gives_the_same_draws():
    # TD3 touches its buffer only through ring_add and sample: until a run has added `capacity` rows the
    # draws do not depend on the capacity, so a buffer of the run's env steps (300,000 for the Reacher run)
    # gives CleanRL's 1e6 buffer's run; a smaller one overwrites and draws other rows
    def draws(capacity, rows=12):
        buf = buffer.ring_init(_row(0), capacity)
        out = []
        for i in range(1, rows + 1):
            buf = buffer.ring_add(buf, _row(i))
            out.append(np.asarray(buffer.sample(jax.random.key(i), buf, 5)["t"]))
        return np.stack(out)

    np.testing.assert_array_equal(draws(12), draws(40))
    assert not np.array_equal(draws(8), draws(12))
