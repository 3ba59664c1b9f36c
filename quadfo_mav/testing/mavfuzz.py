"""MAVLink fuzzing generators shared by tests/test_fuzz_mavlink.py and the long driver fuzz/fuzz_mavlink.py.

- :func:`random_message_args` / :func:`build_message`: any message of the common dialect with random field
  values (NaN, ±inf, huge and denormal floats, every integer range, short and full char arrays).
- :func:`mutate`: the mutation operators of the fuzzers (bit flips, byte sets, truncation, length-byte and
  flag corruption, msgid rewrites, splices, duplication, MAVLink 1 re-packing, garbage runs), each a pure
  function of a ``random.Random`` so that a seed reproduces a run.
- :data:`ACCOUNTED`: every counter name the codec may use; anything else is a bug in the accounting.
"""
from __future__ import annotations

import math
import random
import struct
from typing import Callable

from quadfo_mav.mavlink.codec import DROP_KINDS, Codec, mavlink2

MSG_CLASSES = sorted(mavlink2.mavlink_map.values(), key=lambda c: c.id)
ACCOUNTED = set(DROP_KINDS) | {"rx_frames", "garbage_bytes", "resync_bytes", "goodsig", "unsigned_accepted", "tx_frames", "tx_bytes"}

_INT_RANGES = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 0xFFFF), "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF), "int32_t": (-0x80000000, 0x7FFFFFFF),
    "uint64_t": (0, 0xFFFFFFFFFFFFFFFF), "int64_t": (-0x8000000000000000, 0x7FFFFFFFFFFFFFFF),
}
_SPECIAL_F32 = [0.0, -0.0, 1.0, -1.0, float("nan"), float("inf"), -float("inf"), 3.4028234e38, -3.4028234e38,
                1.4e-45, 1e-38, 1e30, -1e30]
_SPECIAL_F64 = _SPECIAL_F32 + [1e308, -1e308, 5e-324]


def field_specs(cls) -> list[tuple[str, str, int]]:
    """(name, type, array length) of a message class, in constructor order."""
    out = []
    for i, name in enumerate(cls.fieldnames):
        t = cls.fieldtypes[i]
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        out.append((name, t, n))
    return out


def _scalar(rng: random.Random, t: str, wild: float):
    if t in _INT_RANGES:
        lo, hi = _INT_RANGES[t]
        r = rng.random()
        if r < 0.3:
            return rng.choice([lo, hi, 0, 1, lo + 1 if lo < 0 else 2, hi - 1])
        return rng.randint(lo, hi)
    if t in ("float", "double"):
        if rng.random() < wild:
            return rng.choice(_SPECIAL_F32 if t == "float" else _SPECIAL_F64)
        v = rng.uniform(-1e3, 1e3) * (10 ** rng.randint(-6, 6))
        if t == "float":
            v = struct.unpack("<f", struct.pack("<f", max(-3.4e38, min(3.4e38, v))))[0]
        return v
    if t == "char":
        return bytes(rng.randrange(32, 127) for _ in range(rng.randint(0, 4)))
    raise AssertionError(t)


def random_message_args(rng: random.Random, cls, wild: float = 0.2) -> list:
    """Constructor arguments for ``cls`` (floats: NaN/inf/huge with probability ``wild`` each)."""
    args = []
    for _name, t, n in field_specs(cls):
        if t == "char":
            k = rng.choice([0, 1, n // 2, n]) if n else 0
            args.append(bytes(rng.randrange(32, 127) for _ in range(k)))
        elif n:
            args.append([_scalar(rng, t, wild) for _ in range(n)])
        else:
            args.append(_scalar(rng, t, wild))
    return args


def build_message(cls, args):
    return cls(*args)


def random_frame(rng: random.Random, codec: Codec, cls=None, wild: float = 0.2) -> bytes:
    """A valid MAVLink 2 frame (signed if ``codec`` signs) of a random (or the given) message."""
    cls = cls or rng.choice(MSG_CLASSES)
    return codec.encode(build_message(cls, random_message_args(rng, cls, wild)))


def mavlink1_frame(rng: random.Random, codec: Codec) -> bytes:
    """A valid MAVLink 1 frame (a message with id < 256 and no extensions needed)."""
    cls = rng.choice([c for c in MSG_CLASSES if c.id < 256])
    m = build_message(cls, random_message_args(rng, cls))
    return m.pack(codec.mav, force_mavlink1=True)


# ------------------------------------------------------------------------------------------- mutations
def _bitflip(rng, b: bytearray) -> bytearray:
    for _ in range(rng.choice([1, 1, 1, 2, 3, 8])):
        if b:
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
    return b


def _byteset(rng, b):
    if b:
        b[rng.randrange(len(b))] = rng.choice([0, 0xFF, 0xFD, 0xFE, rng.randrange(256)])
    return b


def _truncate(rng, b):
    return b[: rng.randrange(len(b))] if b else b


def _length(rng, b):
    if len(b) > 1:
        b[1] = rng.choice([0, 1, 255, (b[1] + 1) & 0xFF, (b[1] - 1) & 0xFF, rng.randrange(256)])
    return b


def _flags(rng, b):
    if len(b) > 2 and b[0] == 0xFD:
        b[2] = rng.choice([0x01, 0x02, 0x80, 0xFF, b[2] ^ 0x01])
    return b


def _msgid(rng, b):
    if len(b) > 9 and b[0] == 0xFD:
        mid = rng.choice([0, 255, 256, 0xFFFFFF, rng.randrange(1 << 24), rng.choice(MSG_CLASSES).id])
        b[7:10] = bytes((mid & 0xFF, (mid >> 8) & 0xFF, mid >> 16))
    return b


def _ids(rng, b):
    if len(b) > 6 and b[0] == 0xFD:
        b[5] = rng.choice([0, 1, 2, 255, rng.randrange(256)])
        b[6] = rng.choice([0, 1, 190, 191, 255, rng.randrange(256)])
    return b


def _splice(rng, b):
    if len(b) > 2:
        i, j = sorted(rng.sample(range(len(b) + 1), 2))
        return b[:i] + b[j:] if rng.random() < 0.5 else b[:j] + b[i:j] + b[j:]
    return b


def _insert(rng, b):
    i = rng.randrange(len(b) + 1)
    junk = bytes(rng.choice([0xFD, 0xFE, 0x00, rng.randrange(256)]) for _ in range(rng.randint(1, 6)))
    return b[:i] + bytearray(junk) + b[i:]


MUTATORS: dict[str, Callable] = {
    "bitflip": _bitflip, "byteset": _byteset, "truncate": _truncate, "length": _length, "flags": _flags,
    "msgid": _msgid, "ids": _ids, "splice": _splice, "insert": _insert,
}


def mutate(rng: random.Random, frame: bytes, n: int | None = None) -> tuple[bytes, list[str]]:
    """``frame`` after 1..3 random mutations; also the names of the mutations applied."""
    b = bytearray(frame)
    names = []
    for _ in range(n or rng.choice([1, 1, 1, 2, 3])):
        name = rng.choice(list(MUTATORS))
        b = MUTATORS[name](rng, b)
        names.append(name)
    return bytes(b), names


def garbage(rng: random.Random, n: int | None = None) -> bytes:
    n = rng.randint(0, 300) if n is None else n
    if rng.random() < 0.3:  # magic-heavy garbage: many false frame starts
        return bytes(rng.choice([0xFD, 0xFE, 0x00, 0x01, 0xFF, rng.randrange(256)]) for _ in range(n))
    return bytes(rng.randrange(256) for _ in range(n))


def drops(counters) -> int:
    return sum(counters[k] for k in DROP_KINDS)


def finite_fields(msg) -> bool:
    """True if every float field of a decoded message is finite."""
    for name, t, n in field_specs(type(msg)):
        if t not in ("float", "double"):
            continue
        v = getattr(msg, name)
        vals = v if n else [v]
        if not all(math.isfinite(x) for x in vals):
            return False
    return True
