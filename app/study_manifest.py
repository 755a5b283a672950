"""A study's manifest (TOML; see app.study): its operators, arms or pair, α values and settings, and the
jobs that are their product."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from app.settings import Settings
from app.team import OBJECTIVES

UNITS = ("left", "right", "pair")
FRAME_KEYS = ("frame", "rotate", "transform", "tool_point")
TEAM = "team"  # the operator name of a team job: one base per arm for every operator (app.team)


@dataclass(frozen=True)
class Operator:
    name: str
    train: tuple[Path, ...]
    test: tuple[Path, ...] = ()
    frame: dict = field(default_factory=dict)  # Settings frame fields (frame, rotate, transform, tool_point)


@dataclass(frozen=True)
class Manifest:
    name: str
    operators: tuple[Operator, ...]
    units: tuple[str, ...]
    alphas: tuple[float, ...]
    settings: Settings  # the overrides applied to the defaults (α per job)
    team: str | None = None  # the team objective ("worst", "mean"): a team job per arm and α; None: none

    @classmethod
    def load(cls, path) -> Manifest:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"{path}: cannot read the manifest ({exc})") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
        return cls.from_dict(data, path.parent, str(path))

    @classmethod
    def from_dict(cls, data: dict, root: Path, where: str = "manifest") -> Manifest:
        unknown = sorted(set(data) - {"name", "arms", "alphas", "settings", "operators", "team"})
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(unknown)}")
        try:
            settings = Settings.from_dict(dict(data.get("settings", {})))
        except ValueError as exc:
            raise ValueError(f"{where}: [settings]: {exc}") from None
        units = tuple(data.get("arms", ["left", "right"]))
        if not units or any(u not in UNITS for u in units):
            raise ValueError(f"{where}: arms must be some of {', '.join(UNITS)}, got {list(units)}")
        alphas = tuple(float(a) for a in data.get("alphas", [settings.alpha]))
        if not alphas or any(not 0.0 <= a <= 1.0 for a in alphas):
            raise ValueError(f"{where}: alphas must be numbers in [0, 1], got {list(alphas)}")
        ops = []
        for k, op in enumerate(data.get("operators", [])):
            name = str(op.get("name", f"operator {k + 1}"))
            bad = sorted(set(op) - {"name", "train", "test", *FRAME_KEYS})
            if bad:
                raise ValueError(f"{where}: operator {name!r}: unknown key(s) {', '.join(bad)}")
            paths = lambda v: tuple((root / p).resolve() for p in ([v] if isinstance(v, str) else v))
            if "train" not in op:
                raise ValueError(f"{where}: operator {name!r} has no train recordings")
            frame = {k: op[k] for k in FRAME_KEYS if k in op}
            try:
                settings.replace(**frame)  # the frame options are valid settings
            except ValueError as exc:
                raise ValueError(f"{where}: operator {name!r}: {exc}") from None
            ops.append(Operator(name, paths(op["train"]), paths(op.get("test", [])), frame))
        if not ops:
            raise ValueError(f"{where}: no [[operators]]")
        if len({o.name for o in ops}) != len(ops):
            raise ValueError(f"{where}: operator names must be unique")
        team = data.get("team", False)
        if team is True:
            team = "worst"
        if team is not False and team not in OBJECTIVES:
            raise ValueError(f"{where}: team must be true, false or one of {', '.join(OBJECTIVES)}, got {team!r}")
        if team and any(o.name == TEAM for o in ops):
            raise ValueError(f"{where}: with team set, no operator may be named {TEAM!r} (the team's jobs are)")
        return cls(str(data.get("name", "study")), tuple(ops), units, alphas, settings, team or None)

    def to_dict(self) -> dict:
        defaults = Settings().to_dict()
        return {"name": self.name, "arms": list(self.units), "alphas": list(self.alphas),
                **({"team": self.team} if self.team else {}),
                "settings": {k: v for k, v in self.settings.to_dict().items() if v != defaults[k]},
                "operators": [{"name": o.name, "train": [str(p) for p in o.train], "test": [str(p) for p in o.test],
                               **o.frame} for o in self.operators]}


@dataclass
class Job:
    """One (operator, unit, α): its key, and what a worker needs (arrays, no paths)."""

    operator: str
    unit: str  # left, right, pair
    alpha: float
    key: str
    payload: dict | None  # settings dict, patterns, trajectories; None when the inputs failed to load
    error: str | None = None


def baseplace_version() -> str:
    try:
        return version("baseplace")
    except PackageNotFoundError:
        return "dev"
