"""Replay memory of single observation frames; the theta_n stacks are rebuilt when a batch is sampled."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Replay(NamedTuple):
    """Ring buffers, one per environment of an agent: E environments x C slots; step n lives in slot n % C.
    The frames have history - 1 more slots, C + i mirroring slot i: every stack of history frames is one slice."""

    frames: jax.Array  # (E, C + history - 1, frame_dim) newest frame of the observation the action was taken from,
    # float32 or float16 (TrainConfig.replay_dtype); sampled batches are float32
    actions: jax.Array  # (E, C, act_dim) normalized action in [-1, 1]
    rewards: jax.Array  # (E, C) shaped reward
    terminated: jax.Array  # (E, C) bool: the transition ended the episode (no bootstrap)
    valid: jax.Array  # (E, C) bool: a real transition (False: the autoreset step, whose action was ignored)
    start: jax.Array  # (E, C) int32 step number of the first frame of the frame's episode
    count: jax.Array  # () int32 steps written per environment


def init_replay(n_envs: int, capacity: int, frame_dim: int, history: int = 1, act_dim: int = 2,
                frame_dtype: str = "float32") -> Replay:
    """An empty replay memory for observations of history frames, the frames stored as frame_dtype."""
    return Replay(frames=jnp.zeros((n_envs, capacity + history - 1, frame_dim), frame_dtype),
                  actions=jnp.zeros((n_envs, capacity, act_dim)), rewards=jnp.zeros((n_envs, capacity)),
                  terminated=jnp.zeros((n_envs, capacity), bool), valid=jnp.zeros((n_envs, capacity), bool),
                  start=jnp.zeros((n_envs, capacity), jnp.int32), count=jnp.int32(0))


def replay_bytes(n_envs: int, capacity: int, frame_dim: int, history: int = 1, act_dim: int = 2,
                 frame_dtype: str = "float32") -> int:
    """Bytes of one agent's replay memory."""
    frame_bytes = jnp.dtype(frame_dtype).itemsize * frame_dim
    return n_envs * ((capacity + history - 1) * frame_bytes + capacity * (4 * act_dim + 4 + 1 + 1 + 4))


def frame_offsets_fit(capacity: int, frame_dim: int, history: int = 1) -> bool:
    """Whether every value of an environment's frames (capacity + history - 1 slots) has an int32 offset."""
    return (capacity + history - 1) * frame_dim < 2**31


def add(rb: Replay, frame: jax.Array, action: jax.Array, reward: jax.Array, terminated: jax.Array,
        valid: jax.Array, start: jax.Array) -> Replay:
    """Write one step of every environment: (E, frame_dim), (E, act_dim), (E,), (E,), (E,), (E,)."""
    cap, mirrors = rb.rewards.shape[1], rb.frames.shape[1] - rb.rewards.shape[1]
    i = rb.count % cap
    frame = frame.astype(rb.frames.dtype)
    frames = rb.frames.at[:, i].set(frame)
    if mirrors:  # static: slot i also lives at cap + i when i < mirrors (else this writes slot i again)
        frames = frames.at[:, jnp.where(i < mirrors, cap + i, i)].set(frame)
    return Replay(frames=frames, actions=rb.actions.at[:, i].set(action),
                  rewards=rb.rewards.at[:, i].set(reward), terminated=rb.terminated.at[:, i].set(terminated),
                  valid=rb.valid.at[:, i].set(valid), start=rb.start.at[:, i].set(start), count=rb.count + 1)


class Batch(NamedTuple):
    """Sampled transitions."""

    obs: jax.Array  # (B, obs_dim)
    actions: jax.Array  # (B, act_dim)
    rewards: jax.Array  # (B,)
    next_obs: jax.Array  # (B, obs_dim) the observation to bootstrap from, `horizon` steps after obs
    terminated: jax.Array  # (B,) bool: the episode terminated within the horizon (no bootstrap)
    weight: jax.Array  # (B,) 1 for real transitions, 0 for autoreset steps (masked out of the losses)
    horizon: jax.Array  # (B,) float32 env steps summed in rewards (1 for one-step returns): bootstrap by gamma**horizon


def _stack(rb: Replay, env: jax.Array, step: jax.Array, history: int) -> jax.Array:
    """(B, history * frame_dim) float32 observations ending at step numbers (B,), repeating their episode's first
    frame. Each is one contiguous run of an environment's frames, sliced from their flat (slots * frame_dim) view
    (alone, XLA's CPU gather copies such a run about 3 x faster than the same floats as a (history, frame_dim) block; a
    row-wise gather costs more still)."""
    n_envs, slots, frame_dim = rb.frames.shape
    cap = rb.rewards.shape[1]
    if slots < cap + history - 1:
        raise ValueError(f"replay frames have {slots} slots for capacity {cap}: stacks of {history} "
                         f"need {history - 1} mirrored slots (init_replay(..., history={history}))")
    if not frame_offsets_fit(slots, frame_dim):
        raise ValueError(f"replay frames of {slots} slots x {frame_dim} values per environment exceed int32 offsets: "
                         "use more environments or a smaller buffer_size")
    oldest = step - (history - 1)  # (B,) step number of each stack's oldest frame
    flat = rb.frames.reshape(n_envs, slots * frame_dim)  # a view: no copy
    window = jax.vmap(lambda e, s: jax.lax.dynamic_slice(flat, (e, s * frame_dim), (1, history * frame_dim))[0])(
        env, oldest % cap).astype(jnp.float32).reshape(-1, history, frame_dim)  # (B, history, frame_dim)
    first = rb.start[env, step % cap] - oldest  # (B,) position of the episode's first frame in the window
    frames = [window[:, history - 1]]
    for k in range(history - 2, -1, -1):  # positions before the first frame repeat it
        frames.insert(0, jnp.where((first > k)[:, None], frames[0], window[:, k]))
    return jnp.stack(frames, 1).reshape(step.shape[0], -1)


def sample(rb: Replay, key: jax.Array, batch: int, history: int, n_step: int = 1, gamma: jax.Array | float = 1.0) -> Batch:
    """Uniform batch over the stored transitions whose next frame is stored and whose stack is still in memory.
    With n_step > 1, rewards are the discounted sum over up to n_step steps of the transition's episode (fewer where
    the episode ends or the memory's newest step comes first), next_obs the observation after them."""
    n_envs, cap = rb.rewards.shape
    lo = jnp.maximum(rb.count - cap + history - 1, 0)
    hi = rb.count - 1  # exclusive: step count - 1 has no next frame yet
    k_env, k_step = jax.random.split(key)
    env = jax.random.randint(k_env, (batch,), 0, n_envs)
    step = jax.random.randint(k_step, (batch,), lo, jnp.maximum(hi, lo + 1))
    slot = step % cap
    rewards, terminated, horizon = rb.rewards[env, slot], rb.terminated[env, slot], jnp.ones(batch, jnp.int32)
    goes_on = lambda t: ~rb.terminated[env, t % cap] & rb.valid[env, (t + 1) % cap]  # episode continues after step t
    going, discount = goes_on(step), jnp.float32(1.0)
    for j in range(1, n_step):  # static: n_step - 1 further transitions of the same episode, where stored
        use, s = going & (step + j < hi), (step + j) % cap
        discount = discount * gamma
        rewards = rewards + jnp.where(use, discount * rb.rewards[env, s], 0.0)
        terminated = terminated | (use & rb.terminated[env, s])
        horizon = horizon + use
        going = use & goes_on(step + j)
    return Batch(obs=_stack(rb, env, step, history), actions=rb.actions[env, slot], rewards=rewards,
                 next_obs=_stack(rb, env, step + horizon, history), terminated=terminated,
                 weight=(rb.valid[env, slot] & (step < hi)).astype(jnp.float32), horizon=horizon.astype(jnp.float32))
