"""ROS bag containers, streamed: ROS 2 MCAP and sqlite3 (a bag folder, with or without its
metadata.yaml, or one storage file) and ROS 1 ``.bag`` (indexed or not).

:func:`open_bag` gives a :class:`BagFile`; its :meth:`BagFile.blocks` yields the messages of
the wanted channels a :class:`Block` at a time (a chunk, or a batch of rows): their channel,
receive time and where their bytes lie, as arrays. Only one block is held at a time, so
memory is bounded whatever the bag's size, and nothing is built per message.

A file that ends early (a recorder killed, a full disk: no MCAP summary or end magic, a ROS 1
bag without its index, a chunk cut off) is read up to its last whole message, and
:attr:`BagFile.damage` says where it ends; so does a chunk that fails its checksum.
"""

from __future__ import annotations

import bz2
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.logs.bag_blocks import Block, Channel, Damage, sqlite_blocks
from app.logs.recording import LogFormatError

SUFFIXES = (".bag", ".mcap", ".db3")
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS1_MAGIC = b"#ROSBAG V2.0\n"
BLOCK_BYTES = 8 * 2**20  # read this much of a file at a time
BATCH_MESSAGES = 65_536  # messages handed on at a time: their numbers are decoded together


@dataclass
class BagFile:
    """An opened bag: its storage files, the channels seen so far, what was damaged.

    ``notes`` are facts about the container (a missing metadata.yaml, no index); ``damage``
    lists the files that end early. ``first_ns``/``last_ns`` bound the receive times of the
    messages read (of every topic in MCAP and ROS 1 files, of the wanted ones in sqlite3).
    """

    path: Path
    files: list[Path]
    notes: list[str] = field(default_factory=list)
    damage: list[Damage] = field(default_factory=list)
    channels: dict[int, Channel] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None
    _keys: dict = field(default_factory=dict, init=False, repr=False)  # (topic, type, ros1) → key
    _ids: dict = field(default_factory=dict, init=False, repr=False)  # (file, its id) → key, −1: not wanted
    _done_bytes: int = field(default=0, init=False, repr=False)

    @property
    def total_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.files)

    @property
    def fraction(self) -> float:
        """How much of the bag has been read, 0 … 1."""
        total = self.total_bytes
        return min(1.0, self._done_bytes / total) if total else 1.0

    def blocks(self, wanted: Callable[[Channel], bool], progress: Callable[[float], None] | None = None,
               batch: int = BATCH_MESSAGES) -> Iterator[Block]:
        """The messages of the channels for which ``wanted(channel)`` is true, in file order, at
        least ``batch`` at a time (but the last): each block's bytes hold its messages only, so
        the chunks they came from, and the other topics in them, are let go at once.
        ``progress(fraction)`` as the files are read."""
        pending: list[Block] = []
        count = 0
        done = 0
        for f in self.files:
            size = f.stat().st_size
            reader = {".mcap": _mcap_blocks, ".db3": sqlite_blocks, ".bag": _ros1_blocks}[_suffix(f)]
            for block, at in reader(self, f, wanted):
                self._done_bytes = done + min(at, size)
                if len(block.t_ns):
                    buf, start = _kernels().gather(block.buf, block.start, block.size)
                    pending.append(Block(block.channel, block.t_ns, buf, start, block.size))
                    count += len(block.t_ns)
                if count >= batch:
                    yield _merged(pending)
                    pending, count = [], 0
                if progress is not None:
                    progress(self.fraction)
            done += size
            self._done_bytes = done
        if pending:
            yield _merged(pending)
        if progress is not None:
            progress(1.0)

    def channel(self, file: Path, local_id: int, channel: Channel, wanted) -> None:
        """Register a file's channel id; its key is shared by every file with that channel."""
        key = self._keys.setdefault((channel.topic, channel.msgtype, channel.ros1), len(self._keys))
        self.channels[key] = channel
        self._ids[(file, local_id)] = key if wanted(channel) else -1

    def keys(self, file: Path, local: np.ndarray) -> np.ndarray:
        """(n,) the keys of a file's channel ids, −1 for a channel not wanted or never declared."""
        if not len(local):
            return np.zeros(0, np.int64)
        table = np.array([self._ids.get((file, c), -1) for c in range(int(local.max()) + 1)], dtype=np.int64)
        return table[local]

    def seen(self, t_ns: np.ndarray) -> None:
        """Receive times [ns] of messages read, wanted or not."""
        if len(t_ns):
            lo, hi = int(t_ns.min()), int(t_ns.max())
            self.first_ns = lo if self.first_ns is None else min(self.first_ns, lo)
            self.last_ns = hi if self.last_ns is None else max(self.last_ns, hi)


def _kernels():
    """The record scanners (numba, app.logs._bagscan): imported when a bag is first read, not
    with app.logs, whose CSV readers never need them."""
    from app.logs import _bagscan

    return _bagscan


def _merged(blocks: list[Block]) -> Block:
    """Compact blocks (each buf holding just its messages) as one."""
    if len(blocks) == 1:
        return blocks[0]
    offsets = np.cumsum([0] + [len(b.buf) for b in blocks[:-1]])
    start = np.concatenate([b.start + o for b, o in zip(blocks, offsets)])
    return Block(np.concatenate([b.channel for b in blocks]), np.concatenate([b.t_ns for b in blocks]),
                 np.concatenate([b.buf for b in blocks]), start, np.concatenate([b.size for b in blocks]))


def is_bag(path: Path) -> bool:
    """A ROS bag file, or a ROS 2 bag folder (metadata.yaml, or storage files only)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file() or any(_suffix(p) in (".mcap", ".db3") for p in path.iterdir())
    return _suffix(path) in SUFFIXES


def _suffix(path: Path) -> str:
    """The storage suffix of a file, under a file-level compression suffix (``.mcap.zstd``)."""
    suffixes = [s.lower() for s in Path(path).suffixes]
    if suffixes and suffixes[-1] in (".zstd", ".lz4") and len(suffixes) > 1:
        suffixes.pop()
    return suffixes[-1] if suffixes else ""


def open_bag(path) -> BagFile:
    """A bag folder (its metadata.yaml's files, or without one every storage file it holds)
    or one storage file. Raises LogFormatError for a folder without storage files."""
    path = Path(path)
    if not path.is_dir():
        return BagFile(path, [path])
    meta = path / "metadata.yaml"
    found = sorted(p for p in path.iterdir() if p.is_file() and _suffix(p) in (".mcap", ".db3"))
    if not meta.is_file():
        if not found:
            raise LogFormatError(f"{path}: a folder with neither metadata.yaml nor .mcap or .db3 files")
        return BagFile(path, found, notes=[f"{path.name}: no metadata.yaml (the recorder did not finish, or it was "
                                           f"lost): read the storage files the folder holds, "
                                           f"{', '.join(p.name for p in found)}"])
    import yaml

    try:
        info = (yaml.safe_load(meta.read_text()) or {}).get("rosbag2_bagfile_information") or {}
    except (yaml.YAMLError, OSError, AttributeError) as exc:
        raise LogFormatError(f"{meta}: not a readable metadata.yaml ({exc})") from None
    listed = [path / name for name in info.get("relative_file_paths") or []]
    bag = BagFile(path, [p for p in listed if p.is_file()] or found)
    missing = [p.name for p in listed if not p.is_file()]
    if missing:
        bag.notes.append(f"{path.name}: metadata.yaml lists {', '.join(missing)}, which the folder does not hold; "
                         f"read {', '.join(p.name for p in bag.files) or 'nothing'}")
    if not bag.files:
        raise LogFormatError(f"{path}: metadata.yaml lists no storage file the folder holds")
    return bag


# ---------------------------------------------------------------------------------------- reading files


def _open_stream(path: Path):
    """A file, or its decompressed stream for file-level compression (``.zstd``, ``.lz4``)."""
    low = path.name.lower()
    if low.endswith(".zstd"):
        return _zstd().open(path, "rb")
    if low.endswith(".lz4"):
        import lz4.frame

        return lz4.frame.open(path, "rb")
    return path.open("rb")


class _Stream:
    """A storage file read a block at a time, past its magic: each :meth:`scan` gives the whole
    records of the next block (as the container's scanner lists them) and keeps the rest."""

    def __init__(self, path: Path, magic: bytes, what: str, scan, record_size):
        self.path, self.scan_fn, self.record_size = path, scan, record_size
        try:
            self.file = path.open("rb")
            self.stream = _open_stream(path) if path.name.lower().endswith((".zstd", ".lz4")) else self.file
            head = self.stream.read(len(magic))
        except OSError as exc:
            raise LogFormatError(f"{path}: cannot read ({exc})") from None
        if head != magic:
            self.close()
            why = "it is empty" if not head else f"its first bytes are not {what.split(' ', 1)[1]}'s"
            raise LogFormatError(f"{path}: not {what} file ({why})")
        self.rest = b""
        self.offset = len(magic)  # where rest starts, in the (decompressed) file
        self.eof = False
        self.broken = ""  # why a compressed stream broke off

    def scan(self):
        """(buf, the scanner's arrays) of the next block's whole records; None at the end."""
        if self.eof:
            return None
        need = BLOCK_BYTES
        if len(self.rest) >= 16:  # one record longer than a block: read it whole at once
            need = max(need, self.record_size(self.rest) - len(self.rest))
        try:
            more = self.stream.read(need)
        except (OSError, EOFError, ValueError) as exc:  # a compressed file cut off mid-frame
            more, self.broken = b"", f"its compression stream breaks off ({exc})"
        self.eof = not more
        data = self.rest + more
        buf = np.frombuffer(data, np.uint8)
        found = self.scan_fn(buf, 0, len(buf))
        stop = int(found[-1])
        self.rest, self.offset = data[stop:], self.offset + stop
        return buf, found[:-1]

    @property
    def position(self) -> int:
        """Bytes of the file on disk read so far."""
        try:
            return self.file.tell()
        except (OSError, ValueError):
            return 0

    def close(self) -> None:
        if self.stream is not self.file:
            self.stream.close()
        self.file.close()


def _string(raw, pos: int) -> tuple[str, int]:
    n = struct.unpack_from("<I", raw, pos)[0]
    return bytes(raw[pos + 4: pos + 4 + n]).decode("utf-8", "replace"), pos + 4 + n


def _empty(buf) -> Block:
    z = np.zeros(0, np.int64)
    return Block(z, z, buf, z, z)


def _zstd():
    """Python's zstd module (3.14), or its backport."""
    try:
        from compression import zstd
    except ImportError:
        from backports import zstd
    return zstd


def _decompress(compression: str, data: bytes, partial: bool) -> bytes:
    """A chunk's records; for a cut-off chunk (partial), as much as its bytes give."""
    if compression in ("", "none"):
        return data
    if compression == "zstd":
        zstd = _zstd()
        return zstd.ZstdDecompressor().decompress(data) if partial else zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.LZ4FrameDecompressor().decompress(data) if partial else lz4.frame.decompress(data)
    if compression == "bz2":
        return bz2.BZ2Decompressor().decompress(data) if partial else bz2.decompress(data)
    raise ValueError(f"unknown compression {compression!r}")


def _chunk_records(bag, path, at: int, compression: str, data: bytes, crc: int, partial: bool) -> bytes | None:
    """A chunk's decompressed records, or None (and a bag.damage entry) when it cannot be read."""
    try:
        inner = _decompress(compression, data, partial)
    except Exception as exc:  # a corrupt chunk: say so, read on
        bag.damage.append(Damage(path, f"a chunk cannot be decompressed ({compression}: {exc}); its messages are "
                                 "lost", at, path.stat().st_size))
        return None
    if crc and not partial and zlib.crc32(inner) != crc:
        bag.damage.append(Damage(path, "a chunk fails its checksum; its messages are lost", at,
                                 path.stat().st_size))
        return None
    return inner


# MCAP (https://mcap.dev/spec): the magic, then records (an opcode byte, a uint64 length, the
# content), chunks of records in the data section, which a Data End record closes.
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _FOOTER, _DATA_END = 0x03, 0x04, 0x05, 0x06, 0x02, 0x0F


def _mcap_blocks(bag: BagFile, path: Path, wanted) -> Iterator[tuple[Block, int]]:
    s = _Stream(path, MCAP_MAGIC, "an MCAP", _kernels().mcap_records,
                lambda rest: 9 + struct.unpack_from("<Q", rest, 1)[0])
    schemas: dict[int, str] = {}
    try:
        while (got := s.scan()) is not None:
            buf, (ops, starts, lengths) = got
            end = np.flatnonzero((ops == _DATA_END) | (ops == _FOOTER))
            n = int(end[0]) if len(end) else len(ops)
            for k in np.flatnonzero((ops[:n] == _SCHEMA) | (ops[:n] == _CHANNEL)):
                _mcap_declaration(bag, path, buf, int(ops[k]), int(starts[k]), schemas, wanted)
            for k in np.flatnonzero(ops[:n] == _CHUNK):
                yield _mcap_chunk(bag, path, buf, int(starts[k]), int(lengths[k]), schemas, wanted), s.position
            loose = np.flatnonzero(ops[:n] == _MESSAGE)
            yield _mcap_messages(bag, path, buf, starts[loose], lengths[loose]), s.position
            if len(end):
                return
        if s.rest == MCAP_MAGIC:  # whole, without a Data End or Footer record: nothing is missing
            return
        rest = np.frombuffer(s.rest, np.uint8)
        if len(rest) > 9 and rest[0] == _CHUNK:  # a chunk cut off: its whole records are intact
            try:
                yield _mcap_chunk(bag, path, rest, 9, len(rest) - 9, schemas, wanted, partial=True), s.position
            except struct.error:  # cut inside the chunk's own header: nothing of it is readable
                pass
        bag.damage.append(Damage(path, s.broken or "no summary or end magic: the recorder stopped before closing "
                                 "it, or the disk filled", s.offset, path.stat().st_size))
    finally:
        s.close()


def _mcap_declaration(bag, path, buf, op: int, at: int, schemas: dict, wanted) -> None:
    """A Schema (id, name, …) or Channel (id, schema id, topic, message encoding, …) record."""
    raw = memoryview(buf)
    if op == _SCHEMA:
        schemas[struct.unpack_from("<H", raw, at)[0]] = _string(raw, at + 2)[0]
        return
    cid, sid = struct.unpack_from("<HH", raw, at)
    topic, p = _string(raw, at + 4)
    encoding, _ = _string(raw, p)
    bag.channel(path, cid, Channel(topic, schemas.get(sid, ""), encoding == "ros1"), wanted)


def _mcap_messages(bag, path, buf, starts, lengths) -> Block:
    """The wanted ones of the Message records at starts (channel uint16, sequence uint32, log
    and publish times uint64, then the data)."""
    if not len(starts):
        return _empty(buf)
    head = buf[starts[:, None] + np.arange(14)]
    local = head[:, :2].copy().view("<u2").ravel()
    t_ns = head[:, 6:14].copy().view("<u8").ravel().astype(np.int64)
    bag.seen(t_ns)
    channel = bag.keys(path, local)
    keep = channel >= 0
    return Block(channel[keep], t_ns[keep], buf, starts[keep] + 22, lengths[keep] - 22)


def _mcap_chunk(bag, path, buf, at: int, n: int, schemas, wanted, partial: bool = False) -> Block:
    """The messages of the Chunk record whose content is buf[at:at + n] (start and end times,
    uncompressed size and CRC, compression, then the records)."""
    raw = memoryview(buf)
    crc = struct.unpack_from("<I", raw, at + 24)[0]
    compression, p = _string(raw, at + 28)
    size = struct.unpack_from("<Q", raw, p)[0]
    inner = _chunk_records(bag, path, at, compression, bytes(raw[p + 8: min(p + 8 + size, at + n)]), crc, partial)
    if inner is None:
        return _empty(buf)
    chunk = np.frombuffer(inner, np.uint8)
    ops, starts, lengths, _ = _kernels().mcap_records(chunk, 0, len(chunk))
    for k in np.flatnonzero((ops == _SCHEMA) | (ops == _CHANNEL)):
        _mcap_declaration(bag, path, chunk, int(ops[k]), int(starts[k]), schemas, wanted)
    m = ops == _MESSAGE
    return _mcap_messages(bag, path, chunk, starts[m], lengths[m])


# ROS 1 (http://wiki.ros.org/Bags/Format/2.0): the magic, then records (a header of fields and
# the data); chunks hold connection and message data records; the index follows them.
_R1_MESSAGE, _R1_HEADER, _R1_CHUNK, _R1_CONNECTION = 0x02, 0x03, 0x05, 0x07


def _ros1_size(rest: bytes) -> int:
    h = struct.unpack_from("<I", rest, 0)[0]
    return 8 + h + (struct.unpack_from("<I", rest, 4 + h)[0] if len(rest) >= 8 + h else 0)


def _ros1_header(raw, start: int, length: int) -> dict[str, bytes]:
    """A ROS 1 record header's (or connection data's) fields, name → value bytes."""
    out, p, end = {}, start, start + length
    while p + 4 <= end:
        n = struct.unpack_from("<I", raw, p)[0]
        name, _, value = bytes(raw[p + 4: p + 4 + n]).partition(b"=")
        out[name.decode("ascii", "replace")] = value
        p += 4 + n
    return out


def _ros1_blocks(bag: BagFile, path: Path, wanted) -> Iterator[tuple[Block, int]]:
    s = _Stream(path, ROS1_MAGIC, "a ROS 1 bag", _kernels().ros1_records, _ros1_size)
    index_pos = None
    try:
        while (got := s.scan()) is not None:
            buf, found = got
            op, hs, hl = found[:3]
            for k in np.flatnonzero(op == _R1_HEADER):
                index_pos = struct.unpack("<Q", _ros1_header(buf, int(hs[k]), int(hl[k]))["index_pos"])[0]
            for block in _ros1_records(bag, path, buf, found, wanted):
                yield block, s.position
        rest = np.frombuffer(s.rest, np.uint8)
        cut = bool(len(rest))
        if cut and len(rest) >= 8:  # a chunk cut off by the file's end: its whole records are intact
            h = struct.unpack_from("<I", rest, 0)[0]
            if 8 + h <= len(rest) and _ros1_header(rest, 4, h).get("op") == bytes([_R1_CHUNK]):
                yield _ros1_chunk(bag, path, rest, 4, h, 8 + h, len(rest) - 8 - h, wanted, partial=True), s.position
    finally:
        s.close()
    size = path.stat().st_size
    if index_pos == 0:
        bag.notes.append(f"{path.name}: the bag has no index (the recorder did not close it): every chunk it holds "
                         "was read in file order")
    if cut or index_pos == 0 or (index_pos or 0) > size:
        bag.damage.append(Damage(path, "a chunk cut off by the file's end" if cut else
                                 "no index: the recorder stopped before closing it", s.offset, size))


def _ros1_records(bag, path, buf, found, wanted) -> Iterator[Block]:
    """Blocks of the chunks and loose message data records among one scan's records."""
    op, hs, hl, ds, dl, conn, t_ns = found
    for k in np.flatnonzero((op == _R1_CONNECTION) | (op == _R1_CHUNK)):
        args = int(hs[k]), int(hl[k]), int(ds[k]), int(dl[k])
        if op[k] == _R1_CONNECTION:
            _ros1_connection(bag, path, buf, *args, wanted)
        else:
            yield _ros1_chunk(bag, path, buf, *args, wanted)
    m = op == _R1_MESSAGE
    if m.any():
        yield _ros1_messages(bag, path, buf, conn[m], t_ns[m], ds[m], dl[m])


def _ros1_connection(bag, path, buf, hs, hl, ds, dl, wanted) -> None:
    head, body = _ros1_header(buf, hs, hl), _ros1_header(buf, ds, dl)
    msgtype = body.get("type", b"").decode("ascii", "replace")
    if msgtype.count("/") == 1:  # pkg/Type → pkg/msg/Type, as ROS 2 names it
        pkg, _, name = msgtype.partition("/")
        msgtype = f"{pkg}/msg/{name}"
    conn = struct.unpack("<I", head["conn"])[0]
    bag.channel(path, conn, Channel(head.get("topic", b"").decode("utf-8", "replace"), msgtype, True), wanted)


def _ros1_messages(bag, path, buf, conn, t_ns, ds, dl) -> Block:
    bag.seen(t_ns)
    channel = bag.keys(path, conn)
    keep = channel >= 0
    return Block(channel[keep], t_ns[keep], buf, ds[keep], dl[keep])


def _ros1_chunk(bag, path, buf, hs, hl, ds, dl, wanted, partial: bool = False) -> Block:
    head = _ros1_header(buf, hs, hl)
    compression = head.get("compression", b"none").decode("ascii", "replace")
    inner = _chunk_records(bag, path, hs, compression, bytes(buf[ds: ds + dl]), 0, partial)
    if inner is None:
        return _empty(buf)
    chunk = np.frombuffer(inner, np.uint8)
    found = _kernels().ros1_records(chunk, 0, len(chunk))[:-1]
    op, chs, chl, cds, cdl, conn, t_ns = found
    for k in np.flatnonzero(op == _R1_CONNECTION):
        _ros1_connection(bag, path, chunk, int(chs[k]), int(chl[k]), int(cds[k]), int(cdl[k]), wanted)
    m = op == _R1_MESSAGE
    return _ros1_messages(bag, path, chunk, conn[m], t_ns[m], cds[m], cdl[m]) if m.any() else _empty(chunk)
