"""A training run directory: config.json, train.csv / eval.csv learning curves, TensorBoard events,
the latest checkpoint, final and best policies, and summary.json."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import warnings
from pathlib import Path

import jax
import numpy as np

from autorl_nav.files import TRAINING_RUN_FILES, replace_file
from autorl_nav.train import learners
from autorl_nav.train.config import DDPG_OPTIONS, POOL_DEFAULTS, PPO_FIELDS, TrainConfig
from autorl_nav.train.learners import LOSS_COLUMNS
from autorl_nav.train.evaluate import EvalStats

TRAIN_COLUMNS = ("env_steps", "agent", "wall_s", "episodes", "train_success", "train_return", "critic_loss",
                 "actor_loss", "q_mean")  # DDPG's; PPO's end in its own losses (train_columns)
CURRICULUM_COLUMNS = ("env_steps", "building", "name", "success", "weight")  # each probe of the curriculum
EVAL_COLUMNS = ("env_steps", "agent", "wall_s", *EvalStats._fields, "failed")
BEST_POLICY = "agent_{}_best"  # policies/<name>: an agent's actor at its best held-out evaluation
RUN_FILES = (*TRAINING_RUN_FILES, "summary.json", "policies", "tb")  # any of them: the directory holds a run
STALE_TEMPS = tuple(f".{name}.*.tmp" for name in ("checkpoint.npz", "checkpoint.json", "config.json", "summary.json",
                                                 "train.csv", "eval.csv")) + ("policies/.agent_*.tmp",)  # killed writes


class RunDirError(ValueError):
    """A run directory cannot take the run asked of it (it holds another run, or rows it cannot read); names it."""


class RunDirWarning(UserWarning):
    """A resumed run directory held no checkpoint, so the run starts over from step 0."""


def run_files(root: str | Path) -> list[str]:
    """The RUN_FILES that root holds: [] for a directory that is new, empty or holds no run."""
    return [name for name in RUN_FILES if (Path(root) / name).exists()]


def kept_rows(path: Path, columns: tuple, steps: int) -> str | None:
    """path's CSV text cut back to the rows of env_steps <= steps (a half-written last line dropped); None when
    no row is left. RunDirError naming the file when its header is not `columns` or a row's env_steps is no integer."""
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):  # killed while writing it
        lines = lines[:-1]
    reader = csv.DictReader(io.StringIO("".join(lines)))
    if reader.fieldnames is None:
        return None
    if tuple(reader.fieldnames) != columns:
        raise RunDirError(f"{path}: columns {reader.fieldnames} are not those of this version {list(columns)}; "
                          f"start a new run directory instead")
    rows = []
    for row in reader:
        try:
            if int(row["env_steps"]) <= steps:
                rows.append(row)
        except (TypeError, ValueError):
            raise RunDirError(f"{path}: line {reader.line_num}: env_steps {row['env_steps']!r} is not an integer") from None
    if not rows:
        return None
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=columns)
    w.writeheader()
    w.writerows(rows)
    return out.getvalue()


def train_columns(cfg: TrainConfig) -> tuple[str, ...]:
    """train.csv's columns for cfg's learner."""
    return (*TRAIN_COLUMNS[:6], *LOSS_COLUMNS[cfg.algo])


def config_dict(cfg: TrainConfig) -> dict:
    """TrainConfig as plain JSON data; a DDPG run's leaves out PPO's fields, and every run DDPG's options where
    they are the paper's (DDPG_OPTIONS) and the pool's where it is one building (POOL_DEFAULTS): its files read as
    before those came."""
    doc = json.loads(json.dumps(dataclasses.asdict(cfg)))
    doc["env"] = env_dict(cfg.env)
    defaults = {**DDPG_OPTIONS, **{k: list(v) if isinstance(v, tuple) else v for k, v in POOL_DEFAULTS.items()}}
    doc = {k: v for k, v in doc.items() if not (k in defaults and v == defaults[k])}
    return {k: v for k, v in doc.items() if k not in PPO_FIELDS} if cfg.algo == "ddpg" else doc


def env_dict(env) -> dict:
    """EnvConfig as plain data, without ped_count_min where it is -1 (files read as before it came)."""
    doc = dataclasses.asdict(env)
    return {k: v for k, v in doc.items() if not (k == "ped_count_min" and v == -1)}


DEPLOY_PARAMS = ("goal_radius", "eval_goal_radius", "wp_spacing", "wp_radius")  # EnvParams a deployed policy needs


def hparams_dict(hp) -> dict:
    """Population Hparams (or PPOHparams) as nested lists (agent axis first)."""
    env = {k: np.asarray(v).tolist() for k, v in hp.env._asdict().items()}
    return {"env": env, **{k: np.asarray(v).tolist() for k, v in hp._asdict().items() if k != "env"}}


class RunDir:
    """Writes one run's files; every file is either appended row by row or replaced atomically. Nothing is written
    before prepare() has checked the directory and begin() has been called."""

    def __init__(self, root: str | Path, cfg: TrainConfig, hp):
        self.root = Path(root)
        self.cfg, self.hp = cfg, hp
        self.k = int(np.shape(hp.gamma)[0])
        self.curves = {"train.csv": train_columns(cfg), "eval.csv": EVAL_COLUMNS,
                       **({"curriculum.csv": CURRICULUM_COLUMNS} if cfg.curriculum else {})}
        self.building_weights = None  # (B,) the curriculum's draw weights at the loaded checkpoint (load)
        self._tb = None
        self._curves: dict[str, str | None] = {}  # name -> its text cut back to the start, written by begin()
        self._start = 0  # env steps per agent the run starts from (prepare)

    # --- opening ----------------------------------------------------------------------------------
    def _made_here(self, config, hparams) -> bool:
        """Whether a stored config and hparams (config.json's, a checkpoint's) are this run's."""
        return config == config_dict(self.cfg) and hparams == hparams_dict(self.hp)

    def prepare(self, resume: bool) -> bool:
        """Check, writing nothing, that the directory can take this run; True when it continues from the checkpoint.
        Without resume a directory that holds a run is refused; with resume one whose checkpoint (or, without one,
        config.json) is another config's, and one without a checkpoint starts over from step 0 with a RunDirWarning."""
        from autorl_nav.train.checkpoint import CheckpointError, read_meta

        if self.root.exists() and not self.root.is_dir():
            raise RunDirError(f"{self.root}: is a file, not a run directory")
        found = run_files(self.root)
        if not resume:
            if found:
                raise RunDirError(f"{self.root}: already holds a run ({', '.join(found)}); continue it with --resume "
                                  f"(train(resume=True)), or choose a new --out directory")
            return False
        js = self.root / "checkpoint.json"
        if js.exists():
            meta = read_meta(js)
            if not self._made_here(meta.get("config"), meta.get("hparams")):
                raise CheckpointError(f"{js}: made with a different config or hparams than this run's "
                                      f"(see {self.root / 'config.json'}); start a new run directory instead")
            self._start = int(meta["steps"])
        elif (self.root / "config.json").exists():
            try:
                doc = json.loads((self.root / "config.json").read_text())
            except (OSError, ValueError) as e:
                raise RunDirError(f"{self.root / 'config.json'}: not valid JSON ({e})") from None
            if not isinstance(doc, dict) or not self._made_here(doc.get("train"), doc.get("hparams")):
                raise RunDirError(f"{self.root / 'config.json'}: another config or hparams than this run's, and no "
                                  f"checkpoint.json to resume; start a new run directory instead")
        self._curves = {name: kept_rows(self.root / name, columns, self._start) for name, columns in self.curves.items()
                        if (self.root / name).exists()}
        if found and not js.exists():
            warnings.warn(f"{self.root}: no checkpoint.json to resume from (the run stopped before its first "
                          f"checkpoint): starting over from step 0, its train.csv and eval.csv rows replaced",
                          RunDirWarning, stacklevel=3)
        return js.exists()

    def begin(self) -> None:
        """Make the directory this run's: stale temp files of killed writes removed, the learning curves cut back to
        where the run starts (prepare), config.json written."""
        self.root.mkdir(parents=True, exist_ok=True)
        for pattern in STALE_TEMPS:
            for tmp in self.root.glob(pattern):
                tmp.unlink(missing_ok=True)
        for name, text in self._curves.items():
            if text is None:
                (self.root / name).unlink(missing_ok=True)
            else:
                replace_file(self.root / name, text.encode())
        doc = {"train": config_dict(self.cfg), "hparams": hparams_dict(self.hp)}
        replace_file(self.root / "config.json", json.dumps(doc, indent=1).encode())

    # --- learning curves --------------------------------------------------------------------------
    def _append(self, name: str, columns: tuple, rows: list[dict]) -> None:
        """Append rows to a CSV file, writing the header first if the file is new."""
        path = self.root / name
        new = not path.exists()
        with path.open("a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=columns)
            if new:
                w.writeheader()
            w.writerows(rows)

    def writers(self):
        """One TensorBoard SummaryWriter per agent under tb/agent_<i>; a resumed run's hide the events an earlier one
        logged after the step it starts from (TensorBoard's purge_step)."""
        if self._tb is None:
            from tensorboardX import SummaryWriter

            purge = self._start + 1 if (self.root / "tb").exists() else None
            self._tb = [SummaryWriter(str(self.root / "tb" / f"agent_{i}"), purge_step=purge) for i in range(self.k)]
        return self._tb

    def log_chunk(self, steps: int, stats, wall_s: float) -> None:
        """Training statistics of the last chunk, per agent."""
        s = jax.tree.map(np.asarray, stats)
        rows = []
        for i in range(self.k):
            eps = int(s.episodes[i])
            row = dict(env_steps=steps, agent=i, wall_s=round(wall_s, 2), episodes=eps,
                       train_success=float(s.successes[i]) / max(eps, 1), train_return=float(s.return_sum[i]) / max(eps, 1),
                       **{key: float(getattr(s, key)[i]) for key in LOSS_COLUMNS[self.cfg.algo]})
            rows.append(row)
            for key in self.curves["train.csv"][3:]:
                self.writers()[i].add_scalar(f"train/{key}", row[key], steps)
        self._append("train.csv", self.curves["train.csv"], rows)

    def log_eval(self, steps: int, ev: EvalStats, failed: np.ndarray, wall_s: float) -> None:
        """One evaluation of every agent."""
        rows = []
        for i in range(self.k):
            row = dict(env_steps=steps, agent=i, wall_s=round(wall_s, 2), failed=bool(failed[i]),
                       **{f: float(np.asarray(getattr(ev, f))[i]) for f in EvalStats._fields})
            rows.append(row)
            for f in EvalStats._fields:
                self.writers()[i].add_scalar(f"eval/{f}", row[f], steps)
            self.writers()[i].flush()
        self._append("eval.csv", EVAL_COLUMNS, rows)

    def log_curriculum(self, steps: int, names: list[str], success: np.ndarray, weights: np.ndarray) -> None:
        """One probe of the curriculum: each training building's success (population mean) and new draw weight."""
        rows = [dict(env_steps=steps, building=b, name=n, success=float(p), weight=float(w))
                for b, (n, p, w) in enumerate(zip(names, success, weights))]
        self._append("curriculum.csv", CURRICULUM_COLUMNS, rows)

    # --- checkpoints ------------------------------------------------------------------------------
    def save(self, state, history: list, building_weights: np.ndarray | None = None) -> None:
        """Replace the latest checkpoint (the whole population state, replay memory included, and the curriculum's
        draw weights)."""
        from autorl_nav.train.checkpoint import save_checkpoint

        meta = {"config": config_dict(self.cfg), "hparams": hparams_dict(self.hp),
                "steps": int(np.asarray(state.steps)[0]),
                "history": [[s, {f: np.asarray(getattr(e, f)).tolist() for f in EvalStats._fields}] for s, e in history]}
        if building_weights is not None:
            meta["building_weights"] = np.asarray(building_weights).tolist()
        save_checkpoint(self.root / "checkpoint", state, meta)

    def load(self, template):
        """(state, history) from the latest checkpoint; refuses one made with another config or population."""
        from autorl_nav.train.checkpoint import CheckpointError, load_checkpoint

        path = self.root / "checkpoint"
        state, meta = load_checkpoint(path, template)
        if not self._made_here(meta.get("config"), meta.get("hparams")):
            raise CheckpointError(f"{path}.json: made with a different config or hparams than this run's "
                                  f"(see {self.root / 'config.json'}); start a new run directory instead")
        if "building_weights" in meta:
            self.building_weights = np.asarray(meta["building_weights"], np.float32)
        nan = np.full(self.k, np.nan)  # a field that a checkpoint of an earlier version lacks (reversals)
        history = [(s, EvalStats(**{f: np.asarray(e.get(f, nan)) for f in EvalStats._fields}))
                   for s, e in meta["history"]]
        return state, history

    # --- results ----------------------------------------------------------------------------------
    def save_actor(self, name: str, state, i: int, meta: dict) -> Path:
        """Agent i's deterministic actor (from the (K, ...) population state) as policies/<name> (NumPy-loadable
        pair)."""
        from autorl_nav.policies.saved import save_policy

        env = self.cfg.env
        low, high = env.action_bounds
        actor, scale = jax.tree.map(np.asarray, learners.actor(self.cfg, jax.tree.map(lambda a: a[i], state)))
        task = {k: float(np.asarray(getattr(self.hp.env, k))[i]) for k in DEPLOY_PARAMS}
        return save_policy(self.root / "policies" / name, actor, scale, low, high,
                           env_dict(dataclasses.replace(env, ped_count_min=-1)),  # a policy's crowd is where it runs
                           meta={"agent": i, "env_params": task, **self.learner_meta(), **meta})

    def learner_meta(self) -> dict:
        """What a saved policy says of its learner: nothing for DDPG (its files read as before PPO came)."""
        return {} if self.cfg.algo == "ddpg" else {"algo": self.cfg.algo}

    def save_best(self, state, history: list) -> None:
        """After an evaluation: agent i's actor as policies/agent_<i>_best when its objective beat every earlier one
        (DDPG forgets; the best held-out policy is the one to deploy)."""
        steps, last = history[-1]
        before = np.stack([e.objective for _, e in history[:-1]]) if len(history) > 1 else None
        for i in range(self.k):
            score = float(last.objective[i])
            if before is None or score > float(before[:, i].max()):
                self.save_actor(BEST_POLICY.format(i), state, i, {"env_steps": steps, "objective": score,
                                                                   "success": float(last.success[i])})

    def finish(self, result) -> None:
        """Save each agent's final actor (NumPy-loadable), summary.json and the learning-curve figure."""
        from autorl_nav.plots import plot_learning_curves

        policies = [str(self.save_actor(f"agent_{i}", result.state, i, {"failed": bool(result.failed[i])}))
                    for i in range(self.k)]
        final, best = {}, {}
        if len(result.eval_steps):
            final = {name: np.asarray(v[-1]).tolist() for name, v in result.curves.items()}
            at = np.asarray(result.curves["objective"]).argmax(0)  # (K,) first evaluation with the best objective
            best = {"env_steps": result.eval_steps[at].tolist(),
                    **{name: np.asarray(v)[at, np.arange(self.k)].tolist() for name, v in result.curves.items()},
                    "policies": [str(self.root / "policies" / f"{BEST_POLICY.format(i)}.npz") for i in range(self.k)]}
        summary = {"agents": self.k, "env_steps_per_agent": int(np.asarray(result.state.steps)[0]),
                   "wall_s": round(result.wall_s, 1), "failed": result.failed.tolist(), "final_eval": final,
                   "best_eval": best, "policies": policies}
        replace_file(self.root / "summary.json", json.dumps(summary, indent=1).encode())
        if len(result.eval_steps):
            plot_learning_curves(self.root / "eval.csv", self.root / "learning_curves")
        if self._tb is not None:
            for w in self._tb:
                w.close()
