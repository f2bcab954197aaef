"""The `autorl-nav` command line."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

TRAINING_MAP = "train_gdc3_wing"  # the bundled training building; the others are evaluation buildings
VALIDATION_FLOORPLANS = 4  # a run over several buildings validates on this many floor plans unless told otherwise


def _cmd_demo(args: argparse.Namespace) -> int:
    """Run the quick-start demo and print its summary."""
    from autorl_nav.demo import run_demo

    summary = run_demo(args.map, args.task, args.episodes, args.seed, Path(args.out))
    print(f"{'policy':<18}{'success':>9}{'collision':>11}{'timeout':>9}{'return':>9}")
    for name, s in summary["policies"].items():
        print(f"{name:<18}{s['success']:>9.2f}{s['collision']:>11.2f}{s['timeout']:>9.2f}{s['mean_return']:>9.2f}")
    print("figures:", ", ".join(summary["figures"]))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    """Train a population of DDPG or PPO agents (one per seed) and write a run directory."""
    import time
    import warnings

    import jax

    from autorl_nav.env.config import make_params
    from autorl_nav.train.config import make_hparams, make_train_config, no_learning_warning, stack_hparams
    from autorl_nav.train.loop import train
    from autorl_nav.train.ppo import make_ppo_hparams
    from autorl_nav.train.widths import one_unit_warning, parse_widths
    from autorl_nav.search.presets import scene_arguments

    out = Path(args.out or f"runs/{args.task}_{Path(args.map[0]).stem}_{time.strftime('%Y%m%d-%H%M%S')}")
    if args.resume and not args.out:
        print("autorl-nav: error: --resume needs --out RUN_DIR", file=sys.stderr)
        return 2
    if args.checkpoint_minutes < 0:
        print(f"autorl-nav: error: --checkpoint-minutes must be >= 0, got {args.checkpoint_minutes}", file=sys.stderr)
        return 2
    given = {k: getattr(args, k) for k in ("n_envs", "n_step", "rollout_steps", "epochs", "minibatches", "batch_size",
                                           "updates_per_iter", "policy_delay") if getattr(args, k) is not None}
    cfg = make_train_config(args.task, args.preset, parse_widths(args.widths), algo=args.algo,
                            **scene_arguments(_pool(args)),
                            total_steps=args.steps, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                            buffer_size=args.buffer_size, replay_dtype=args.replay_dtype, update_backend=args.backend,
                            bias_init=args.bias_init, learning_starts=args.learning_starts,
                            value_clip=args.value_clip, twin_critics=args.twin_critics,
                            critic_layernorm=args.critic_layernorm, **given)
    _warn(one_unit_warning(cfg.widths))
    if args.algo == "ddpg":
        _warn(no_learning_warning(cfg))
        smoothing = {} if args.target_noise is None else {"target_noise": args.target_noise}
        hp = stack_hparams([make_hparams(args.task, args.preset, **smoothing)] * args.seeds)
    else:
        hp = stack_hparams([make_ppo_hparams(make_params(args.task, args.preset),
                                             **({} if args.lr is None else {"lr": args.lr}))] * args.seeds)
    keys = jax.vmap(jax.random.key)(jax.numpy.arange(args.seed, args.seed + args.seeds))
    with warnings.catch_warnings():  # train()'s warnings (a resume that starts over) as one line each
        warnings.showwarning = lambda message, *_, **__: _warn(str(message))
        result = train(cfg, hp, keys, out_dir=out, resume=args.resume,
                       max_wall_s=None if args.minutes is None else 60 * args.minutes,
                       checkpoint_every_s=60 * args.checkpoint_minutes)
    final = {k: [round(float(x), 3) for x in v[-1]] for k, v in result.curves.items()}
    print(json.dumps({"run_dir": str(out), "failed": result.failed.tolist(), "final_eval": final,
                      "wall_s": round(result.wall_s, 1)}))
    return 0


def _pool(args: argparse.Namespace) -> dict:
    """Where a run trains: TrainConfig's buildings from --map (one or more), --scatter, --procedural, --val-maps and
    --val-procedural (default: VALIDATION_FLOORPLANS floor plans when the pool holds several buildings, else held-out
    episodes of the one and its scattered copies), --curriculum, and the env's --pedestrians (lo, hi) or None and
    --no-reverse (search.presets.scene_arguments)."""
    several = len(args.map) > 1 or args.procedural > 0  # scattered copies of one map are that building still
    val_procedural = args.val_procedural
    if val_procedural is None:
        val_procedural = VALIDATION_FLOORPLANS if several and not args.val_maps else 0
    return dict(map=args.map[0], maps=tuple(args.map[1:]), scatter=args.scatter, procedural=args.procedural,
                val_maps=tuple(args.val_maps), val_procedural=val_procedural, curriculum=args.curriculum,
                pedestrians=args.pedestrians, no_reverse=args.no_reverse)


def _check_buildings(map_: str, pool: dict) -> None:
    """MapError or PoolError naming the map when a training or validation building cannot be built."""
    from autorl_nav.env.world_cache import get_world
    from autorl_nav.train.buildings import check_apart

    names = [map_, *pool.get("maps", ())]  # (--pedestrians is checked by argparse)
    check_apart(names, list(pool.get("val_maps", ())))
    for name in [*names, *pool.get("val_maps", ())]:
        get_world(name)


def _add_pool_args(parser: argparse.ArgumentParser) -> None:
    """Where train and search run: --map, --scatter, --procedural, --val-maps, --val-procedural, --curriculum,
    --pedestrians and --no-reverse (_pool)."""
    parser.add_argument("--map", "--maps", dest="map", nargs="+", default=[TRAINING_MAP], metavar="MAP",
                        help="training buildings: bundled map names or ROS map YAML paths; each episode draws one")
    parser.add_argument("--scatter", type=_count, default=0, metavar="N",
                        help="add N copies of each training map with small obstacles scattered in its open space")
    parser.add_argument("--procedural", type=_count, default=0, metavar="N",
                        help="add N random floor plans (sim/floorplans.py) to the training buildings")
    parser.add_argument("--val-maps", nargs="+", default=[], metavar="MAP",
                        help="validation buildings (none of the training ones): evaluations and best policies")
    parser.add_argument("--pedestrians", type=_crowd, metavar="LO:HI",
                        help="pedestrians in training: each episode draws LO..HI of them walking (N: always N)")
    parser.add_argument("--no-reverse", action="store_true",
                        help="an action space without reverse (v >= 0): no forward/reverse switches (twirling)")
    parser.add_argument("--curriculum", action="store_true",
                        help="draw the training buildings for learnability, p(1-p) of their current success")
    parser.add_argument("--val-procedural", type=_count, metavar="N",
                        help=f"validate on N random floor plans of a seed range training never uses (default: "
                             f"{VALIDATION_FLOORPLANS} when training on several maps or floor plans without "
                             f"--val-maps, else 0: held-out episodes in the training building)")


def _crowd(text: str) -> tuple[int, int]:
    """argparse type: 'LO:HI' or 'N' pedestrians, 0 <= LO <= HI <= 200."""
    try:
        lo, hi = (int(v) for v in text.split(":")) if ":" in text else (int(text),) * 2
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be N or LO:HI integers, got {text!r}") from None
    if not 0 <= lo <= hi <= 200:
        raise argparse.ArgumentTypeError(f"must satisfy 0 <= LO <= HI <= 200, got {text!r}")
    return lo, hi


def _count(text: str) -> int:
    """argparse type: an integer 0..254."""
    value = int(text)
    if not 0 <= value < 255:
        raise argparse.ArgumentTypeError(f"must be 0 to 254, got {value}")
    return value


def _warn(message: str | None) -> None:
    """Print a warning line to stderr, if there is one."""
    if message:
        print(f"autorl-nav: warning: {message}", file=sys.stderr)


def _stop_on_sigterm(resumable: bool):
    """A SIGTERM handler for a search: exit with 143 through the normal unwinding, so that its workers are stopped
    too, saying whether --resume continues it (not for a storage in memory)."""
    then = "--resume continues it" if resumable else "its storage was in memory: its trials are lost"

    def stop(signum, frame) -> None:
        print(f"autorl-nav: SIGTERM: stopping the search and its workers; {then}", file=sys.stderr)
        raise SystemExit(128 + signal.SIGTERM)

    return stop


def _cmd_search(args: argparse.Namespace) -> int:
    """Run (or resume) the two-phase AutoRL search and print where its results are."""
    import time

    from autorl_nav.search.autorl import Search, SearchSettings, check_before_start
    from autorl_nav.search.executors import check_executor, make_executor
    from autorl_nav.search.storage import keeps_trials, masked
    from autorl_nav.search.presets import get_preset
    from autorl_nav.search.spaces import parse_range
    from autorl_nav.train.widths import PAPER_WIDTHS, one_unit_warning, parse_widths

    out = Path(args.out or f"runs/search_{args.task}_{Path(args.map[0]).stem}_{time.strftime('%Y%m%d-%H%M%S')}")
    if args.resume and not args.out:
        print("autorl-nav: error: --resume needs --out DIR (the search's directory)", file=sys.stderr)
        return 2
    widths = parse_widths(args.widths)  # None: the task's paper widths
    _warn(one_unit_warning(widths or PAPER_WIDTHS[args.task]))
    overrides = {k: getattr(args, k) for k in ("steps", "generation", "halving", "rungs", "reeval_seeds")
                 if getattr(args, k) is not None}
    if args.trials is not None:
        overrides.update(phase1_trials=args.trials, phase2_trials=args.trials)
    pool = _pool(args)
    settings = SearchSettings(task=args.task, map=pool.pop("map"), preset=get_preset(args.preset, args.algo, **overrides),
                              out_dir=str(out), storage=args.storage, study=args.study, seed=args.seed,
                              ranges=dict(parse_range(r) for r in args.range), phase2_objective=args.phase2_objective,
                              backend=args.backend, resume=args.resume, widths=widths,
                              ephemeral_storage=args.ephemeral_storage, pool={k: v for k, v in pool.items() if v})
    # (PyTorch checked for --backend torch)
    check_executor(args.executor)  # Ray installed for --executor ray
    check_before_start(settings)  # --out writable, the storage URL usable: nothing made yet
    _check_buildings(settings.map, settings.pool)  # a missing or malformed map fails here, before any training
    search = Search(settings)  # checks the ranges and opens the storage, before any training
    if args.resume and not search.stored():
        _warn(f"--resume: no search stored for study {args.study!r} in {masked(settings.storage_url)}; "
              f"starting a new one")
    executor = make_executor(args.executor, args.workers, args.address)
    resumable = keeps_trials(settings.storage_url)
    signal.signal(signal.SIGTERM, _stop_on_sigterm(resumable))
    try:
        summary = search.run(executor)
    except BaseException:  # SIGTERM, Ctrl-C or an error: no worker trains on after this process
        executor.close(cancel=True)
        raise
    executor.close()
    w1, w2 = summary["phase1"], summary["phase2"]
    n = w1["reeval_seeds"]
    judged = f"{n} training seed{'s' if n > 1 else ''} x {w1['reeval_episodes']} fresh episodes"
    hand = w1["seeded_reeval"]
    print(f"phase 1 winner: trial {w1['number']}, true objective {w1['reeval']['objective']:.3f} "
          f"+- {w1['reeval']['objective_se']:.3f} over {judged} (hand-tuned trial 0: "
          + (f"{hand['objective']:.3f})" if hand else "pruned or failed)"))
    print(f"phase 2 winner: trial {w2['number']}, shaped return {w2['reeval']['shaped_return']:.2f}, "
          f"true objective {w2['reeval']['objective']:.3f} +- {w2['reeval']['objective_se']:.3f}")
    print(f"best policy: {summary['best_policy']}")
    print(f"figures: {', '.join(summary['figures'])}")
    print(f"trials: {summary['trials_table']}" + (f"   dashboard: {summary['dashboard']}" if resumable else ""))
    return 0


def _cmd_maps(args: argparse.Namespace) -> int:
    """List the bundled maps with their size and free area."""
    from autorl_nav.sim.maps import bundled_map_names, load_map

    print(f"{'name':<18}{'size [m]':>16}{'res [m]':>9}{'free [m2]':>11}")
    for name in bundled_map_names():
        m = load_map(name)
        free = (~m.occupied).sum() * m.resolution**2
        print(f"{name:<18}{m.width_m:>7.1f} x {m.height_m:<6.1f}{m.resolution:>9.3f}{free:>11.0f}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    """Write one rendered frame of a freshly reset environment."""
    import gymnasium as gym
    from PIL import Image

    import autorl_nav  # noqa: F401

    env = gym.make("autorl_nav/P2P-v0" if args.task == "p2p" else "autorl_nav/PF-v0", map=args.map,
                   render_mode="rgb_array")
    env.reset(seed=args.seed)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(env.render()).save(out)
    print(json.dumps({"frame": str(out)}))
    return 0


def _cmd_policies(args: argparse.Namespace) -> int:
    """List every registered policy, then describe each saved policy file given."""
    from autorl_nav.policies.registry import REGISTRY, make_policy

    print(f"{'name':<14}{'task':<6}{'kind':<11}description")
    for name, e in REGISTRY.items():
        print(f"{name:<14}{e.task:<6}{e.kind:<11}{e.description}")
    for path in args.paths:
        cfg, _ = make_policy(path)
        print(f"{path}: a saved {cfg.task} policy, {cfg.obs_dim} inputs ({cfg.history} frames of "
              f"{cfg.n_beams} beams + {cfg.goal_dim} target values)")
    return 0


def _cmd_bc(args: argparse.Namespace) -> int:
    """Clone APF on a building into the P2P actor's network (policies/bc.py) and print its file and report."""
    from autorl_nav.policies.bc import clone_apf
    from autorl_nav.train.widths import PAPER_WIDTHS

    widths = PAPER_WIDTHS["p2p"].actor_widths  # the paper's P2P actor; policies/ does not import train/
    path, report = clone_apf(args.map, args.out, args.transitions, args.test, args.seed, args.epochs, widths=widths)
    print(json.dumps({"policy": str(path), **report._asdict()}))
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate policies on the sweeps' cells (resuming what DIR already has), then write the report."""
    from autorl_nav.eval.episodes import EPISODE_SEED
    from autorl_nav.eval.evaluate import evaluation
    from autorl_nav.eval.report import write_report
    from autorl_nav.sim.maps import bundled_map_names

    maps = args.maps or [m for m in bundled_map_names() if m != TRAINING_MAP]
    seed = EPISODE_SEED if args.seed is None else args.seed
    ev = evaluation(args.policies, maps, args.sweep or ["buildings"], args.episodes, args.out, task=args.task, seed=seed)
    ev.run()
    print(f"results: {Path(args.out) / 'results.csv'}\nreport: {write_report(args.out)}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    """Write DIR/report.md and report.html from a stored evaluation."""
    from autorl_nav.eval.report import write_report

    print(write_report(args.dir))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    """Write a saved policy as an ONNX model."""
    from autorl_nav.deploy.onnx_export import export_onnx
    from autorl_nav.policies.registry import saved_file

    print(export_onnx(saved_file(args.policy), args.onnx))
    return 0


class _DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that ends each option's line with its default, where it has one (not None, False or [])."""

    def _get_help_string(self, action: argparse.Action) -> str:
        """The option's help, with ' (default: ...)' unless it has no default worth showing."""
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser (and subcommand parsers) whose help shows the defaults."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _DefaultsFormatter)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    from autorl_nav import __version__

    parser = _Parser(prog="autorl-nav", description=__doc__)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True,
                                help="what to do; autorl-nav COMMAND --help lists its options")
    demo = sub.add_parser("demo", help="random vs straight-to-goal policy in a building, with a trajectory picture")
    demo.add_argument("--map", default=TRAINING_MAP, help="bundled map name or ROS map YAML path")
    demo.add_argument("--task", choices=("p2p", "pf"), default="p2p", help="p2p: reach a goal, pf: follow a path")
    demo.add_argument("--episodes", type=int, default=6, help="episodes per policy (the same ones for each)")
    demo.add_argument("--seed", type=int, default=0, help="seeds the episodes and their noise")
    demo.add_argument("--out", default="demo_out", help="output directory")
    demo.set_defaults(fn=_cmd_demo)
    tr = sub.add_parser("train", help="train DDPG or PPO agents (one per seed) and write a run directory")
    tr.add_argument("--algo", choices=("ddpg", "ppo"), default="ddpg",
                    help="the learner: ddpg (the paper's) or ppo (docs/training.md)")
    tr.add_argument("--task", choices=("p2p", "pf"), default="p2p", help="p2p: reach a goal, pf: follow a path")
    _add_pool_args(tr)
    tr.add_argument("--preset", choices=("default", "paper"), default="default", help="reward and shaping preset")
    tr.add_argument("--steps", type=int, default=400_000, help="env steps per agent")
    tr.add_argument("--seeds", type=int, default=3,
                    help="agents trained side by side, seeds seed..seed+N-1 (a multiple of the core count uses every core)")
    tr.add_argument("--seed", type=int, default=0, help="first seed")
    tr.add_argument("--n-envs", type=int, help="parallel environments per agent (default: DDPG 8, PPO 256)")
    tr.add_argument("--buffer-size", type=int, default=1_000_000,
                    help="replay transitions per agent, kept in memory and in the checkpoint: 282 bytes each for P2P, "
                         "290 for PF (float32), so the default costs about 850 MB for 3 P2P agents")
    tr.add_argument("--replay-dtype", choices=("float32", "float16"), default="float32",
                    help="how the replay memory stores observation frames (float16: half the memory, rounded to 11 bits)")
    tr.add_argument("--eval-every", type=int, default=50_000, help="env steps per agent between evaluations")
    tr.add_argument("--eval-episodes", type=int, default=64, help="held-out episodes per evaluation")
    tr.add_argument("--widths", metavar="A0,A1,A2/E0,E1/J0,J1",
                    help="actor / critic embedding / critic joint layer widths (default: the paper's for the task)")
    tr.add_argument("--backend", choices=("jax", "torch"), default="jax",
                    help="where the DDPG updates run: compiled JAX, or PyTorch (needs torch; "
                         "bench/experiments/update_backends.py measures both)")
    tr.add_argument("--n-step", type=int,
                    help="n-step returns, 1 to 20 (default 3; 1: DDPG's one-step target, as in the paper)")
    tr.add_argument("--bias-init", choices=("fan_in", "zero"), default="fan_in",
                    help="hidden-layer biases at init: uniform +-1/sqrt(fan-in) (DDPG paper) or 0 (TF-Agents)")
    tr.add_argument("--minutes", type=float, help="wall-clock budget: evaluate and stop after this long")
    tr.add_argument("--checkpoint-minutes", type=float, default=10.0,
                    help="rewrite the checkpoint (replay memories included) at the first evaluation this long after "
                         "the last one, and at the end; 0: at every evaluation")
    tr.add_argument("--out", help="run directory (default runs/<task>_<map>_<time>)")
    tr.add_argument("--resume", action="store_true", help="continue from the run directory's checkpoint")
    tr.add_argument("--learning-starts", type=int, default=5_000,
                    help="DDPG: env steps per agent of random actions before the first update (warned if --steps <= it)")
    tr.add_argument("--batch-size", type=int, help="DDPG: transitions per gradient update (default 256)")
    tr.add_argument("--updates-per-iter", type=int, metavar="N",
                    help="DDPG: gradient updates per step of all --n-envs environments; the update-to-data ratio is "
                         "N / n_envs (default 2)")
    tr.add_argument("--twin-critics", action="store_true",
                    help="DDPG: two critics, the target from the smaller Q (TD3's clipped double Q; off in the paper)")
    tr.add_argument("--policy-delay", type=int, metavar="D",
                    help="DDPG: the actor and the targets update every D-th critic update (TD3: 2; default 1)")
    tr.add_argument("--critic-layernorm", action="store_true", help="DDPG: LayerNorm in every hidden critic layer")
    tr.add_argument("--target-noise", type=float,
                    help="DDPG: TD3's target-policy smoothing, std of the noise on the target action (default 0: off)")
    tr.add_argument("--rollout-steps", type=int, help="PPO: steps of every environment per rollout (default 64)")
    tr.add_argument("--epochs", type=int, help="PPO: passes over each rollout (default 4)")
    tr.add_argument("--minibatches", type=int, help="PPO: minibatches per epoch (default 8)")
    tr.add_argument("--value-clip", action="store_true", help="PPO: clip the value loss around the rollout's values")
    tr.add_argument("--lr", type=float, help="PPO: Adam learning rate (default 3e-4)")
    tr.set_defaults(fn=_cmd_train)
    se = sub.add_parser("search", help="AutoRL: search the reward (phase 1), then the network widths (phase 2)")
    se.add_argument("--algo", choices=("ddpg", "ppo"), default="ddpg",
                    help="the learner every trial trains: ddpg (the paper's) or ppo (docs/search.md: each preset's "
                         "budget per learner)")
    se.add_argument("--task", choices=("p2p", "pf"), default="p2p", help="p2p: reach a goal, pf: follow a path")
    _add_pool_args(se)
    se.add_argument("--preset", choices=("quick", "standard", "paper"), default="quick",
                    help="budget: quick (2 cores, <= 15 min), standard (a workstation), paper (a cluster; DDPG only)")
    se.add_argument("--storage", help="Optuna storage URL (default: sqlite file study.db in --out)")
    se.add_argument("--ephemeral-storage", action="store_true",
                    help="allow a --storage that keeps nothing (sqlite:// in memory): its trials are lost at the end")
    se.add_argument("--study", default="autorl", help="study name prefix (phases are <study>-phase1, -phase2)")
    se.add_argument("--executor", choices=("local", "ray"), default="local",
                    help="where trials train: local processes (--workers) or a Ray cluster (--address; needs ray)")
    se.add_argument("--workers", type=int, default=1, help="local executor: worker processes (1: this process)")
    se.add_argument("--address", help="Ray cluster address (default: start a local Ray instance)")
    se.add_argument("--range", action="append", default=[], metavar="NAME=LOW:HIGH",
                    help="override a search range, e.g. reward.goal=0:30 or actor_widths.0=8:128 (repeatable)")
    se.add_argument("--widths", metavar="A0,A1,A2/E0,E1/J0,J1",
                    help="phase 1's networks and phase 2's trial 0; phase 2 searches one width per layer of them "
                         "(default: the paper's for the task)")
    se.add_argument("--phase2-objective", choices=("return", "true"), default="return",
                    help="phase 2 maximizes the shaped return (the paper) or the true objective")
    se.add_argument("--trials", type=int, help="override the preset's trials per phase")
    se.add_argument("--generation", type=int, help="override the preset's trials per generation (CMA-ES popsize)")
    se.add_argument("--steps", type=int, help="override the preset's env steps per trial")
    se.add_argument("--halving", type=int, metavar="ETA",
                    help="successive halving: each generation trains all trials briefly, keeps the best 1/ETA, and "
                         "so on up to the full budget (ETA >= 2; 1: off; default: the preset's, 3 for standard, "
                         "off otherwise)")
    se.add_argument("--rungs", type=int, help="halving rungs below the full budget (default 2: steps/ETA^2, steps/ETA)")
    se.add_argument("--reeval-seeds", type=int, metavar="N",
                    help="training seeds each phase's top trials are judged over before a winner is named (their "
                         "own and N-1 retrained; default: the preset's, 3 for standard and paper, 1 for quick)")
    se.add_argument("--seed", type=int, default=0, help="seeds the samplers and every trial's training")
    se.add_argument("--backend", choices=("jax", "torch"), default="jax", help="DDPG update backend")
    se.add_argument("--out", help="search directory (default runs/search_<task>_<map>_<time>)")
    se.add_argument("--resume", action="store_true", help="continue the search stored for --out / --storage")
    se.set_defaults(fn=_cmd_search)
    pol = sub.add_parser("policies", help="list the policies that run by name (baselines, bundled, saved files)")
    pol.add_argument("paths", nargs="*", help="saved policy files to describe (path.npz / path.json)")
    pol.set_defaults(fn=_cmd_policies)
    bc = sub.add_parser("bc", help="behaviour cloning of APF: collect, fit the P2P actor, save it")
    bc.add_argument("--map", default=TRAINING_MAP, help="bundled map name or ROS map YAML path")
    bc.add_argument("--transitions", type=int, default=100_000, help="training transitions")
    bc.add_argument("--test", type=int, default=10_000, help="held-out test transitions")
    bc.add_argument("--epochs", type=int, default=300, help="epochs of 20 batches of 512")
    bc.add_argument("--seed", type=int, default=0, help="seeds the episodes, the split and the fit")
    bc.add_argument("--out", default="bc_p2p", help="policy file stem (writes .npz and .json)")
    bc.set_defaults(fn=_cmd_bc)
    ev = sub.add_parser("evaluate", help="the paper's evaluation: policies x buildings x sweeps, a results table, "
                                          "figures and a report")
    ev.add_argument("--policies", nargs="+", required=True,
                    help="registry names (autorl-nav policies), saved policy files, or autorl:RUN_DIR (a search's "
                         "best policy)")
    ev.add_argument("--task", choices=["p2p", "pf"], help="refuse policies of the other task (default: each "
                                                           "policy runs its own task's episodes)")
    ev.add_argument("--map", "--maps", dest="maps", action="extend", nargs="+",
                    help="bundled map names or ROS map YAML paths (default: the bundled evaluation buildings)")
    ev.add_argument("--sweep", action="extend", nargs="+", choices=["buildings", "pedestrians", "length", "noise", "all"],
                    help="what to vary (default: buildings)")
    ev.add_argument("--episodes", type=int, default=100, help="episodes per cell (the same ones for every policy)")
    ev.add_argument("--seed", type=int, help="root of the episodes, the noise and the crowds (default: the held-out "
                                             "evaluation seed, which training never uses)")
    ev.add_argument("--out", required=True, help="results directory; an existing one is resumed")
    ev.set_defaults(fn=_cmd_evaluate)
    rep = sub.add_parser("report", help="write report.md and report.html of an evaluation directory")
    rep.add_argument("dir", help="an evaluation's results directory (autorl-nav evaluate --out)")
    rep.set_defaults(fn=_cmd_report)
    ex = sub.add_parser("export", help="write a saved policy as an ONNX model (obs -> (v, omega))")
    ex.add_argument("policy", help="bundled name (bc, ddpg-hand, ddpg-hand-pf), saved policy file, or autorl:RUN_DIR")
    ex.add_argument("--onnx", required=True, help="output .onnx path")
    ex.set_defaults(fn=_cmd_export)
    maps = sub.add_parser("maps", help="list the bundled maps")
    maps.set_defaults(fn=_cmd_maps)
    render = sub.add_parser("render", help="write a rendered frame of an environment to a PNG")
    render.add_argument("--map", default=TRAINING_MAP, help="bundled map name or ROS map YAML path")
    render.add_argument("--task", choices=("p2p", "pf"), default="p2p", help="p2p: reach a goal, pf: follow a path")
    render.add_argument("--seed", type=int, default=0, help="seeds the episode drawn")
    render.add_argument("--out", default="frame.png", help="PNG file to write")
    render.set_defaults(fn=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse, run, and turn known input errors into a message and exit code 2."""
    args = build_parser().parse_args(argv)
    for name in ("episodes", "seeds", "steps", "n_envs", "eval_episodes", "workers", "trials", "generation", "halving",
                 "rungs", "reeval_seeds", "transitions", "test", "epochs"):
        if getattr(args, name, None) is not None and getattr(args, name) < 1:
            print(f"autorl-nav: error: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2
    from autorl_nav.sim.maps import MapError
    from autorl_nav.train.devices import use_cpu_cores

    try:
        use_cpu_cores()  # one JAX CPU device per core: train() splits its populations over them
        return args.fn(args)
    except (MapError, ValueError) as err:  # CheckpointError, PolicyFileError, StorageError, SearchSpaceError too
        print(f"autorl-nav: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
