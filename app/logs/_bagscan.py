"""Compiled record scanners of the bag containers (numba): where each record of a buffer
starts, so that :mod:`app.logs.bagfile` never builds a Python object per message.

Each scanner lists the records that lie whole inside ``buf[pos:end]`` and says where the
first incomplete one starts (a file cut off mid-record ends there). Two passes, count then
fill, so the arrays are exactly as long as the records. ``nogil``: a dashboard reading a bag
on a worker thread keeps its other threads running.
"""

from __future__ import annotations

import numba
import numpy as np

_OPTS = dict(cache=True, nogil=True)


@numba.njit(inline="always", **_OPTS)
def _u32(buf, at):
    return np.int64(buf[at]) | (np.int64(buf[at + 1]) << 8) | (np.int64(buf[at + 2]) << 16) | \
        (np.int64(buf[at + 3]) << 24)


@numba.njit(inline="always", **_OPTS)
def _u64(buf, at):
    return _u32(buf, at) | (_u32(buf, at + 4) << 32)


@numba.njit(**_OPTS)
def mcap_records(buf, pos, end):
    """MCAP records of ``buf[pos:end]`` (uint8): (opcode (n,) uint8, content start (n,) int64,
    content length (n,) int64, where the first incomplete record starts). A record is an
    opcode byte, a little-endian uint64 length, then the content."""
    count, p = 0, pos
    while p + 9 <= end:
        length = _u64(buf, p + 1)
        if length < 0 or length > end - p - 9:
            break
        count += 1
        p += 9 + length
    ops = np.empty(count, np.uint8)
    starts = np.empty(count, np.int64)
    lengths = np.empty(count, np.int64)
    p = pos
    for k in range(count):
        length = _u64(buf, p + 1)
        ops[k], starts[k], lengths[k] = buf[p], p + 9, length
        p += 9 + length
    return ops, starts, lengths, p


@numba.njit(inline="always", **_OPTS)
def _named(buf, field, size, c0, c1, c2, c3, n):
    """Whether the header field at ``field`` (``size`` bytes, ``name=value``) has the n-letter
    name c0…c3 (character codes; n is 2 or 4)."""
    if size < n + 1 or buf[field + n] != 61:  # '='
        return False
    if buf[field] != c0 or buf[field + 1] != c1:
        return False
    return n == 2 or (buf[field + 2] == c2 and buf[field + 3] == c3)


@numba.njit(**_OPTS)
def ros1_records(buf, pos, end):
    """ROS 1 bag records of ``buf[pos:end]``: (op (n,) uint8, header start, header length,
    data start, data length, conn (n,) int64, time (n,) int64 [ns] (message data only, else −1),
    where the first incomplete record starts). A record is a uint32 header length, the header's
    fields (each a uint32 length, then ``name=value``), a uint32 data length and the data."""
    count, p = 0, pos
    while p + 4 <= end:
        h = _u32(buf, p)
        if p + 8 + h > end:
            break
        d = _u32(buf, p + 4 + h)
        if p + 8 + h + d > end:
            break
        count += 1
        p += 8 + h + d
    ops = np.zeros(count, np.uint8)
    h_start = np.empty(count, np.int64)
    h_len = np.empty(count, np.int64)
    d_start = np.empty(count, np.int64)
    d_len = np.empty(count, np.int64)
    conn = np.full(count, -1, np.int64)
    t_ns = np.full(count, -1, np.int64)
    p = pos
    for k in range(count):
        h = _u32(buf, p)
        h_start[k], h_len[k] = p + 4, h
        d_start[k], d_len[k] = p + 8 + h, _u32(buf, p + 4 + h)
        f, f_end = p + 4, p + 4 + h
        while f + 4 <= f_end:
            size = _u32(buf, f)
            field = f + 4
            if field + size > f_end:
                break
            if _named(buf, field, size, 111, 112, 0, 0, 2) and size == 4:  # op=
                ops[k] = buf[field + 3]
            elif _named(buf, field, size, 99, 111, 110, 110, 4) and size == 9:  # conn=
                conn[k] = _u32(buf, field + 5)
            elif _named(buf, field, size, 116, 105, 109, 101, 4) and size == 13:  # time=
                t_ns[k] = _u32(buf, field + 5) * 1_000_000_000 + _u32(buf, field + 9)
            f = field + size
        p += 8 + h + d_len[k]
    return ops, h_start, h_len, d_start, d_len, conn, t_ns, p


@numba.njit(**_OPTS)
def gather(buf, starts, sizes):
    """The byte ranges ``buf[starts[k]:starts[k] + sizes[k]]`` laid end to end: (bytes, where
    each range starts in them). Plain loops: they compile in a fraction of a second."""
    total = 0
    for k in range(len(sizes)):
        total += sizes[k]
    out = np.empty(total, np.uint8)
    at = np.empty(len(starts), np.int64)
    p = 0
    for k in range(len(starts)):
        at[k] = p
        s = starts[k]
        for j in range(sizes[k]):
            out[p + j] = buf[s + j]
        p += sizes[k]
    return out, at
