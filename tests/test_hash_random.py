"""The cheap counter-based uniforms of the pedestrian step."""

import jax
import numpy as np

from autorl_nav.sim import hash_random


def test_same_key_same_numbers_other_key_other_numbers():
    a = np.asarray(hash_random.uniform(jax.random.key(5), (40, 3)))
    b = np.asarray(hash_random.uniform(jax.random.key(5), (40, 3)))
    c = np.asarray(hash_random.uniform(jax.random.fold_in(jax.random.key(5), 1), (40, 3)))
    assert np.array_equal(a, b) and not np.allclose(a, c)
    keys = jax.random.split(jax.random.key(0), 4)
    batched = np.asarray(jax.vmap(lambda k: hash_random.uniform(k, (40, 3)))(keys))
    assert np.array_equal(batched[2], np.asarray(hash_random.uniform(keys[2], (40, 3))))


def test_numbers_look_uniform_and_independent():
    keys = jax.random.split(jax.random.key(1), 2000)
    u = np.asarray(jax.vmap(lambda k: hash_random.uniform(k, (64,)))(keys))  # (2000, 64)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.005 and abs(u.var() - 1 / 12) < 0.002
    counts = np.histogram(u, bins=20, range=(0, 1))[0]
    expected = u.size / 20
    assert ((counts - expected) ** 2 / expected).sum() < 45  # chi-square, 19 dof: p ~ 1e-3
    assert abs(np.corrcoef(u[:, :-1].ravel(), u[:, 1:].ravel())[0, 1]) < 0.01  # neighbouring indices
    assert abs(np.corrcoef(u[:-1].ravel(), u[1:].ravel())[0, 1]) < 0.01  # neighbouring keys
