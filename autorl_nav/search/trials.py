"""What an executor runs: one population of trials trained as one vmapped call, and re-evaluations of saved
policies. Plain data in, plain data out, so that a job travels to a worker process or a Ray node."""

from __future__ import annotations

import csv
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autorl_nav.train.config import Hparams, TrainConfig

REEVAL_SEED = 3_000_017  # root of re-evaluation episodes: neither training nor the trial evaluations use it


@dataclass(frozen=True)
class PopulationJob:
    """Trials of one static shape, trained together in run_dir (resumable from its checkpoint)."""

    cfg: TrainConfig
    hparams: Hparams  # (K, ...) NumPy leaves
    numbers: tuple[int, ...]  # (K,) Optuna trial numbers, in agent order
    seed: int  # search seed; a trial's key is fold_in(fold_in(key(seed), phase), number)
    phase: int
    run_dir: str
    progress: bool = False
    replicas: tuple[int, ...] = ()  # (K,) training seed of each agent (0: the trial's own; r > 0: a retrained
    # copy judged beside it, key fold_in(trial key, r)); () for all 0


@dataclass(frozen=True)
class ReevalJob:
    """Re-evaluate a saved policy on episodes from REEVAL_SEED."""

    cfg: TrainConfig  # the trial's config (map, task, shapes); eval_episodes = the re-evaluation's episodes
    env_params: dict  # the trial's EnvParams fields (NumPy)
    policy: str  # path of the saved policy
    number: int


def trial_keys(seed: int, phase: int, numbers: tuple[int, ...], replicas: tuple[int, ...] = ()):
    """(K,) JAX keys, one per agent, independent of how trials are grouped into populations: replica 0 is the
    trial's own key, replica r > 0 the trial's key folded with r."""
    import jax

    root = jax.random.fold_in(jax.random.key(seed), phase)
    keys = jax.vmap(lambda n: jax.random.fold_in(root, n))(np.asarray(numbers, np.uint32))
    if not any(replicas):
        return keys
    folded = jax.vmap(jax.random.fold_in)(keys, np.asarray(replicas, np.uint32))
    own = np.asarray(replicas) == 0
    return jax.random.wrap_key_data(np.where(own[:, None], jax.random.key_data(keys), jax.random.key_data(folded)))


def replicas_of(job: PopulationJob) -> tuple[int, ...]:
    """(K,) training seed of each agent of the job."""
    return job.replicas or (0,) * len(job.numbers)


def failed_outcomes(job: PopulationJob, error: str) -> list[dict]:
    """Outcomes of a job's agents that could not be trained."""
    return [{"number": n, "replica": r, "failed": True, "error": error} for n, r in zip(job.numbers, replicas_of(job))]


def run_population(job: PopulationJob) -> list[dict]:
    """Train the job's population; one outcome dict per trial (objective of the last evaluation, its standard
    error, learning curves, saved policy). An exception fails every trial of the job instead of the search."""
    try:
        from autorl_nav.train.loop import train

        keys = trial_keys(job.seed, job.phase, job.numbers, job.replicas)
        res = train(job.cfg, job.hparams, keys, out_dir=job.run_dir, resume=True, progress=job.progress,
                    split=False)  # one device: the same bits on every executor
    except Exception as err:  # noqa: BLE001 - a crashed population is recorded, the search goes on
        return failed_outcomes(job, f"{type(err).__name__}: {err}\n{traceback.format_exc(limit=3)}")
    curves = {k: np.asarray(v) for k, v in res.curves.items()}
    out = []
    for i, (n, replica) in enumerate(zip(job.numbers, replicas_of(job))):
        last = {k: float(v[-1, i]) for k, v in curves.items()}
        failed = bool(res.failed[i]) or not np.isfinite(last["objective"])
        out.append({"number": n, "replica": replica, "failed": failed,
                    "error": "diverged (NaN or inf in losses or parameters)" if res.failed[i] else None,
                    **last, "eval_steps": res.eval_steps.tolist(),
                    "curve": {k: v[:, i].tolist() for k, v in curves.items()},
                    "policy": str(Path(job.run_dir) / "policies" / f"agent_{i}.npz"), "agent": i,
                    "run_dir": job.run_dir, "wall_s": round(res.wall_s, 1)})
    return out


def run_reeval(job: ReevalJob) -> dict:
    """{'number', 'objective', 'objective_se', 'success', 'shaped_return'} of a saved policy on fresh episodes."""
    import jax
    import jax.numpy as jnp

    from autorl_nav.env.config import EnvParams
    from autorl_nav.policies.networks import params_of
    from autorl_nav.policies.saved import load_policy
    from autorl_nav.train.evaluate import eval_scenarios, evaluate
    from autorl_nav.train.loop import worlds

    policy = load_policy(job.policy)  # its own input scale: a PPO actor's holds the observation normalization
    params = EnvParams(**{k: jnp.asarray(v) for k, v in job.env_params.items()})
    world = worlds(job.cfg)[1]
    scenarios = eval_scenarios(job.cfg, params, world, REEVAL_SEED)
    ev = jax.jit(evaluate, static_argnums=(0, 5))(job.cfg.for_eval(), params_of(policy.layers), params, world,
                                                  scenarios, REEVAL_SEED, jnp.asarray(policy.obs_scale))
    return {"number": job.number, **{k: float(getattr(ev, k)) for k in ("objective", "objective_se", "success",
                                                                         "shaped_return")}}


def drop_checkpoint(run_dir: str | Path) -> None:
    """Delete a finished population's checkpoint (its replay memory is most of a search's disk); the learning
    curves, policies and summary stay."""
    for name in ("checkpoint.json", "checkpoint.npz"):  # the JSON first: without it there is no checkpoint
        (Path(run_dir) / name).unlink(missing_ok=True)


def steps_done(run_dir: str | Path) -> int:
    """Env steps per agent that a population has logged so far (0 before its first chunk)."""
    path = Path(run_dir) / "train.csv"
    if not path.exists():
        return 0
    try:
        with path.open() as f:
            rows = list(csv.reader(f))
        return int(rows[-1][0]) if len(rows) > 1 else 0
    except (ValueError, IndexError):  # a row half-written right now
        return 0
