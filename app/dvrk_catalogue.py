"""The dVRK's PSM arms and instruments as baseplace knows them (robots/dvrk_psm.json, package data): each
arm's joint limits and insertion offset, each instrument's generation, wrist, lengths and limits."""

from __future__ import annotations

import functools
import json
import re
from dataclasses import dataclass

from app.resources import ROBOTS

CATALOGUE_PATH = ROBOTS / "dvrk_psm.json"


class ModelError(ValueError):
    """An arm or instrument baseplace cannot model, or a file it cannot read, with why."""


def family(generation: str) -> str:
    """An instrument generation in words, what a user knows the shaft by: "Classic" or "S/Si"."""
    return "Classic" if generation == "Classic" else "S/Si"


@dataclass(frozen=True)
class Instrument:
    """A catalogue entry: model number, names (tool_type's), description, generation
    ("Classic" or "S"), wrist ("standard", "snake-like", "stapler"), roll D and wrist A [m],
    the roll, wrist-pitch, wrist-yaw and jaw limits (lo, hi) [rad] (standard wrists only)."""

    model: str
    names: tuple[str, ...]
    description: str
    generation: str
    wrist: str
    roll_d: float
    jaw: tuple[float, float]
    wrist_a: float = 0.0
    roll: tuple[float, float] = (0.0, 0.0)
    pitch: tuple[float, float] = (0.0, 0.0)
    yaw: tuple[float, float] = (0.0, 0.0)

    @property
    def label(self) -> str:
        return f"{self.names[0]} {self.model}"

    @property
    def family(self) -> str:
        return family(self.generation)

    def refusal(self) -> str | None:
        """Why this instrument cannot be modelled, or None."""
        if self.wrist == "snake-like":
            return (f"{self.label} is a 5 mm snake-like instrument (five wrist joints, q4 = q7 and q5 = q6): "
                    "baseplace's closed-form inverse kinematics covers the standard three-joint wrist only")
        if self.wrist == "stapler":
            return (f"{self.label} (the stapler) has a roll theta of 0.7854, no wrist length and its own "
                    "tooltip_offset: baseplace's closed-form inverse kinematics covers the standard wrist only")
        return None


@dataclass(frozen=True)
class Arm:
    """A catalogue arm: key ("classic", "si"), name, the insertion offset [m], the yaw, pitch
    [rad] and insertion [m] limits, the instrument generations it takes."""

    key: str
    name: str
    description: str
    insertion_offset: float
    yaw: tuple[float, float]
    pitch: tuple[float, float]
    insertion: tuple[float, float]
    fits: tuple[str, ...]


@functools.lru_cache(maxsize=1)
def catalogue() -> tuple[dict, tuple[Instrument, ...]]:
    """(arms: key → :class:`Arm`, instruments) from robots/dvrk_psm.json."""
    data = json.loads(CATALOGUE_PATH.read_text(encoding="utf-8"))
    arms = {k: Arm(k, v["name"], v["description"], v["insertion_offset"], tuple(v["yaw"]), tuple(v["pitch"]),
                   tuple(v["insertion"]), tuple(v["fits"])) for k, v in data["arms"].items()}
    tools = tuple(Instrument(**{k: tuple(v) if isinstance(v, list) else v for k, v in e.items()})
                  for e in data["instruments"])
    return arms, tools


def arm_types() -> tuple[str, ...]:
    return tuple(catalogue()[0])


def find_instrument(key: str, arm_type: str | None = None) -> Instrument:
    """The catalogue's instrument named by a model number ("420006") or a name
    ("LARGE_NEEDLE_DRIVER", any case), the generation an arm_type takes where a name is both."""
    text = str(key).strip()
    arms, tools = catalogue()
    number = re.search(r"\d{6}", text)
    if number:
        hits = [t for t in tools if t.model == number[0]]
    else:
        name = text.upper().replace(" ", "_").replace("-", "_")
        hits = [t for t in tools if name in (n.replace("-", "_") for n in t.names)]
        if arm_type is not None and len(hits) > 1:
            hits = [t for t in hits if t.generation in arms[arm_type].fits] or hits
    if not hits:
        raise ModelError(f"instrument {text!r}: not in the dVRK's list (give a model number such as 400006 or "
                         f"420006, or a name such as LARGE_NEEDLE_DRIVER; `baseplace instruments` lists them)")
    if len(hits) > 1:
        raise ModelError(f"instrument {text!r} is " + " or ".join(f"{t.model} ({t.family})" for t in hits)
                         + ": give the model number")
    return hits[0]
