"""Byte-level corruptions shared by the seeded fuzzers of weight files and policy zips."""

from __future__ import annotations

import numpy as np

KINDS = ("bit flips", "truncation", "zeroed block", "appended bytes", "random bytes",
         "empty file")


def corrupt_bytes(rng: np.random.Generator, kind: str, data: bytes, block: int,
                  n_append: int, n_random: int) -> bytes:
    """``data`` damaged by one of :data:`KINDS` (``block``: zeroed bytes; ``n_*``: sizes)."""
    b = bytearray(data)
    if kind == "bit flips":
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if kind == "truncation":
        return bytes(b[: int(rng.integers(len(b)))])
    if kind == "zeroed block":
        i = int(rng.integers(len(b) - block))
        b[i: i + block] = bytes(block)
        return bytes(b)
    if kind == "appended bytes":
        return bytes(b) + rng.integers(0, 256, n_append, dtype=np.uint8).tobytes()
    if kind == "random bytes":
        return rng.integers(0, 256, n_random, dtype=np.uint8).tobytes()
    if kind == "empty file":
        return b""
    raise ValueError(f"unknown corruption {kind!r}")
