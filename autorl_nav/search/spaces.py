"""The two search spaces of AutoRL: phase 1 reward weights and shaping parameters, phase 2 network widths.

Every parameter states its range, the paper's Table I value and the hand-tuned default; both lie inside the
range (the hand-tuned point is trial 0 of phase 1, the default widths trial 0 of phase 2)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from optuna.distributions import BaseDistribution, FloatDistribution, IntDistribution

from autorl_nav.env.config import HAND_TUNED, PAPER, reward_terms
from autorl_nav.train.widths import PAPER_WIDTHS, NetworkWidths

PHASES = (1, 2)


class SearchSpaceError(ValueError):
    """A search range is unknown, empty, inverted or outside what the parameter can take."""


@dataclass(frozen=True)
class Param:
    """One searched value: [low, high], integer or real, with the paper's and the hand-tuned value."""

    name: str
    low: float
    high: float
    integer: bool
    paper: float
    hand: float
    floor: float | None  # smallest value the parameter can take at all (None: any real)
    doc: str

    def distribution(self) -> BaseDistribution:
        """The Optuna distribution of this range."""
        if self.integer:
            return IntDistribution(int(self.low), int(self.high))
        return FloatDistribution(float(self.low), float(self.high))

    def check(self) -> None:
        """SearchSpaceError naming the parameter if the range is empty, inverted, or misses its seeded value."""
        if not self.low < self.high:
            raise SearchSpaceError(f"search range {self.name}: low {self.low} must be below high {self.high}")
        if self.floor is not None and self.low < self.floor:
            raise SearchSpaceError(f"search range {self.name}: low {self.low} is below the smallest allowed value "
                                   f"{self.floor}")
        if self.integer and (self.low != int(self.low) or self.high != int(self.high)):
            raise SearchSpaceError(f"search range {self.name}: integer parameter needs integer bounds, "
                                   f"got {self.low}:{self.high}")
        if not self.low <= self.hand <= self.high:
            raise SearchSpaceError(f"search range {self.name}: {self.low}:{self.high} excludes the hand-tuned value "
                                   f"{self.hand}, which is the search's seeded trial 0")


# (low, high, doc) of each reward weight; the paper's terms are [step, goal_dist|dist, collision, turning, clearance,
# goal], ours add `progress` (metres of progress along the task per step; docs/rewards.md). Each range keeps the
# sign that rewards the task: a negative goal_dist, turning or clearance weight would pay for staying away from
# the goal, for spinning or for hugging walls (in the first standard search 8 of 15 rewards paid for distance).
_REWARD_RANGES = {
    "p2p": {"step": (-1.0, 0.0, "per step (time penalty when negative)"),
            "goal_dist": (0.0, 1.0, "times minus the goal distance [1/m]"),
            "collision": (-20.0, 0.0, "per step in contact"),
            "turning": (0.0, 1.0, "times minus |omega| [s/rad]"),
            "clearance": (0.0, 1.0, "times the closest obstacle distance [1/m]"),
            "goal": (0.0, 30.0, "once, on reaching the goal"),
            "progress": (0.0, 10.0, "per metre of progress toward the goal [1/m]")},
    "pf": {"step": (-1.0, 0.0, "per step (time penalty when negative)"),
           "dist": (-2.0, 0.0, "times the distance to the next waypoint [1/m]"),
           "collision": (-50.0, 0.0, "per step in contact"),
           "clearance": (-10.0, 0.0, "per step closer than d_clearance"),
           "progress": (0.0, 10.0, "per metre of progress along the path [1/m]"),
           "goal": (0.0, 30.0, "once, at the path's last waypoint")},
}
# name -> (low, high, integer, floor, doc) of each shaping parameter the paper tuned
_SHAPING_RANGES = {
    "p2p": {"goal_radius": (0.1, 1.5, False, 0.01, "d_P2P: training goal radius [m]"),
            "history": (1, 6, True, 1, "theta_n: observation frames stacked")},
    "pf": {"clearance_dist": (0.1, 1.0, False, 0.0, "d_clearance [m]"),
           "wp_radius": (0.2, 1.0, False, 0.01, "d_wr: waypoint reach radius [m]"),
           "wp_spacing": (0.5, 3.0, False, 0.1, "d_ws: waypoint spacing [m]"),
           "n_partial": (1, 5, True, 1, "N_partial: upcoming waypoints observed"),
           "history": (1, 6, True, 1, "theta_n: observation frames stacked")},
}
WIDTH_RANGE = {"p2p": (4, 256), "pf": (1, 640)}  # (n_min, n_max) of every layer width; covers Table I


def _value(preset: dict, name: str, default: float) -> float:
    """A preset's value of a shaping parameter (the env defaults where the preset does not set it)."""
    return float(preset.get(name, default))


def reward_space(task: str) -> list[Param]:
    """Phase 1: reward weights ('reward.<term>') then the shaping parameters."""
    terms = reward_terms(task)
    space = []
    for i, term in enumerate(terms):
        lo, hi, doc = _REWARD_RANGES[task][term]
        space.append(Param(f"reward.{term}", lo, hi, False, PAPER[task]["reward"][i], HAND_TUNED[task]["reward"][i],
                           None, f"weight of r_{term}, {doc}"))
    defaults = {"goal_radius": 0.25, "clearance_dist": 0.3, "wp_radius": 0.5, "wp_spacing": 1.0, "n_partial": 2,
                "history": 3}
    for name, (lo, hi, integer, floor, doc) in _SHAPING_RANGES[task].items():
        space.append(Param(name, lo, hi, integer, _value(PAPER[task], name, defaults[name]),
                           _value(HAND_TUNED[task], name, defaults[name]), floor, doc))
    return space


def width_space(task: str, widths: NetworkWidths | None = None) -> list[Param]:
    """Phase 2: one width per layer of the phase-1 networks `widths` (None: the task's paper widths, 3 actor,
    2 critic embedding and 2 critic joint layers), named as NetworkWidths.params names them ('actor_widths.0', ...);
    those networks are trial 0 (a trial's parameters become its networks by NetworkWidths.from_params)."""
    lo, hi = WIDTH_RANGE[task]
    paper = PAPER_WIDTHS[task].params()
    return [Param(name, lo, hi, True, paper.get(name, w), w, 1, f"{name.replace('.', ' layer ')} width [units]")
            for name, w in (widths or PAPER_WIDTHS[task]).params().items()]


def search_spaces(task: str, ranges: dict[str, tuple[float, float]] | None = None,
                  widths: NetworkWidths | None = None) -> dict[int, list[Param]]:
    """{phase: space} with user range overrides {name: (low, high)} and phase-1 networks `widths` (None: the task's);
    SearchSpaceError on an unknown or bad range."""
    spaces = {1: reward_space(task), 2: width_space(task, widths)}
    ranges = dict(ranges or {})
    known = [p.name for space in spaces.values() for p in space]
    unknown = sorted(set(ranges) - set(known))
    if unknown:
        raise SearchSpaceError(f"unknown search parameter(s) {unknown} for task {task!r}; known: {', '.join(known)}")
    for phase, space in spaces.items():
        spaces[phase] = [dataclasses.replace(p, low=ranges[p.name][0], high=ranges[p.name][1]) if p.name in ranges
                         else p for p in space]
        for p in spaces[phase]:
            p.check()
    return spaces


def parse_range(text: str) -> tuple[str, tuple[float, float]]:
    """'NAME=LOW:HIGH' -> (name, (low, high)); SearchSpaceError naming the text if it does not parse."""
    try:
        name, bounds = text.split("=", 1)
        low, high = (float(v) for v in bounds.split(":"))
    except ValueError:
        raise SearchSpaceError(f"search range {text!r}: expected NAME=LOW:HIGH, e.g. reward.goal=0:30") from None
    return name.strip(), (low, high)


def distributions(space: list[Param]) -> dict[str, BaseDistribution]:
    """{name: Optuna distribution} of a space."""
    return {p.name: p.distribution() for p in space}


def seeded_point(space: list[Param]) -> dict[str, float]:
    """The hand-tuned point of a space (trial 0)."""
    return {p.name: int(p.hand) if p.integer else p.hand for p in space}


def space_doc(space: list[Param]) -> list[dict]:
    """The space as JSON data (stored with the study; a resumed search must match it)."""
    return [dataclasses.asdict(p) for p in space]
