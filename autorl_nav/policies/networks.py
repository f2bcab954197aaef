"""The paper's DDPG networks as plain pytrees: a 3-layer ReLU actor with a tanh head, and a critic that
embeds the observation in 2 layers, joins the action, then 2 more layers and a linear Q output."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from autorl_nav.env.config import EnvConfig
from autorl_nav.policies.base import Policy

Params = list  # [{"w": (n_in, n_out), "b": (n_out,)}, ...]


BIAS_INITS = ("fan_in", "zero")
FINAL_SCALE = 3e-3  # init bound of the output layers' weights and biases (the DDPG paper's)


def init_mlp(key: jax.Array, sizes: tuple[int, ...], final_scale: float = FINAL_SCALE,
             bias_init: str = "fan_in") -> Params:
    """Layers for sizes (n_in, h1, ..., n_out): weights uniform +-1/sqrt(fan-in); the other biases the same
    ("fan_in", the DDPG paper) or 0 ("zero", TF-Agents, the AutoRL paper's library); the last layer's weights
    and biases uniform +-final_scale. Layer i's weights come from split(split(key, n_layers)[i])[0], its biases
    from [1]."""
    return init_mlps([key], [sizes], final_scale, bias_init)[0]


def init_mlps(keys: list[jax.Array], sizes: list[tuple[int, ...]], final_scale: float = FINAL_SCALE,
              bias_init: str = "fan_in") -> list[Params]:
    """[init_mlp(k, s) for k, s in zip(keys, sizes)], bit for bit, in three batched draws: this compiles several
    times faster than a draw per array (threefry numbers each key and each number by its flat index, so a longer
    split or draw begins with the shorter one)."""
    depth = [len(s) - 1 for s in sizes]
    net_keys = jax.vmap(lambda k: jax.random.split(k, max(depth)))(jnp.stack(keys))  # (nets, max depth)
    w_b_keys = jax.vmap(jax.random.split)(jnp.concatenate([net_keys[i, :d] for i, d in enumerate(depth)]))
    layers = [(n_in, n_out, i == len(s) - 2) for s in sizes for i, (n_in, n_out) in enumerate(zip(s[:-1], s[1:]))]
    bounds = np.array([final_scale if last else 1.0 / np.sqrt(n_in) for n_in, _, last in layers], np.float32)
    drawn = _uniform_arrays(jnp.concatenate([w_b_keys[:, 0], w_b_keys[:, 1]]),
                            [(n_in, n_out) for n_in, n_out, _ in layers] + [(n_out,) for _, n_out, _ in layers],
                            np.tile(bounds, 2))
    params = [{"w": w, "b": b if last or bias_init == "fan_in" else jnp.zeros_like(b)}
              for w, b, (_, _, last) in zip(drawn, drawn[len(layers):], layers)]
    ends = np.cumsum(depth)
    return [params[end - d:end] for end, d in zip(ends, depth)]


def _uniform_arrays(keys: jax.Array, shapes: list[tuple[int, ...]], bounds: np.ndarray) -> list[jax.Array]:
    """Array i uniform in +-bounds[i], bit for bit jax.random.uniform(keys[i], shapes[i]) (threefry numbers each
    element by its flat index, so a longer draw begins with the shorter one): one vmapped draw for all."""
    longest = max(int(np.prod(s)) for s in shapes)
    rows = jax.vmap(lambda k, lo, hi: jax.random.uniform(k, (longest,), minval=lo, maxval=hi))(keys, -bounds, bounds)
    return [rows[i, :int(np.prod(s))].reshape(s) for i, s in enumerate(shapes)]


LAYER_NORM_EPS = 1e-5


def layer_norm(h: jax.Array, axis: int, on: bool) -> jax.Array:
    """h standardized over its feature axis (LayerNorm without a learned gain or bias) when on, else h."""
    if not on:
        return h
    mean = h.mean(axis, keepdims=True)
    return (h - mean) * jax.lax.rsqrt(((h - mean) ** 2).mean(axis, keepdims=True) + LAYER_NORM_EPS)


def mlp(layers: Params, x: jax.Array, norm: bool = False) -> jax.Array:
    """ReLU between layers (each hidden pre-activation layer-normalized if norm), linear output."""
    for layer in layers[:-1]:
        x = jax.nn.relu(layer_norm(x @ layer["w"] + layer["b"], -1, norm))
    return x @ layers[-1]["w"] + layers[-1]["b"]


def mlp_features_first(layers: Params, xt: jax.Array, norm: bool = False) -> jax.Array:
    """(n_out, B) = mlp(layers, xt.T, norm).T for (n_in, B) inputs: the same layers with the features first, the
    layout in which XLA's CPU matmuls run the paper's narrow layers fastest (the training update uses it)."""
    for layer in layers[:-1]:
        xt = jax.nn.relu(layer_norm(jnp.einsum("io,ib->ob", layer["w"], xt) + layer["b"][:, None], 0, norm))
    return jnp.einsum("io,ib->ob", layers[-1]["w"], xt) + layers[-1]["b"][:, None]


def obs_scale(cfg: EnvConfig) -> np.ndarray:
    """(obs_dim,) input scaling: lidar / max_range, target distance / 10 m, bearing / pi."""
    goal = np.tile([0.1, 1.0 / np.pi], cfg.goal_dim // 2)
    frame = np.concatenate([np.full(cfg.n_beams, 1.0 / cfg.max_range), goal])
    return np.tile(frame, cfg.history).astype(np.float32)


def init_actor(key: jax.Array, obs_dim: int, widths: tuple[int, ...], act_dim: int = 2,
               bias_init: str = "fan_in") -> Params:
    """Actor layers obs -> widths -> act_dim."""
    return init_mlp(key, (obs_dim, *widths, act_dim), bias_init=bias_init)


def actor_apply(layers: Params, obs: jax.Array, scale: jax.Array) -> jax.Array:
    """(..., act_dim) normalized action in [-1, 1] for scaled observations."""
    return jnp.tanh(mlp(layers, obs * scale))


def init_critic(key: jax.Array, obs_dim: int, embed: tuple[int, ...], joint: tuple[int, ...], act_dim: int = 2,
                bias_init: str = "fan_in") -> dict:
    """Critic: {"embed": obs -> embed widths, "joint": (embed[-1] + act_dim) -> joint widths -> 1}.
    An empty embed joins the action at the input (one MLP on [obs, action], as Stable-Baselines3 does)."""
    k_e, k_j = jax.random.split(key)
    joint_sizes = ((embed[-1] if embed else obs_dim) + act_dim, *joint, 1)
    if not embed:
        return {"embed": [], "joint": init_mlp(k_j, joint_sizes, bias_init=bias_init)}
    emb, joint = init_mlps([k_e, k_j], [(obs_dim, *embed), joint_sizes], bias_init=bias_init)
    return {"embed": emb, "joint": joint}


def critic_apply(params: dict, obs: jax.Array, action: jax.Array, scale: jax.Array, norm: bool = False) -> jax.Array:
    """(...,) Q for scaled observations and normalized actions (every hidden layer layer-normalized if norm)."""
    h = jax.nn.relu(layer_norm(mlp(params["embed"], obs * scale, norm), -1, norm)) if params["embed"] else obs * scale
    return mlp(params["joint"], jnp.concatenate([h, action], -1), norm)[..., 0]


def critic_features_first(params: dict, obs_t: jax.Array, action_t: jax.Array, norm: bool = False) -> jax.Array:
    """(B,) Q = critic_apply(params, obs_t.T, action_t.T, 1.0, norm) for (obs_dim, B) scaled observations and
    (act_dim, B) normalized actions, computed with the features first (mlp_features_first)."""
    h = jax.nn.relu(layer_norm(mlp_features_first(params["embed"], obs_t, norm), 0, norm)) if params["embed"] else obs_t
    return mlp_features_first(params["joint"], jnp.concatenate([h, action_t], 0), norm)[0]


def to_env_action(u: jax.Array, low: jax.Array, high: jax.Array) -> jax.Array:
    """Normalized action u in [-1, 1] -> (v [m/s], omega [rad/s]) within [low, high]."""
    return low + (u + 1.0) * 0.5 * (high - low)


def params_of(pairs) -> Params:
    """Params of ((w (n_in, n_out), b (n_out,)), ...) arrays, a saved actor's layers (policies/saved.py)."""
    return [{"w": jnp.asarray(w), "b": jnp.asarray(b)} for w, b in pairs]


def actor_policy(layers: Params, scale: jax.Array, low: jax.Array, high: jax.Array, name: str) -> Policy:
    """The deterministic actor as a Policy: scaled observation (obs_dim,) -> (v [m/s], omega [rad/s]) within
    [low, high] (2,); no carry."""
    scale, low, high = (jnp.asarray(a) for a in (scale, low, high))
    act = lambda carry, obs, key: (to_env_action(actor_apply(layers, obs, scale), low, high), carry)
    return Policy(name=name, init=lambda key: jnp.zeros(()), act=act)


def mlp_flops(sizes: tuple[int, ...], batch: int) -> int:
    """Multiply-add FLOPs (2 per MAC) of one forward pass of an MLP with these sizes over a batch."""
    return 2 * batch * sum(a * b for a, b in zip(sizes[:-1], sizes[1:]))
