"""DDPG: replay stacks match the env's, probe environments with known Q, determinism, populations, divergence."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from autorl_nav.env.config import make_config
from autorl_nav.train.config import TrainConfig, make_hparams, make_train_config, stack_hparams
from autorl_nav.train.ddpg import chunk, collect, init_agent, iteration, target_smoothing, update
from autorl_nav.train.replay import Replay, _stack, init_replay, replay_bytes, sample
from autorl_nav.policies.networks import critic_apply, obs_scale

TINY = dict(n_envs=4, buffer_size=4_000, batch_size=64, updates_per_iter=1, learning_starts=64, total_steps=4_000,
            iters_per_chunk=20, eval_episodes=8, eval_max_steps=100)


def _cfg(**kw):
    return TrainConfig(env=make_config("p2p"), **{**TINY, **kw})


@pytest.mark.parametrize("dtype", ["float16", "float32"])
@pytest.mark.parametrize("capacity", [1000, 9], ids=["fresh", "wrapped-3-times"])
def test_replay_rebuilds_the_stacked_observations_the_env_returned(capacity, dtype, room_world):
    cfg = _cfg(learning_starts=10_000, updates_per_iter=0, buffer_size=4 * capacity, replay_dtype=dtype)
    hp = make_hparams("p2p", max_steps=7)  # short episodes: many resets inside the stored window
    st = init_agent(cfg, hp, room_world, jax.random.key(0))
    seen = []
    step = jax.jit(lambda s: iteration(cfg, hp, room_world, s)[0])
    for _ in range(30):
        seen.append(np.asarray(st.obs))
        st = step(st)
    kept = np.arange(max(30 - capacity + cfg.env.history - 1, 0), 30)  # steps whose whole stack is still stored
    env_idx = jnp.repeat(jnp.arange(cfg.n_envs), len(kept))
    steps = jnp.tile(jnp.asarray(kept), cfg.n_envs)
    rebuilt = np.asarray(_stack(st.replay, env_idx, steps, cfg.env.history))
    expect = np.stack(seen, 1)[:, kept].reshape(-1, cfg.env.obs_dim)
    assert rebuilt.dtype == np.float32 and np.array_equal(rebuilt, expect.astype(dtype).astype(np.float32))
    b = sample(st.replay, jax.random.key(1), 256, cfg.env.history)
    assert b.obs.dtype == b.next_obs.dtype == jnp.float32
    assert float(b.weight.min()) == 0.0 and float(b.weight.max()) == 1.0  # autoreset steps are masked out


def test_an_iteration_is_a_collect_then_its_updates_one_after_the_other(room_world):
    # iteration() draws its updates' batches together; they must be those that update() draws with the same keys
    cfg = _cfg(updates_per_iter=3, learning_starts=0)
    hp = make_hparams("p2p")
    st = init_agent(cfg, hp, room_world, jax.random.key(0))
    warm = jax.jit(lambda s: iteration(cfg, hp, room_world, s)[0])
    for _ in range(20):  # some transitions in the replay memory
        st = warm(st)
    got = warm(st)

    @jax.jit
    def by_hand(s):
        s, _, _, k_upd = collect(cfg, hp, room_world, s)
        for k in jax.random.split(k_upd, cfg.updates_per_iter):
            s = update(cfg, hp, s, k)[0]
        return s

    want = by_hand(st)
    assert int(got.updates) == int(st.updates) + 3 == int(want.updates)
    for a, b in zip(jax.tree.leaves((got.actor, got.critic_target, got.critic_opt)),
                    jax.tree.leaves((want.actor, want.critic_target, want.critic_opt))):
        assert np.allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    assert not np.allclose(np.asarray(got.actor[0]["w"]), np.asarray(st.actor[0]["w"]))  # the updates did learn


def test_no_update_before_learning_starts(room_world):
    cfg = _cfg(updates_per_iter=2, learning_starts=10_000)
    hp = make_hparams("p2p")
    st = init_agent(cfg, hp, room_world, jax.random.key(0))
    new, (_, losses, learn) = jax.jit(lambda s: iteration(cfg, hp, room_world, s))(st)
    assert not bool(learn) and int(new.updates) == 0 and not bool(new.diverged)
    assert np.array_equal(np.asarray(losses), np.zeros(3))
    for a, b in zip(jax.tree.leaves((new.actor, new.critic, new.actor_opt)), jax.tree.leaves((st.actor, st.critic, st.actor_opt))):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_n_step_returns_stop_at_episode_ends_and_at_the_newest_step():
    # one env, frame = step number: episode 0-2 terminates at 2, step 3 is its autoreset; episode 4-6 is
    # truncated at 6 (step 7 its autoreset); episode 8-9 is still running (count 10: step 9 has no next frame)
    n, gamma = 10, 0.5
    rb = Replay(frames=jnp.arange(n, dtype=jnp.float32).reshape(1, n, 1), actions=jnp.zeros((1, n, 2)),
                rewards=jnp.arange(1, n + 1, dtype=jnp.float32)[None], terminated=jnp.asarray([[s == 2 for s in range(n)]]),
                valid=jnp.asarray([[s not in (3, 7) for s in range(n)]]),
                start=jnp.asarray([[0] * 4 + [4] * 4 + [8] * 2], jnp.int32), count=jnp.int32(n))
    r = lambda s: s + 1.0
    expect = {  # step: (reward sum, horizon, terminated); the next observation is `horizon` steps on
        0: (r(0) + gamma * r(1) + gamma**2 * r(2), 3, True), 1: (r(1) + gamma * r(2), 2, True), 2: (r(2), 1, True),
        4: (r(4) + gamma * r(5) + gamma**2 * r(6), 3, False), 5: (r(5) + gamma * r(6), 2, False), 6: (r(6), 1, False),
        8: (r(8), 1, False)}
    b = jax.tree.map(np.asarray, sample(rb, jax.random.key(0), 512, history=1, n_step=3, gamma=gamma))
    steps = b.obs[:, 0].astype(int)
    assert set(steps[b.weight > 0]) == set(expect) and set(steps[b.weight == 0]) <= {3, 7}
    for i in np.flatnonzero(b.weight):
        want, horizon, term = expect[steps[i]]
        assert (b.rewards[i], b.horizon[i], b.terminated[i], b.next_obs[i, 0]) == (want, horizon, term, steps[i] + horizon)
    one = jax.tree.map(np.asarray, sample(rb, jax.random.key(0), 512, history=1))
    assert np.array_equal(one.rewards, steps + 1.0) and np.all(one.horizon == 1)  # n_step 1: one-step transitions
    assert np.array_equal(one.next_obs[:, 0], steps + 1)


def test_stacks_need_the_mirrored_frame_slots():
    rb = init_replay(2, 10, 4)  # built for one-frame observations
    with pytest.raises(ValueError, match="history=3"):
        sample(rb._replace(count=jnp.int32(10)), jax.random.key(0), 8, history=3)


def test_a_memory_too_long_for_int32_frame_offsets_is_refused():
    rb = jax.eval_shape(lambda: init_replay(1, 2**31 // 66, 66, history=3))  # shapes only: nothing is allocated
    with pytest.raises(ValueError, match="int32 offsets.*buffer_size"):
        jax.eval_shape(lambda r: sample(r, jax.random.key(0), 8, history=3), rb)
    fits = jax.eval_shape(lambda: init_replay(1, 2**31 // 66 - 3, 66, history=3))  # the largest memory that fits
    assert jax.eval_shape(lambda r: sample(r, jax.random.key(0), 8, history=3), fits).obs.shape == (8, 198)
    frame_dim = make_config("p2p").frame_dim
    with pytest.raises(ValueError, match="TrainConfig.buffer_size out of range"):
        make_train_config("p2p", n_envs=1, buffer_size=2**31 // frame_dim)
    assert make_train_config("p2p", n_envs=1, buffer_size=2**31 // frame_dim - 3).capacity_per_env > 0


@pytest.mark.parametrize("frame_dtype", ["float16", "float32"])
def test_replay_memory_of_16_paper_p2p_agents_fits_in_12_gb(frame_dtype):
    frame_dim = make_config("p2p").frame_dim
    history = make_config("p2p").history
    per_agent = replay_bytes(8, 1_000_000 // 8, frame_dim, history, frame_dtype=frame_dtype)
    assert 16 * per_agent < 12e9
    rb = jax.eval_shape(lambda: init_replay(8, 125_000, frame_dim, history, frame_dtype=frame_dtype))
    actual = sum(np.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(rb))
    assert abs(actual - per_agent) <= 16  # replay_bytes counts what init_replay allocates
    assert rb.frames.dtype == frame_dtype


def test_an_unknown_replay_dtype_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="TrainConfig.replay_dtype out of range: 'bfloat16'"):
        _cfg(replay_dtype="bfloat16")


def _probe_state(cfg, hp, world, frames, rewards, terminated, valid, start):
    """An agent whose replay holds one fixed transition sequence in every env slot."""
    st = init_agent(cfg, hp, world, jax.random.key(0))
    e, c = cfg.n_envs, cfg.capacity_per_env
    reps = c // len(rewards)
    tile = lambda a: jnp.asarray(np.tile(np.asarray(a), (e, reps) + (1,) * (np.ndim(a) - 1)))
    n = reps * len(rewards)
    starts = np.concatenate([np.asarray(start) + i * len(rewards) for i in range(reps)])
    rb = Replay(frames=tile(frames)[:, :n], actions=jnp.zeros((e, n, 2)), rewards=tile(rewards)[:, :n],
                terminated=tile(terminated)[:, :n], valid=tile(valid)[:, :n],
                start=jnp.asarray(np.tile(starts, (e, 1)), jnp.int32), count=jnp.int32(n))
    pad = lambda a, b: jnp.concatenate([a, b[:, n:]], 1)
    rb = rb._replace(frames=pad(rb.frames, st.replay.frames), actions=pad(rb.actions, st.replay.actions),
                     rewards=pad(rb.rewards, st.replay.rewards), terminated=pad(rb.terminated, st.replay.terminated),
                     valid=pad(rb.valid, st.replay.valid), start=pad(rb.start, st.replay.start))
    return st._replace(replay=rb)


def probe_chain(cfg, hp, world, case):
    """(an agent whose replay holds the probe, [(frame, its known Q at gamma 0.9)]): "one_step", every transition
    reward 1 then the end; "two_step", A -(0)-> B -(1)-> end, so Q(A) = gamma, Q(B) = 1."""
    f = cfg.env.frame_dim
    a, b, t = np.full(f, 0.2, np.float32), np.full(f, 0.8, np.float32), np.zeros(f, np.float32)
    if case == "one_step":
        return _probe_state(cfg, hp, world, [a, t], [1.0, 0.0], [True, False], [True, False], [0, 0]), [(a, 1.0)]
    st = _probe_state(cfg, hp, world, [a, b, t], [0.0, 1.0, 0.0], [False, True, False], [True, True, False], [0, 0, 0])
    return st, [(a, 0.9), (b, 1.0)]


def _train_updates(cfg, hp, st, n):
    run = jax.jit(lambda s, k: jax.lax.scan(lambda s, k: update(cfg, hp, s, k), s, jax.random.split(k, n))[0])
    return run(st, jax.random.key(1))


@pytest.mark.parametrize("critic", [dict(), dict(critic_embed=(), critic_joint=(50, 20, 10))],
                         ids=["paper-critic", "action-at-input"])
@pytest.mark.parametrize("case", ["one_step", "two_step"])
def test_critic_learns_the_known_q_of_probe_environments(case, critic, room_world):
    cfg = TrainConfig(env=make_config("p2p", history=1),
                      **{**TINY, "buffer_size": 3 * 4 * 50, "batch_size": 128, **critic})
    hp = make_hparams("p2p", gamma=0.9, critic_lr=3e-3, actor_lr=1e-6)
    st, checks = probe_chain(cfg, hp, room_world, case)
    st = _train_updates(cfg, hp, st, 3000)
    scale = jnp.asarray(obs_scale(cfg.env))
    for obs, q in checks:
        got = critic_apply(st.critic, jnp.tile(jnp.asarray(obs), (16, 1)), jax.random.uniform(jax.random.key(2), (16, 2), minval=-1, maxval=1), scale)
        # queried at random actions: with the action at the input Q extrapolates further (measured within 0.04)
        tol = 0.05 if cfg.critic_embed else 0.1
        assert np.allclose(np.asarray(got), q, atol=tol), (case, q, np.asarray(got))


def test_n_step_targets_learn_the_known_q_of_a_three_step_probe(room_world):
    # A -(0)-> B -(0)-> C -(1)-> end with 2-step returns: Q(A) bootstraps from C two steps on, Q(B) ends at the goal
    cfg = TrainConfig(env=make_config("p2p", history=1), **{**TINY, "buffer_size": 4 * 4 * 50, "batch_size": 128,
                                                            "n_step": 2})
    hp = make_hparams("p2p", gamma=0.9, critic_lr=3e-3, actor_lr=1e-6)
    f = cfg.env.frame_dim
    a, b, c, t = (np.full(f, v, np.float32) for v in (0.2, 0.5, 0.8, 0.0))
    st = _probe_state(cfg, hp, room_world, [a, b, c, t], [0.0, 0.0, 1.0, 0.0], [False, False, True, False],
                      [True, True, True, False], [0, 0, 0, 0])
    st = _train_updates(cfg, hp, st, 3000)
    scale = jnp.asarray(obs_scale(cfg.env))
    for obs, q in ((a, 0.81), (b, 0.9), (c, 1.0)):
        got = critic_apply(st.critic, jnp.tile(jnp.asarray(obs), (16, 1)),
                           jax.random.uniform(jax.random.key(2), (16, 2), minval=-1, maxval=1), scale)
        assert np.allclose(np.asarray(got), q, atol=0.05), (q, np.asarray(got))


def test_target_smoothing_is_off_by_default_and_clipped():
    key = jax.random.key(6)
    assert not np.asarray(target_smoothing(make_hparams("p2p"), key, (4096, 2))).any()  # the paper's DDPG
    wide = np.asarray(target_smoothing(make_hparams("p2p", target_noise=0.2, target_noise_clip=5.0), key, (4096, 2)))
    assert abs(wide.std() - 0.2) < 0.01 and abs(wide.mean()) < 0.01
    clipped = np.asarray(target_smoothing(make_hparams("p2p", target_noise=0.2, target_noise_clip=0.1), key, (4096, 2)))
    assert np.abs(clipped).max() == np.float32(0.1) and (np.abs(clipped) == np.float32(0.1)).mean() > 0.5
    with pytest.raises(ValueError, match="target_noise_clip"):
        make_hparams("p2p", target_noise_clip=0.0)


def _short_run(cfg, hps, keys, world, chunks=3):
    st = jax.vmap(init_agent, in_axes=(None, 0, None, 0))(cfg, hps, world, keys)
    f = jax.jit(jax.vmap(chunk, in_axes=(None, 0, None, 0)), static_argnums=0)
    for _ in range(chunks):
        st, _ = f(cfg, hps, world, st)
    return st


def test_same_key_same_parameters_bit_for_bit(room_world):
    cfg = _cfg()
    hps = stack_hparams([make_hparams("p2p")])
    keys = jax.random.split(jax.random.key(3), 1)
    a, b = _short_run(cfg, hps, keys, room_world), _short_run(cfg, hps, keys, room_world)
    for x, y in zip(jax.tree.leaves(a.actor) + jax.tree.leaves(a.critic), jax.tree.leaves(b.actor) + jax.tree.leaves(b.critic)):
        assert np.array_equal(np.asarray(x), np.asarray(y))
    assert int(a.updates[0]) == 45  # (60 iterations x 4 envs - 64 warm-up steps) / 4 + 1


def test_population_equals_separate_runs(room_world):
    cfg = _cfg()
    items = [make_hparams("p2p", actor_lr=3e-4), make_hparams("p2p", actor_lr=1e-3, sigma_lidar=0.0)]
    keys = jax.random.split(jax.random.key(4), 2)
    together = _short_run(cfg, stack_hparams(items), keys, room_world)
    for i, hp in enumerate(items):
        alone = _short_run(cfg, stack_hparams([hp]), keys[i : i + 1], room_world)
        for x, y in zip(jax.tree.leaves(together.actor), jax.tree.leaves(alone.actor)):
            assert np.allclose(np.asarray(x)[i], np.asarray(y)[0], atol=1e-5)
        assert np.allclose(np.asarray(together.replay.actions)[i], np.asarray(alone.replay.actions)[0], atol=1e-4)


def test_a_diverging_agent_stops_and_the_others_go_on(room_world):
    cfg = _cfg()
    good = make_hparams("p2p")
    bad = make_hparams("p2p", critic_lr=1.0, actor_lr=1.0)._replace(critic_lr=jnp.float32(1e38))
    keys = jax.random.split(jax.random.key(5), 2)
    st = _short_run(cfg, stack_hparams([good, bad]), keys, room_world)
    assert not bool(st.diverged[0]) and bool(st.diverged[1])
    for leaf in jax.tree.leaves(st.actor) + jax.tree.leaves(st.critic):
        assert np.isfinite(np.asarray(leaf)).all()  # the failed agent keeps its last finite parameters
    alone = _short_run(cfg, stack_hparams([good]), keys[:1], room_world)
    for x, y in zip(jax.tree.leaves(st.actor), jax.tree.leaves(alone.actor)):
        assert np.allclose(np.asarray(x)[0], np.asarray(y)[0], atol=1e-5)


def _dead_joint_unit(critic: dict, obs: jax.Array, action: jax.Array, scale: np.ndarray) -> bool:
    """The critic's last hidden layer has a single unit and it is 0 for every (obs, action): Q is constant."""
    from autorl_nav.policies.networks import mlp

    h = jax.nn.relu(mlp(critic["embed"], obs * scale))
    return bool((mlp(critic["joint"][:-1], jnp.concatenate([h, action], -1)) <= 0).all())


def test_zero_hidden_biases_keep_the_pf_critics_one_unit_layer_alive_at_init():
    """The paper's PF critic ends in a joint layer of width 1 ([62, 1]). With fan-in biases it starts dead (Q
    constant, no gradient for the actor) in 30 of the CLI's first 100 seeds, seed 0 among them; with zero biases
    (TF-Agents) in 4."""
    from autorl_nav.policies.networks import init_critic
    from autorl_nav.train.config import make_train_config

    cfg = make_train_config("pf")
    scale = obs_scale(cfg.env)
    obs = jax.random.uniform(jax.random.key(99), (2048, cfg.env.obs_dim)) / scale  # scaled: uniform in [0, 1)
    action = jax.random.uniform(jax.random.key(98), (2048, 2), minval=-1.0, maxval=1.0)
    dead = {}
    for bias_init in ("fan_in", "zero"):
        critics = [init_critic(jax.random.split(jax.random.key(s), 4)[1], cfg.env.obs_dim, cfg.critic_embed,
                               cfg.critic_joint, bias_init=bias_init) for s in range(20)]
        dead[bias_init] = [s for s, c in enumerate(critics) if _dead_joint_unit(c, obs, action, scale)]
    assert 0 in dead["fan_in"] and len(dead["fan_in"]) >= 4
    assert dead["zero"] == []


@pytest.mark.parametrize("embed", [(50, 20), ()], ids=["embedding", "action-at-input"])
def test_the_features_first_networks_compute_the_batch_major_ones(embed):
    """The update's features-first actor and critic give mlp's and critic_apply's outputs (float32 rounding)."""
    from autorl_nav.policies.networks import critic_features_first, init_actor, init_critic, mlp, mlp_features_first

    obs = jax.random.normal(jax.random.key(0), (256, 198))
    action = jax.random.uniform(jax.random.key(1), (256, 2), minval=-1.0, maxval=1.0)
    actor = init_actor(jax.random.key(2), 198, (50, 20, 10))
    critic = init_critic(jax.random.key(3), 198, embed, (10, 10), bias_init="zero")
    critic["joint"][-1]["w"] = critic["joint"][-1]["w"] * 1000.0  # output weights of order 1, so Q is not ~0
    np.testing.assert_allclose(mlp_features_first(actor, obs.T), mlp(actor, obs).T, rtol=1e-5, atol=1e-5)
    q = critic_apply(critic, obs, action, 1.0)
    assert float(jnp.std(q)) > 0.05
    np.testing.assert_allclose(critic_features_first(critic, obs.T, action.T), q, rtol=1e-5, atol=1e-5)
