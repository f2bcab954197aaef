"""The AutoRL search: spaces and their seeded trial, outputs, reproducibility, bad input, storages and executors
(kill-and-resume and failing trials: tests/test_search_resume.py). Every search here is the tiny one of
tests/search_job.py in an empty room, and every search that trains
runs in a fresh `python -m tests.search_job` process: this process never trains or compiles one (in the full suite,
a long-lived process that had compiled many JAX programs, with PyTorch loaded, crashed inside XLA)."""

import concurrent.futures as cf
import dataclasses
import importlib.util
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import jax
import numpy as np
import optuna
import pytest

from autorl_nav.env.config import HAND_TUNED, PAPER, reward_terms
from autorl_nav.search.autorl import JUDGING, Search
from autorl_nav.search.executors import LocalExecutor
from autorl_nav.search.judging import name_winner
from autorl_nav.search.presets import get_preset, trial_setup
from autorl_nav.search.spaces import SearchSpaceError, distributions, search_spaces, seeded_point
from autorl_nav.search.storage import StorageError, open_study
from autorl_nav.search.trials import trial_keys
from autorl_nav.train.config import make_hparams
from autorl_nav.train.widths import PAPER_WIDTHS, NetworkWidths
from tests import search_job
from tests.search_runs import ROOT, cli, search, trials

POSTGRES = os.environ.get("AUTORL_NAV_TEST_POSTGRES")  # a PostgreSQL URL; .ci/run starts a server and sets it
NEED = os.environ.get("AUTORL_NAV_REQUIRE_SERVICES") == "1"  # CI: a missing service fails instead of skipping


# --- spaces ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_every_range_holds_the_paper_and_the_hand_tuned_values(task):
    spaces = search_spaces(task)
    assert [p.name for p in spaces[1]][: len(reward_terms(task))] == [f"reward.{t}" for t in reward_terms(task)]
    for p in spaces[1] + spaces[2]:
        assert p.low <= p.paper <= p.high and p.low <= p.hand <= p.high, p


@pytest.mark.parametrize("task", ["p2p", "pf"])
def test_the_seeded_trials_are_the_hand_tuned_reward_and_the_default_widths(task):
    spaces = search_spaces(task)
    preset = get_preset("quick")
    cfg, hp = trial_setup(task, "train_gdc3_wing", preset, seeded_point(spaces[1]),
                          NetworkWidths.from_params(seeded_point(spaces[2])))
    assert np.allclose(np.asarray(hp.env.reward), HAND_TUNED[task]["reward"])
    assert np.allclose(np.asarray(hp.actor_lr), np.asarray(make_hparams(task).actor_lr))
    assert cfg.env.history == HAND_TUNED[task]["history"]
    for field, widths in dataclasses.asdict(PAPER_WIDTHS[task]).items():
        assert getattr(cfg, field) == widths
    assert cfg.total_steps == preset.steps and cfg.eval_episodes == preset.eval_episodes
    assert len(PAPER[task]["reward"]) == len(reward_terms(task))


def test_given_networks_train_phase_1_and_set_phase_2s_layers_and_trial_0(tmp_path):
    """--widths with PF's critic joined by one layer ([62]): phase 1 trains that network, phase 2 searches one
    width per layer of it (no critic_joint.1) and its trial 0 is that network; the study's identity tells it apart."""
    widths = dataclasses.replace(PAPER_WIDTHS["pf"], critic_joint=(62,))
    given = Search(search_job.settings(str(tmp_path / "a"), "room.yaml", task="pf", ranges={}, widths=widths),
                   progress=False)
    default = Search(search_job.settings(str(tmp_path / "b"), "room.yaml", task="pf", ranges={}), progress=False)
    names = [p.name for p in given.spaces[2]]
    assert "critic_joint.0" in names and "critic_joint.1" not in names
    assert "critic_joint.1" in [p.name for p in default.spaces[2]]
    phase1 = given.setup(1, seeded_point(given.spaces[1]), None)[0]
    phase2 = given.setup(2, seeded_point(given.spaces[2]), seeded_point(given.spaces[1]))[0]
    for field, w in dataclasses.asdict(widths).items():
        assert getattr(phase1, field) == getattr(phase2, field) == w, field
    assert default.setup(1, seeded_point(default.spaces[1]), None)[0].critic_joint == (62, 1)
    assert given.identity(1, None) != default.identity(1, None)


def test_a_study_stored_with_the_judging_fields_resumes_and_another_preset_does_not(tmp_path):
    """Studies stored before the judging settings left the identity carry them in 'preset': a resume ignores them
    there, and still refuses a study whose trials were trained differently."""
    search = Search(search_job.settings(str(tmp_path), "room.yaml"), progress=False)
    identity = search.identity(1, None)
    storage = optuna.storages.InMemoryStorage()
    old = {**identity, "preset": {**identity["preset"], "reeval_top": 9, "reeval_seeds": 1}}
    optuna.create_study(study_name="s", storage=storage).set_user_attr("identity", old)
    assert open_study(storage, "s", identity, True, ignored={"preset": JUDGING}).study_name == "s"
    with pytest.raises(StorageError, match="another search"):
        open_study(storage, "s", identity, True)
    other = {**identity, "preset": {**identity["preset"], "steps": 1}}
    with pytest.raises(StorageError, match=r"differs in \['preset'\]"):
        open_study(storage, "s", other, True, ignored={"preset": JUDGING})


def test_phase_1_cma_es_starts_near_its_best_trial_and_phase_2_wider(tmp_path):
    """After the random first generation, CMA-ES asks rewards within a few SIGMA0[1] (0.05) of each range around the
    best trial: with Optuna's default step (1/6 of each range) a quarter of a range away is common."""
    search = Search(search_job.settings(str(tmp_path), "room.yaml", preset=get_preset("standard")), progress=False)
    spread = {}
    for phase in (1, 2):
        study = optuna.create_study(direction="maximize")
        study.enqueue_trial(seeded_point(search.spaces[phase]))
        for t in search.ask_generation(study, phase, 0, 8):
            study.tell(t, 1.0 if t.number == 0 else 0.0)  # only the seeded trial learned
        best = study.trials[0].params
        asked = search.ask_generation(study, phase, 1, 8)
        spread[phase] = max(abs(t.params[p.name] - best[p.name]) / (p.high - p.low)
                            for t in asked for p in search.spaces[phase] if not p.integer or phase == 2)
    assert spread[1] < 0.25 < spread[2]


class CannedExecutor:
    """Trains and evaluates nothing: a population job gets a policy name per agent, a re-evaluation the objective
    canned for that (number, replica)."""

    def __init__(self, folder: Path, canned: dict):
        self.folder, self.canned, self.trained = folder, canned, []

    def submit(self, fn, job) -> cf.Future:
        fut = cf.Future()
        if fn.__name__ == "run_population":
            self.trained += list(zip(job.numbers, job.replicas))
            fut.set_result([{"number": n, "replica": r, "failed": False, "objective": -1.0,
                             "policy": str(self.folder / f"policy_{n}_{r}.npz")}
                            for n, r in zip(job.numbers, job.replicas)])
        else:
            n, r = map(int, Path(job.policy).stem.split("_")[1:])
            v = self.canned[(n, r)]
            fut.set_result({"number": n, "objective": v, "objective_se": 0.02, "success": v, "shaped_return": 10 * v})
        return fut


def three_told_trials(search: Search, folder: Path, canned: dict) -> optuna.Study:
    """A phase-1 study of trials 0, 1, 2 told their canned seed-0 objective, each with a policy file in folder."""
    study = optuna.create_study(direction="maximize")
    for n in range(3):
        study.enqueue_trial(seeded_point(search.spaces[1]))
        t = study.ask(fixed_distributions=distributions(search.spaces[1]))
        for suffix in (".npz", ".json"):
            (folder / f"policy_{n}_0{suffix}").write_text("a policy")
        for k, v in {"policy": str(folder / f"policy_{n}_0.npz"), "objective": canned[(n, 0)],
                     "shaped_return": 10 * canned[(n, 0)]}.items():
            t.set_user_attr(k, v)
        study.tell(t, canned[(n, 0)])
    return study


def test_a_winner_is_judged_over_fresh_training_seeds_so_a_lucky_seed_does_not_win(tmp_path):
    """Trial 1's own training run was lucky (0.9), its retrained seeds are not (0.1): judged on one seed it wins,
    on three seeds trial 2 (0.6, 0.5, 0.55) does. Every judged trial is retrained once per fresh seed, and a
    phase judged again (a resume) trains nothing more."""
    canned = {(0, 0): 0.3, (0, 1): 0.3, (0, 2): 0.3, (1, 0): 0.9, (1, 1): 0.1, (1, 2): 0.1,
              (2, 0): 0.6, (2, 1): 0.5, (2, 2): 0.55}
    winners = {}
    for seeds in (1, 3):
        folder = tmp_path / str(seeds)
        folder.mkdir()
        preset = dataclasses.replace(search_job.TINY, reeval_top=2, reeval_seeds=seeds)
        search = Search(search_job.settings(str(folder), "room.yaml", preset=preset), progress=False)
        executor = CannedExecutor(folder, canned)
        study = three_told_trials(search, folder, canned)
        winners[seeds] = name_winner(search, study, 1, None, executor)
        assert sorted(executor.trained) == [(n, r) for n in range(3) for r in range(1, seeds)]
        name_winner(search, study, 1, None, executor)
        assert len(executor.trained) == 3 * (seeds - 1)
    assert winners[1]["number"] == 1 and winners[1]["reeval"]["objective"] == pytest.approx(0.9)
    assert winners[3]["number"] == 2 and winners[3]["reeval_seeds"] == 3
    judged = winners[3]["reeval"]
    assert judged["seed_objectives"] == [0.6, 0.5, 0.55] and judged["objective"] == pytest.approx(0.55)
    assert judged["objective_se"] == pytest.approx(np.std([0.6, 0.5, 0.55], ddof=1) / np.sqrt(3))
    assert winners[3]["seeded_reeval"]["objective"] == pytest.approx(0.3)


class KilledExecutor(CannedExecutor):
    """A CannedExecutor whose process is killed (Ctrl-C) while its second population trains."""

    def submit(self, fn, job) -> cf.Future:
        if fn.__name__ == "run_population" and len(self.trained) >= len(job.numbers):
            fut = cf.Future()
            fut.set_exception(KeyboardInterrupt())
            return fut
        return super().submit(fn, job)


def test_a_judging_killed_midway_keeps_the_seeds_it_trained(tmp_path):
    """3 trials x 2 fresh seeds train as 2 populations of 3; killed during the second, the study keeps the
    first's runs, and the next judging trains only the second's."""
    canned = {(n, r): 0.1 * (n + r + 1) for n in range(3) for r in range(3)}
    preset = dataclasses.replace(search_job.TINY, reeval_top=3, reeval_seeds=3, population=3)
    search = Search(search_job.settings(str(tmp_path), "room.yaml", preset=preset), progress=False)
    study = three_told_trials(search, tmp_path, canned)
    killed = KilledExecutor(tmp_path, canned)
    with pytest.raises(KeyboardInterrupt):
        name_winner(search, study, 1, None, killed)
    first = killed.trained
    assert len(first) == 3 and set(study.user_attrs["reeval_runs"]) == {f"{n}/{r}" for n, r in first} | {
        f"{n}/0" for n in range(3)}
    executor = CannedExecutor(tmp_path, canned)
    winner = name_winner(search, study, 1, None, executor)
    assert sorted(first + executor.trained) == [(n, r) for n in range(3) for r in (1, 2)]
    assert winner["number"] == 2 and winner["reeval"]["objective"] == pytest.approx(0.4)


def test_a_retrained_seed_gets_a_fresh_key_and_seed_0_is_the_trials_own():
    own = jax.random.key_data(trial_keys(0, 1, (3, 5)))
    mixed = jax.random.key_data(trial_keys(0, 1, (3, 3, 5, 5), (0, 1, 2, 0)))
    assert (mixed[0] == own[0]).all() and (mixed[3] == own[1]).all()
    assert len({tuple(np.asarray(k)) for k in mixed}) == 4


def test_the_ranges_table_in_the_docs_matches_the_code():
    text = (ROOT / "docs" / "search.md").read_text()
    for task in ("p2p", "pf"):
        section = text.split(f"**{task.upper()}**", 1)[1].split("\n\n", 2)[1]
        rows = [[c.strip() for c in line.strip("|").split("|")] for line in section.splitlines()[2:]]
        spaces = search_spaces(task)
        expected = [[str(ph), f"`{p.name}`", f"{p.low:g} … {p.high:g}", f"{p.paper:g}", f"{p.hand:g}"]
                    for ph in (1, 2) for p in spaces[ph]]
        assert [r[:5] for r in rows] == expected


@pytest.mark.parametrize("ranges, words", [
    ({"reward.goal": (20.0, 5.0)}, "must be below"),
    ({"reward.goal": (3.0, 3.0)}, "must be below"),
    ({"reward.goal": (11.0, 30.0)}, "excludes the hand-tuned value"),
    ({"history": (1.5, 4)}, "integer"),
    ({"goal_radius": (-1.0, 1.0)}, "smallest allowed"),
    ({"reward.nonsense": (0.0, 1.0)}, "unknown search parameter"),
])
def test_bad_ranges_are_refused_naming_the_parameter(ranges, words):
    with pytest.raises(SearchSpaceError, match=words):
        search_spaces("p2p", ranges)


# --- the search -----------------------------------------------------------------------------------------------
def test_a_search_writes_its_trials_policies_and_figures(reference):
    out, summary = reference
    got = trials(out)
    assert sorted(got) == [(1, 0), (1, 1), (1, 2), (1, 3), (1, 4), (2, 0), (2, 1)]
    assert all(state == "COMPLETE" for state, *_ in got.values())
    # trial 0: the hand-tuned point
    assert got[(1, 0)][1] == pytest.approx(seeded_point(search_spaces("p2p", search_job.RANGES)[1]))
    assert got[(2, 0)][1] == seeded_point(search_spaces("p2p", search_job.RANGES)[2])
    # phase 2 trains with the phase-1 winner's reward
    reward = summary["phase1"]["params"]
    cfg = json.loads((out / "trials/phase2/gen000_pop0/config.json").read_text())
    assert np.allclose(cfg["hparams"]["env"]["reward"][0], [reward[f"reward.{t}"] for t in reward_terms("p2p")])
    for name in ("best_policy.npz", "best_policy.json", "trials.csv", "search_progress.png", "search_progress.svg",
                 "best_learning_curves.png", "summary.json", "best/phase1_policy.npz", "best/phase2_policy.npz"):
        assert (out / name).exists(), name
    assert not list((out / "trials").rglob("checkpoint.*"))  # finished populations keep no replay memory
    assert summary["phase1"]["reeval_episodes"] == search_job.TINY.reeval_episodes
    assert {"0", str(summary["phase1"]["number"])} <= set(
        optuna.load_study(study_name="autorl-phase1", storage=f"sqlite:///{out / 'study.db'}").user_attrs["reeval"])


@pytest.mark.slow
def test_a_ppo_search_trains_and_judges_ppo_trials(tmp_path):
    """--algo ppo: every trial of both phases trains PPO, with the preset's PPO budget; the winner is PPO's."""
    summary = search(tmp_path, "--ppo")
    assert summary["algo"] == "ppo"
    got = trials(tmp_path)
    assert len(got) == 7 and all(state == "COMPLETE" for state, *_ in got.values())
    for run in sorted((tmp_path / "trials").glob("phase*/gen*")):
        doc = json.loads((run / "config.json").read_text())
        assert doc["train"]["algo"] == "ppo" and doc["train"]["n_envs"] == search_job.TINY_PPO.n_envs, run
        assert (run / "train.csv").read_text().splitlines()[0].endswith("policy_loss,value_loss,entropy")
    assert json.loads((tmp_path / "best_policy.json").read_text())["meta"]["algo"] == "ppo"
    assert summary["env_steps_trained"] == 7 * search_job.TINY_PPO.steps


def test_every_preset_names_its_learner_and_the_paper_preset_only_ddpg():
    for name in ("quick", "standard"):
        ddpg, ppo = get_preset(name), get_preset(name, "ppo")
        assert (ddpg.algo, ppo.algo) == ("ddpg", "ppo")
        assert (ppo.phase1_trials, ppo.phase2_trials, ppo.generation) == (
            ddpg.phase1_trials, ddpg.phase2_trials, ddpg.generation)  # the same search, another learner's budget
        cfg, hp = trial_setup("p2p", "train_gdc3_wing", ppo, seeded_point(search_spaces("p2p")[1]))
        assert cfg.algo == "ppo" and cfg.n_envs == ppo.n_envs and hasattr(hp, "clip_eps")
        assert cfg.total_steps % cfg.steps_per_iter == 0 and ppo.eval_every % cfg.steps_per_iter == 0
    with pytest.raises(ValueError, match="trains ddpg only"):
        get_preset("paper", "ppo")


# --- bad input ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, words", [
    (["--map", "no_such_building"], "unknown map name"),
    (["--range", "reward.goal=30:10"], "must be below"),
    (["--range", "reward.goal"], "NAME=LOW:HIGH"),
    (["--storage", "redis://localhost/0"], "unknown scheme"),
    (["--storage", "sqlite:////no/such/folder/study.db"], "does not exist"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--reeval-seeds", "0"], "--reeval-seeds must be >= 1"),
    (["--widths", "50,20/50,20/10,10"], "TrainConfig.actor_widths out of range"),
    (["--widths", "50,20,x/50,20/10"], "widths must read"),
    (["--widths", "50,20,1000/50,20/10,10"], "actor_widths.2: 4:256 excludes the hand-tuned value 1000"),
    (["--preset", "paper", "--algo", "ppo"], "search preset 'paper' trains ddpg only"),
    (["--algo", "ppo", "--backend", "torch"], "runs DDPG's updates only"),
])
def test_bad_search_input_fails_before_training_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "search"
    code, err = cli("search", "--out", str(out), *args)
    assert code == 2, err[-3000:]
    assert words in err
    assert not out.exists()


def test_an_unreachable_postgres_url_is_a_clear_error(tmp_path):
    pytest.importorskip("psycopg")
    s = search_job.settings(str(tmp_path / "s"), "train_gdc3_wing", storage="postgresql://u:secret@127.0.0.1:9/db")
    with pytest.raises(StorageError, match=r"cannot be reached") as err:
        Search(s)
    assert "secret" not in str(err.value)


def test_a_study_of_another_search_is_refused(reference, tmp_path):
    out, _ = reference
    url = f"sqlite:///{out / 'study.db'}"
    with pytest.raises(StorageError, match="already exists"):  # without --resume
        Search(search_job.settings(str(tmp_path / "a"), str(out / "room.yaml"), storage=url)).run(LocalExecutor(1))
    with pytest.raises(StorageError, match="another search"):  # another seed, resumed
        Search(search_job.settings(str(tmp_path / "b"), str(out / "room.yaml"), storage=url, resume=True,
                                   seed=1)).run(LocalExecutor(1))
    code, err = cli("search", "--task", "pf", "--map", str(out / "room.yaml"), "--storage", url, "--resume",
                     "--out", str(tmp_path / "c"))
    assert code == 2 and "another search" in err, err[-3000:]
    assert not (tmp_path / "c" / "trials").exists()


# --- other storages and executors ------------------------------------------------------------------------------
@pytest.mark.slow  # about 2 min
def test_two_worker_processes_on_postgresql_resume_between_the_phases_to_the_same_trials(reference, tmp_path):
    """Same seed, same trials and objectives: a second search, its study on PostgreSQL (SQLite outside CI where no
    server is set), its jobs in two worker processes, stopped after phase 1 and resumed in a new process, repeats the
    uninterrupted in-process reference exactly (which trials share a population never depends on the executor)."""
    if not POSTGRES and NEED:
        pytest.fail("AUTORL_NAV_TEST_POSTGRES is not set but CI requires the PostgreSQL test")
    storage, study = POSTGRES or f"sqlite:///{tmp_path / 'study.db'}", f"t{uuid.uuid4().hex[:10]}"
    assert search(tmp_path, "--study", study, "--workers", "2", "--phase1-only", storage=storage) is None
    search(tmp_path, "--study", study, "--workers", "2", "--resume", storage=storage)
    assert trials(storage, study) == trials(reference[0])


@pytest.mark.slow  # about 2 min
def test_the_ray_executor_gives_the_local_executors_trials(reference, tmp_path):
    if not NEED and importlib.util.find_spec("ray") is None:  # never import Ray here: its threads crash pytest
        pytest.skip("Ray is not installed")
    out, _ = reference
    search(tmp_path, "--ray")
    assert trials(tmp_path) == trials(out)


def test_optuna_dashboard_shows_the_study(reference):
    """`optuna-dashboard sqlite:///OUT/study.db` (the README's command) serves both phases with their trials."""
    exe = Path(sys.executable).parent / "optuna-dashboard"  # installed beside this Python by the test extra
    if not exe.exists():
        if NEED:
            pytest.fail(f"{exe} not found: the test extra installs optuna-dashboard")
        pytest.skip("optuna-dashboard is not installed")
    out, _ = reference
    port = _free_port()
    server = subprocess.Popen([str(exe), f"sqlite:///{out / 'study.db'}", "--port", str(port)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline, studies = time.time() + 60, None
        while studies is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies", timeout=5) as r:
                    studies = json.load(r)["study_summaries"]
            except OSError:
                assert server.poll() is None and time.time() < deadline, server.stderr.read().decode()[-2000:]
                time.sleep(0.5)
        ids = {s["study_name"]: s["study_id"] for s in studies}
        assert set(ids) == {"autorl-phase1", "autorl-phase2"}
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies/{ids['autorl-phase1']}?after=0",
                                    timeout=10) as r:
            trials = json.load(r)["trials"]
        assert len(trials) == 5 and all(t["state"] == "Complete" for t in trials)
        assert {"objective_se", "policy"} <= {a["key"] for a in trials[0]["user_attrs"]}
    finally:
        server.terminate()
        server.wait(timeout=20)


def _free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
