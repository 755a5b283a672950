"""The session's caches: least recently used entries under an entry limit and a byte budget."""

from __future__ import annotations

import os
from collections import OrderedDict

import numpy as np

#: What the session's caches may hold together [bytes] (README "Memory"): patterns, placed
#: recordings, maps, per-pose scores, clearances and pairs, each cache a share of it, oldest
#: entries dropped first. BASEPLACE_CACHE_MB sets it; the server's whole footprint is about
#: 0.65 GB at start (Python, torch, numba) plus this plus one optimisation's working memory.
CACHE_BYTES = int(float(os.environ.get("BASEPLACE_CACHE_MB", "400")) * 2**20)
CACHE_SHARES = {"placed": 0.25, "patterns": 0.35, "maps": 0.05, "poses": 0.05, "pairs": 0.15,
                "collision_maps": 0.05, "pair_optima": 0.10}


def nbytes(value, _seen=None) -> int:
    """The bytes of the numpy arrays ``value`` holds (in dataclasses, objects, dicts and
    sequences, each array once): what a cache entry costs, to within its Python objects."""
    seen = set() if _seen is None else _seen
    if id(value) in seen:
        return 0
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        if value.base is None or not isinstance(value.base, np.ndarray):
            return value.nbytes
        return nbytes(value.base, seen)  # a view costs its base, once
    if isinstance(value, dict):
        return sum(nbytes(v, seen) for v in value.values())
    if isinstance(value, (list, tuple, set, frozenset)):
        return sum(nbytes(v, seen) for v in value)
    if isinstance(value, (str, bytes, int, float, bool, type(None))):
        return len(value) if isinstance(value, (str, bytes)) else 0
    fields_ = getattr(value, "__dict__", None)
    if fields_ is None and hasattr(value, "__slots__"):
        fields_ = {k: getattr(value, k) for k in value.__slots__ if hasattr(value, k)}
    return nbytes(fields_, seen) if isinstance(fields_, dict) else 0


class Cache:
    """Least recently used entries under an entry limit and a byte budget (its CACHE_SHARES of
    CACHE_BYTES). The newest entry always stays, even over the budget: it is on screen."""

    def __init__(self, name: str, limit: int):
        self.name, self.limit = name, limit
        self.budget = int(CACHE_SHARES[name] * CACHE_BYTES)
        self.entries: OrderedDict = OrderedDict()  # key → (value, bytes)
        self.bytes = 0

    def put(self, key, value) -> None:
        if key in self.entries:
            self.bytes -= self.entries.pop(key)[1]
        size = nbytes(value)
        self.entries[key] = (value, size)
        self.bytes += size
        while len(self.entries) > 1 and (len(self.entries) > self.limit or self.bytes > self.budget):
            self.bytes -= self.entries.popitem(last=False)[1][1]

    def newest(self, match):
        """The most recently used value whose key ``match(key)`` accepts, or None (no reordering)."""
        for key in reversed(self.entries):
            if match(key):
                return self.entries[key][0]
        return None
