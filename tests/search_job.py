"""A tiny two-phase search in an empty room, shared by the search tests and run as a subprocess by the kill test:
python -m tests.search_job OUT_DIR [STORAGE_URL|-] [--resume] [--halving] [--ray]."""

import dataclasses
import os
import sys
import tempfile

os.environ.setdefault("AUTORL_NAV_CACHE", os.path.join(tempfile.gettempdir(), "autorl_nav_test_cache"))

from autorl_nav.search.autorl import Search, SearchSettings  # noqa: E402
from autorl_nav.search.presets import get_preset  # noqa: E402
from autorl_nav.sim.maps import save_map  # noqa: E402
from autorl_nav.sim.procedural import empty_room  # noqa: E402

# reward trials: a generation of 4 then one CMA-ES trial; width trials: 2 of a first generation; a few hundred
# updates each
TINY = get_preset("quick", phase1_trials=5, phase2_trials=2, generation=4, population=4, steps=1_200, n_envs=4,
                  buffer_size=2_400, eval_every=400, eval_episodes=8, eval_max_steps=100, reeval_top=1,
                  reeval_episodes=16)
# the same with successive halving: every generation trains at 600 steps, keeps the best half, trains those to 1,200
TINY_HALVING = dataclasses.replace(TINY, halving=2, rungs=1)
# narrow width ranges keep phase 2's compiles small
RANGES = {f"{f}.{i}": (4, 24) for f, n in (("actor_widths", 3), ("critic_embed", 2), ("critic_joint", 2))
          for i in range(n)}
RANGES.update({"actor_widths.0": (4, 64), "critic_embed.0": (4, 64), "critic_embed.1": (4, 24)})


def room_yaml(folder: str) -> str:
    """The 12 x 12 m empty room as a ROS map in folder (worker processes load it by path)."""
    return str(save_map(empty_room(12.0, 12.0), os.path.join(folder, "room.yaml")))


def settings(out: str, map_yaml: str, storage: str | None = None, resume: bool = False, **kw) -> SearchSettings:
    """The tiny search's settings (preset=TINY_HALVING for the halving one)."""
    return SearchSettings(task="p2p", map=map_yaml, preset=kw.pop("preset", TINY), out_dir=out, storage=storage,
                          ranges=RANGES, resume=resume, seed=kw.pop("seed", 0), **kw)


def run(out: str, map_yaml: str, executor, storage: str | None = None, resume: bool = False, **kw) -> dict:
    """Run the tiny search to the end on executor; its summary."""
    return Search(settings(out, map_yaml, storage, resume, **kw), progress=False).run(executor)


if __name__ == "__main__":
    from autorl_nav.search.executors import LocalExecutor

    out, storage = sys.argv[1], (sys.argv[2] if len(sys.argv) > 2 and sys.argv[2] != "-" else None)
    preset = TINY_HALVING if "--halving" in sys.argv else TINY
    if "--ray" in sys.argv:  # in a process of its own: Ray's threads stay out of the test process
        from autorl_nav.search.executors import RayExecutor

        executor = RayExecutor("local")
    else:
        executor = LocalExecutor(1)
    try:
        run(out, room_yaml(out), executor, storage, "--resume" in sys.argv, preset=preset)
    finally:
        executor.close()
