"""The recordings the dashboard shows, placed in the world frame for a frame choice: given at
start, uploaded or opened from the data folder."""

from __future__ import annotations

import hashlib
import tempfile
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path, PureWindowsPath

import numpy as np

from app import frames, logs, move, pipeline
from app.dashboard.cache import Cache
from app.resources import SAMPLE_LOGS
from app.settings import Settings

AS_LOADED = "as loaded"  # the frame the recording was opened with (file mark, or the CLI's options)
MAX_UPLOAD_BYTES = 20 * 2**20
MAX_UPLOADS = 8  # uploads kept in memory; the oldest is dropped (with a notification)


@dataclass(frozen=True)
class Entry:
    train: logs.Recording  # in the log's own frame (logs.read)
    test: logs.Recording | None
    place: dict  # how AS_LOADED places it: logs.place keyword arguments


@dataclass(frozen=True)
class Placed:
    """A recording in the world frame for one frame choice."""

    train: logs.Recording
    test: logs.Recording | None
    digest: str  # of the placed poses themselves: caches are keyed by content, never by name
    approach: dict  # arm → (mean tip (3,), mean approach axis (3,))

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self.train.warnings) + (tuple(self.test.warnings) if self.test is not None else ())

    def provenance(self, name: str) -> dict:
        """What report.result_dict records of where the data came from."""
        out = pipeline.provenance([self.train], [self.test] if self.test is not None else [])
        out["sources"] = {"recording": name, **out["sources"]}
        return out


def frame_options(frame: str, as_loaded: dict) -> dict:
    """logs.place keyword arguments for a frame choice of the dashboard."""
    if frame == AS_LOADED:
        return dict(as_loaded)
    if frame.startswith("rotate:"):
        return {"rotate": frame[len("rotate:"):]}
    if frame not in frames.FRAMES:
        raise ValueError(f"unknown recording frame {frame!r}")
    return {"frame": frame}


class UploadTooLarge(logs.LogFormatError):
    """An upload over MAX_UPLOAD_BYTES: nothing of it is read."""


def setups(rec: logs.Recording, place: dict) -> list[tuple[logs.Recording, dict]]:
    """(segment, its AS_LOADED place options) per set-up of a recording in its log frame: each
    placed with the whole recording's transform, so their set-ups are in one world frame."""
    whole = logs.place(rec, **place)
    parts = logs.split(rec)
    if len(parts) == 1:
        return [(rec, place)]
    return [(part, {"transform": whole.transform}) for part in parts]


def place(entry: Entry, frame: str) -> Placed:
    train = logs.place(entry.train, **frame_options(frame, entry.place))
    test = logs.place(entry.test, frame_of=train) if entry.test is not None else None
    approach = {arm: (t.positions.mean(axis=0), a.mean)
                for (arm, t), a in zip(train.arms.items(), frames.approach(train.arms).values())}
    return Placed(train, test, digest(train, test), approach)


def digest(*recordings) -> str:
    h = hashlib.sha256()
    for rec in recordings:
        if rec is None:
            h.update(b"-")
            continue
        for arm in sorted(rec.arms):
            h.update(f"{arm}:{rec.arms[arm].digest()}".encode())
    return h.hexdigest()


def display_name(filename: str) -> str:
    """The file's base name only, printable, at most 80 characters: never a path from the browser."""
    base = PureWindowsPath(str(filename)).name  # splits on both / and \\
    base = "".join(ch for ch in base if ch.isprintable()).strip()
    return base[:80] if base not in ("", ".", "..") else "upload"


class Recordings:
    """The recordings available to the dashboard, each placed in the world frame for a frame
    choice (cached, by content): those given at start (or the sample operators), uploads and
    files opened from the data folder."""

    def __init__(self, train_paths=(), test_paths=(), sample_dir: Path = SAMPLE_LOGS, read_options=None,
                 frame_options=None, names=None, split: bool = False):
        """read_options: logs.read keyword arguments; frame_options: logs.place keyword
        arguments for the given recordings' AS_LOADED frame (default: each file's own), one
        dict for all or a list with one per recording; names: the recordings' names (default:
        their file or folder names); split: each set-up of a recording (app.logs.split) becomes
        a recording of its own, ``<name> [set-up k]``, all in the whole recording's frame."""
        self._lock = threading.Lock()
        self._entries: OrderedDict[str, Entry] = OrderedDict()
        self._uploads: list[str] = []  # upload names, oldest first
        self._used_names: set[str] = set()
        self._placed = Cache("placed", 32)
        read = self._read = dict(read_options or {})
        places = frame_options if isinstance(frame_options, list) else [frame_options] * len(train_paths)
        if train_paths:
            for i, path in enumerate(train_paths):
                rec = logs.read(path, **read)
                # Each test recording goes into its own training recording's frame (see place).
                test = logs.read(test_paths[i], **read) if i < len(test_paths) and test_paths[i] else None
                place = {k: v for k, v in (places[i] or {}).items() if v is not None}
                name = names[i] if names else Path(rec.source).name or f"recording {i + 1}"
                parts = setups(rec, place) if split else [(rec, place)]
                for k, (part, where) in enumerate(parts):
                    self._add(self._unique(name if len(parts) == 1 else f"{name} [set-up {k + 1}]"), part,
                              test, where)
        else:
            for d in sorted(p for p in Path(sample_dir).iterdir() if (p / "train").is_dir()):
                test = logs.read(d / "test") if (d / "test").is_dir() else None
                self._add(d.name, logs.read(d / "train"), test, {})
        if not self._entries:
            raise ValueError("no recordings to show")
        for name in self._entries:  # bad frame options fail at start, not in the first view
            self.placed(name)

    def _add(self, name: str, train, test, place: dict) -> None:
        self._entries[name] = Entry(train, test, place)
        self._used_names.add(name)

    def _unique(self, name: str) -> str:
        """``name``, or ``name (k)``: never a name used before, even by a dropped upload."""
        if name not in self._used_names:
            return name
        k = 2
        while f"{name} ({k})" in self._used_names:
            k += 1
        return f"{name} ({k})"

    def add_upload(self, filename: str, content: bytes) -> tuple[str, list[str]]:
        """Read an uploaded recording. Returns (its display name, names of recordings dropped to
        stay within MAX_UPLOADS). Raises LogFormatError on bad or oversized files.

        Every upload gets a name of its own (``upload: probe.csv (2)`` for a second
        ``probe.csv``), so a new file is never mistaken for an older one.
        """
        safe = display_name(filename)
        if len(content) > MAX_UPLOAD_BYTES:
            raise UploadTooLarge(f"{safe}: {len(content) / 2**20:.1f} MB is over the {MAX_UPLOAD_BYTES // 2**20} MB "
                                 "upload limit")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / safe
            path.write_bytes(content)
            try:
                rec = self._checked_read(path)
            except logs.LogFormatError as exc:  # name the file as the user knows it
                raise logs.LogFormatError(str(exc).replace(str(path), safe)) from None
        rec.source = safe
        return self._add_new(f"upload: {safe}", rec)

    def add_from_disk(self, path: Path, name: str, progress=None) -> tuple[str, list[str]]:
        """Read a recording from the server's disk (``serve --data``: the path already checked to
        lie in the data folder). progress: a callable given the fraction read (a ROS bag).
        Returns (its display name, names of recordings dropped), as add_upload."""
        return self._add_new(f"disk: {name}", self._checked_read(path, progress))

    def _checked_read(self, path: Path, progress=None) -> logs.Recording:
        """logs.read with the session's options, and placed once: a frame problem shows now, not
        in the first view."""
        # The lab's options (arm map, tool point, …) apply; a format or units given for the
        # files named at start describe those files only.
        options = {k: v for k, v in self._read.items() if k not in ("format", "units")}
        rec = logs.read(path, **options, **({"progress": progress} if progress is not None else {}))
        place(Entry(rec, None, {}), AS_LOADED)
        return rec

    def _add_new(self, name: str, rec: logs.Recording) -> tuple[str, list[str]]:
        """Add a recording the user brought (an upload, a file opened from disk) under a name of
        its own; beyond MAX_UPLOADS of them, the oldest is dropped."""
        with self._lock:
            name = self._unique(name)
            self._add(name, rec, None, {})
            self._uploads.append(name)
            dropped = self._uploads[:-MAX_UPLOADS] if len(self._uploads) > MAX_UPLOADS else []
            for old in dropped:
                self._uploads.remove(old)
                del self._entries[old]
        return name, dropped

    def names(self) -> list[str]:
        with self._lock:
            return list(self._entries)

    def _entry(self, name: str) -> Entry:
        with self._lock:
            if name not in self._entries:
                raise ValueError(f"unknown recording {name!r} (uploads beyond the last {MAX_UPLOADS} are dropped)")
            return self._entries[name]

    def placed(self, name: str, frame: str = AS_LOADED) -> Placed:
        """The recording in the world frame for a frame choice (cached)."""
        e = self._entry(name)
        return self._cached(self._placed, (name, frame), lambda: place(e, frame))

    def recording(self, name: str, frame: str = AS_LOADED) -> tuple[logs.Recording, logs.Recording | None]:
        p = self.placed(name, frame)
        return p.train, p.test

    def frame_settings(self, name: str, frame: str) -> dict:
        """Settings fields (frame, rotate, transform) that reproduce a frame choice with the CLI."""
        opts = frame_options(frame, self._entry(name).place)
        T = opts.get("transform")
        return {"frame": opts.get("frame"), "rotate": opts.get("rotate"),
                "transform": None if T is None else np.asarray(T).tolist()}

    def mount(self, name: str, frame: str = AS_LOADED) -> tuple:
        """The arms' tilted mounts of a recording, as View.base_tilt holds them: its recorded
        set-up's tilts above app.move.TILT_WARNING_DEG; () for an upright or unrecorded set-up."""
        train = self.placed(name, frame).train
        tilts = move.recorded_tilts(train.placements) if train.rcm else {}
        return tuple(sorted((arm, tuple(tuple(row) for row in R)) for arm, R in tilts.items()))

    def recorded_models(self, name: str) -> tuple:
        """The arms and instruments of a recording, as View.arm_models holds them: what it says it
        had (a ROS bag: app.logs.instruments.choose), else what the command line gave (``serve
        --arm-type``, ``--instrument``, ``--dvrk-config``); () where that is the default."""
        models = {**self._read.get("arm_models", {}), **self._entry(name).train.models}
        return tuple(sorted((arm, m) for arm, m in models.items() if not m.is_default))

    def recorded_setup(self, name: str, frame: str = AS_LOADED) -> tuple[dict, float] | None:
        """The recording's own set-up as the base controls hold it: (arm → (X [m], Y [m], Θ [°],
        turned into the arm's range), the mean recorded height [m]); None when it has none."""
        train = self.placed(name, frame).train
        if not train.rcm:
            return None
        ranges = Settings().ranges
        p = train.placements
        bases = {arm: (r["x"], r["y"], ranges[arm].turned_in(r["theta_deg"])) for arm, r in p.items()}
        return bases, float(np.mean([r["height_m"] for r in p.values()]))

    def available_arms(self, name: str) -> tuple[str, ...]:
        return tuple(a for a in logs.ARMS if a in self._entry(name).train.arms)

    def _cached(self, cache: Cache, key, compute):
        """cache[key], computed once (outside the lock: other views go on meanwhile)."""
        with self._lock:
            if key in cache.entries:
                cache.entries.move_to_end(key)
                return cache.entries[key][0]
        value = compute()
        with self._lock:
            cache.put(key, value)
        return value
