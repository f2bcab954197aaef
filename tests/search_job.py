"""A tiny two-phase search in an empty room, shared by the search tests and run by them as a subprocess (the test
process itself never trains: a long-lived process that had compiled many JAX programs crashed inside XLA):

python -m tests.search_job OUT [STORAGE_URL|-] [--study NAME] [--resume] [--halving] [--ray | --workers N]
                           [--seed S] [--phase1-only] [--flaky] [--quick] [--ppo]

OUT gets the room's map, the default SQLite storage (unless STORAGE_URL) and the search's outputs; summary.json
once both phases are done."""

import argparse
import dataclasses
import os
import sys
import tempfile

from tests.xla_level import compile_fast

os.environ.setdefault("AUTORL_NAV_CACHE", os.path.join(tempfile.gettempdir(), "autorl_nav_test_cache"))
# A tiny search is compile-bound (some 230 XLA programs, each run briefly): the CPU backend at LLVM -O0 takes it
# from 110-130 s to 90 s. Set before JAX is imported; worker processes and Ray's workers inherit it. Searches are
# compared only with searches run here (floating-point rounding differs from -O2, so trials do too); --quick,
# whose figures bench/autorl_quick.py documents, keeps the default (search_runs.job also takes the suite's -O0,
# tests/conftest.py, out of its environment).
if "--quick" not in sys.argv:
    compile_fast()

from autorl_nav.search.autorl import Search, SearchSettings  # noqa: E402
from autorl_nav.search.presets import get_preset  # noqa: E402
from autorl_nav.sim.maps import save_map  # noqa: E402
from autorl_nav.sim.procedural import empty_room  # noqa: E402

# reward trials: a generation of 4 then one CMA-ES trial; width trials: 2 of a first generation; a few hundred
# updates each
TINY = get_preset("quick", phase1_trials=5, phase2_trials=2, generation=4, population=4, steps=1_200, n_envs=4,
                  buffer_size=2_400, eval_every=400, eval_episodes=8, eval_max_steps=100, reeval_top=1,
                  reeval_episodes=16)
# the same with successive halving: every generation trains at 600 steps, keeps the best half, trains those to 1,200;
# each phase's winner is judged over 2 training seeds (its own and one retrained)
TINY_HALVING = dataclasses.replace(TINY, halving=2, rungs=1, reeval_seeds=2)
# the tiny search with PPO: 2 evaluations of one chunk (2 rollouts of 8 environments x 64 steps) each
TINY_PPO = get_preset("quick", "ppo", phase1_trials=5, phase2_trials=2, generation=4, population=4, steps=2_048,
                      n_envs=8, eval_every=1_024, eval_episodes=8, eval_max_steps=100, reeval_top=1,
                      reeval_episodes=16)
# narrow width ranges keep phase 2's compiles small
RANGES = {f"{f}.{i}": (4, 24) for f, n in (("actor_widths", 3), ("critic_embed", 2), ("critic_joint", 2))
          for i in range(n)}
RANGES.update({"actor_widths.0": (4, 64), "critic_embed.0": (4, 64), "critic_embed.1": (4, 24)})
FLAKY_ERRORS = ("worker lost", "diverged (NaN or inf in losses or parameters)")


def room_yaml(folder: str) -> str:
    """The 12 x 12 m empty room as a ROS map in folder (worker processes load it by path)."""
    return str(save_map(empty_room(12.0, 12.0), os.path.join(folder, "room.yaml")))


def settings(out: str, map_yaml: str, storage: str | None = None, resume: bool = False, **kw) -> SearchSettings:
    """The tiny search's settings (preset=TINY_HALVING for the halving one)."""
    return SearchSettings(task=kw.pop("task", "p2p"), map=map_yaml, preset=kw.pop("preset", TINY), out_dir=out,
                          storage=storage, ranges=kw.pop("ranges", RANGES), resume=resume, seed=kw.pop("seed", 0), **kw)


def run(out: str, map_yaml: str, executor, storage: str | None = None, resume: bool = False, **kw) -> dict:
    """Run the tiny search to the end on executor; its summary."""
    return Search(settings(out, map_yaml, storage, resume, **kw), progress=False).run(executor)


def make_flaky() -> None:
    """In-process jobs only (LocalExecutor(1)): the phase-1 population holding trial 4 dies ('worker lost'), and
    phase 2's trial 1 comes back diverged."""
    from autorl_nav.search import autorl

    real = autorl.run_population

    def flaky(job):
        if job.phase == 1 and 4 in job.numbers:  # the worker dies
            raise RuntimeError(FLAKY_ERRORS[0])
        outcomes = real(job)
        for o in outcomes:
            if job.phase == 2 and o["number"] == 1:  # the agent diverged
                o.update(failed=True, error=FLAKY_ERRORS[1])
        return outcomes

    autorl.run_population = flaky


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line above."""
    p = argparse.ArgumentParser(prog="python -m tests.search_job", description=__doc__.split("\n\n")[0])
    p.add_argument("out", help="search directory")
    p.add_argument("storage", nargs="?", default="-", help="Optuna storage URL; '-' (default): OUT/study.db")
    p.add_argument("--study", default="autorl", help="study name prefix")
    p.add_argument("--resume", action="store_true", help="continue the stored search")
    p.add_argument("--halving", action="store_true", help="TINY_HALVING instead of TINY")
    p.add_argument("--ppo", action="store_true", help="TINY_PPO instead of TINY: every trial trains PPO")
    p.add_argument("--ray", action="store_true", help="jobs on a local Ray cluster")
    p.add_argument("--workers", type=int, default=1, help="LocalExecutor(N) (1: jobs in this process)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--phase1-only", action="store_true", help="run phase 1 only, as if killed between the phases")
    p.add_argument("--flaky", action="store_true", help="trial 4 of phase 1 crashes, trial 1 of phase 2 diverges")
    p.add_argument("--quick", action="store_true",
                   help="not the tiny search: the quick preset itself in train_gdc3_wing with the default ranges")
    args = p.parse_args(argv)
    if args.flaky and (args.ray or args.workers != 1):
        p.error("--flaky patches this process's jobs: it needs --workers 1 and no --ray")
    return args


def main(argv: list[str] | None = None) -> None:
    """Run the search the command line asks for."""
    from autorl_nav.search.executors import LocalExecutor

    args = parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    storage = None if args.storage == "-" else args.storage
    if args.quick:
        s = SearchSettings(task="p2p", map="train_gdc3_wing", preset=get_preset("quick"), out_dir=args.out,
                           storage=storage, study=args.study, seed=args.seed, resume=args.resume)
    else:
        s = settings(args.out, room_yaml(args.out), storage, args.resume, study=args.study, seed=args.seed,
                     preset=TINY_PPO if args.ppo else TINY_HALVING if args.halving else TINY)
    if args.flaky:
        make_flaky()
    if args.ray:  # in a process of its own: Ray's threads stay out of the test process
        from autorl_nav.search.executors import RayExecutor

        executor = RayExecutor("local")
    else:
        executor = LocalExecutor(args.workers)
    try:
        search = Search(s, progress=False)
        if args.phase1_only:
            search.run_phase(1, None, executor)
        else:
            search.run(executor)
    finally:
        executor.close()


if __name__ == "__main__":
    main()
