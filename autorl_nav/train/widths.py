"""The DDPG networks' layer widths as one checked value, from the command line's --widths to init_agent."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from numbers import Integral

# field -> (allowed layer counts, what they mean); the field names are TrainConfig's (config.json's) and the prefix
# of the search's phase-2 parameters ('actor_widths.0', ...)
LAYERS = {"actor_widths": ((3,), "3 layers"),
          "critic_embed": ((0, 2), "0 or 2 layers"),
          "critic_joint": (None, "1 or more layers")}


@dataclass(frozen=True)
class NetworkWidths:
    """Units per hidden layer of the actor, the critic's observation embedding and its layers after the action
    joins (an empty critic_embed joins the action at the input)."""

    actor_widths: tuple[int, ...]
    critic_embed: tuple[int, ...]
    critic_joint: tuple[int, ...]

    def __post_init__(self) -> None:
        """ValueError naming the field unless it has the layer count the networks need, each a positive integer."""
        for name, (counts, layers) in LAYERS.items():
            value = getattr(self, name)
            n = len(value) if isinstance(value, tuple) else -1
            fits = n in counts if counts else n >= 1
            if not (fits and all(isinstance(w, Integral) and not isinstance(w, bool) and w >= 1 for w in value)):
                raise ValueError(f"TrainConfig.{name} out of range: {value!r} (a tuple of {layers}, each a "
                                 f"positive integer number of units)")

    @classmethod
    def parse(cls, text: str) -> NetworkWidths:
        """'A0,A1,A2/E0,E1/J0,J1' (the command line's --widths; E may be empty) -> widths; ValueError naming
        --widths if it does not read so or a network cannot be built from it."""
        try:  # a part that is not an integer, or other than 3 parts, is a ValueError
            actor, embed, joint = (tuple(int(w) for w in part.split(",") if w.strip()) for part in text.split("/"))
        except ValueError:
            raise ValueError(f"--widths must read 'A0,A1,A2/E0,E1/J0,J1' (integers), got {text!r}") from None
        try:
            return cls(actor, embed, joint)
        except ValueError as err:
            raise ValueError(f"--widths {text!r}: {err}") from None

    def text(self) -> str:
        """The --widths text of these widths ('A0,A1,A2/E0,E1/J0,J1')."""
        return "/".join(",".join(str(w) for w in getattr(self, name)) for name in LAYERS)

    @classmethod
    def from_params(cls, values: dict) -> NetworkWidths:
        """A phase-2 trial's parameters {'actor_widths.0': w, ...} -> widths, as many layers per field as it has
        values (the inverse of params)."""
        layers: dict = {name: [] for name in LAYERS}
        for key, w in values.items():
            name, i = key.split(".")
            layers[name].append((int(i), int(w)))
        return cls(**{name: tuple(w for _, w in sorted(ws)) for name, ws in layers.items()})

    def params(self) -> dict[str, int]:
        """{'actor_widths.0': w, ...}: one search parameter per layer (the inverse of from_params)."""
        return {f"{name}.{i}": int(w) for name in LAYERS for i, w in enumerate(getattr(self, name))}


PAPER_WIDTHS = {  # Table I
    "p2p": NetworkWidths(actor_widths=(50, 20, 10), critic_embed=(50, 20), critic_joint=(10, 10)),
    "pf": NetworkWidths(actor_widths=(323, 47, 560), critic_embed=(522, 41), critic_joint=(62, 1)),
}


def parse_widths(text: str | None) -> NetworkWidths | None:
    """NetworkWidths.parse of a --widths text; None (the task's PAPER_WIDTHS) for None or ''."""
    return NetworkWidths.parse(text) if text else None


def one_unit_warning(widths: NetworkWidths) -> str | None:
    """A warning when the critic's last joint layer is a single ReLU unit (the paper's PF [62, 1]); else None."""
    joint = widths.critic_joint
    if len(joint) < 2 or joint[-1] != 1:
        return None
    fix = dataclasses.replace(widths, critic_joint=joint[:-1]).text()
    return (f"the critic's joint layers {list(joint)} end in one ReLU unit; it dies early in training and "
            f"the actor then learns nothing (bench/experiments/README.md, pf_critic_unit.py). --widths {fix} drops it")
