"""Network initialization: the batched draws give the same weights as one draw per array."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.policies.networks import FINAL_SCALE, init_mlp, init_mlps


def _one_draw_per_array(key, sizes, bias_init):
    """The documented init, written out: layer i from split(split(key, n_layers)[i]) = (weights key, biases key)."""
    layers = []
    for i, (k, n_in, n_out) in enumerate(zip(jax.random.split(key, len(sizes) - 1), sizes[:-1], sizes[1:])):
        last = i == len(sizes) - 2
        bound = FINAL_SCALE if last else 1.0 / np.sqrt(n_in)
        k_w, k_b = jax.random.split(k)
        b = jax.random.uniform(k_b, (n_out,), minval=-bound, maxval=bound)
        layers.append({"w": jax.random.uniform(k_w, (n_in, n_out), minval=-bound, maxval=bound),
                       "b": b if last or bias_init == "fan_in" else jnp.zeros_like(b)})
    return layers


@pytest.mark.parametrize("bias_init", ["fan_in", "zero"])
def test_batched_init_draws_the_same_weights_as_one_draw_per_array(bias_init):
    sizes = [(198, 50, 20), (22, 10, 10, 1), (7, 3)]  # nets of 2, 3 and 1 layers, widest first
    keys = jax.random.split(jax.random.key(4), 3)
    expected = [_one_draw_per_array(k, s, bias_init) for k, s in zip(keys, sizes)]
    eager = init_mlps(list(keys), sizes, bias_init=bias_init)
    population = jax.jit(jax.vmap(lambda k: init_mlps(list(jax.random.split(k, 3)), sizes, bias_init=bias_init)))(
        jnp.stack([jax.random.key(9), jax.random.key(4)]))
    assert jax.tree.structure(eager) == jax.tree.structure(expected)
    for got in (eager, jax.tree.map(lambda a: a[1], population),
                [init_mlp(k, s, bias_init=bias_init) for k, s in zip(keys, sizes)]):
        assert all(jax.tree.leaves(jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), got, expected)))
    assert float(jnp.max(jnp.abs(eager[0][0]["w"]))) <= 1.0 / np.sqrt(198)
    assert float(jnp.max(jnp.abs(eager[0][0]["w"]))) > 0.9 / np.sqrt(198)
    assert float(jnp.max(jnp.abs(eager[2][0]["w"]))) <= FINAL_SCALE
    assert bool(jnp.all(eager[0][0]["b"] == 0)) == (bias_init == "zero")
    assert not jnp.array_equal(population[0][0]["w"][0], population[0][0]["w"][1])
