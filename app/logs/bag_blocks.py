"""A bag's messages a block at a time (:mod:`app.logs.bagfile`): the channels, blocks and damage
every container reader gives, and the reader of the ROS 2 sqlite3 storage (a database, not a
stream of records like MCAP and ROS 1)."""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.logs.recording import LogFormatError

SQL_BATCH = 50_000  # rows of a sqlite3 bag fetched at a time


@dataclass(frozen=True)
class Channel:
    """A topic as the bag declares it: name, message type (``pkg/msg/Type``) and whether its
    messages are ROS 1 serialised (else CDR)."""

    topic: str
    msgtype: str
    ros1: bool


@dataclass
class Block:
    """Messages of one part of a bag, in file order: channel (n,) (keys of BagFile.channels),
    receive time t_ns (n,) [ns], and each message's bytes, ``buf[start:start + size]``."""

    channel: np.ndarray
    t_ns: np.ndarray
    buf: np.ndarray
    start: np.ndarray
    size: np.ndarray


@dataclass
class Damage:
    """Where a storage file stops being readable: the file, why, and at which byte."""

    file: Path
    why: str
    at_byte: int
    size: int


def sqlite_blocks(bag, path: Path, wanted) -> Iterator[tuple[Block, int]]:
    """A ROS 2 sqlite3 storage file: its topics table, then its messages table in batches, as
    app.logs.bagfile.BagFile ``bag`` reads it (its channels, keys and damage)."""
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc})") from None
    if head != b"SQLite format 3\x00":
        why = "it is empty" if not head else "its first bytes are not sqlite's"
        raise LogFormatError(f"{path}: not a sqlite3 file ({why})")
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    size = path.stat().st_size
    try:
        try:
            topics = con.execute("SELECT id, name, type, serialization_format FROM topics").fetchall()
            total = con.execute("SELECT COUNT(*) FROM messages").fetchone()[0] or 1
        except sqlite3.DatabaseError as exc:
            raise LogFormatError(f"{path}: not a ROS 2 sqlite3 bag ({exc})") from None
        for tid, topic, msgtype, fmt in topics:
            bag.channel(path, tid, Channel(topic, msgtype, fmt == "ros1"), wanted)
        ids = [tid for tid, *_ in topics if bag.keys(path, np.array([tid]))[0] >= 0]
        if not ids:
            return
        cursor = con.execute(f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
                             f"({','.join('?' * len(ids))}) ORDER BY id", ids)
        done = 0
        while True:
            try:
                rows = cursor.fetchmany(SQL_BATCH)
            except sqlite3.DatabaseError as exc:  # a damaged file: what came before stands
                bag.damage.append(Damage(path, f"sqlite: {exc}", int(size * done / total), size))
                return
            if not rows:
                return
            done += len(rows)
            tid, t_ns, data = zip(*rows)
            sizes = np.fromiter(map(len, data), np.int64, len(data))
            t = np.asarray(t_ns, dtype=np.int64)
            bag.seen(t)
            yield Block(bag.keys(path, np.asarray(tid, dtype=np.int64)), t, np.frombuffer(b"".join(data), np.uint8),
                        np.cumsum(sizes) - sizes, sizes), int(size * done / total)
    finally:
        con.close()
