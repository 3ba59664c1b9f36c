"""MAVLink 2 codec: pymavlink's ``common`` dialect with explicit ids, counters and signing.

API (shared by the SITL and the offboard client)::

    from quadfo_mav.mavlink.codec import Codec, Outgoing, mavlink2
    c = Codec(source_system=1, source_component=1)
    frame = c.encode(c.mav.heartbeat_encode(...))      # or c.encode(mavlink2.MAVLink_..._message(...))
    frame = c.encode(Outgoing(mavlink2.MAVLink_..._message, args))  # the same bytes, without the object
    msgs = c.decode(datagram)                          # one UDP datagram -> list of messages, never raises
    msgs = c.feed(chunk)                               # byte stream (TCP, serial): keeps a partial frame
    c.counters                                         # Counts (a Counter) of what was received / dropped, by kind
    c.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
    c.signing_counters()                               # {'goodsig', 'badsig', 'unsigned', 'reject'}

Framing is done here, one frame at a time. A MAVLink 2 frame is then turned into the message object
pymavlink's ``MAVLink.decode`` would return (attribute for attribute, tested over the whole dialect) by a
per-type layout computed once, about three times faster than pymavlink, which redoes that work per frame;
MAVLink 1 frames go through pymavlink's decode. Every frame that is not handed back is counted in
``counters`` under one kind:

=====================  ===========================================================================
``garbage``            a run of bytes that does not start a frame (counted once per run;
                       ``garbage_bytes`` counts the bytes)
``truncated``          a frame cut short by the end of a datagram (stream mode waits instead)
``bad_crc``            checksum mismatch (includes frames corrupted anywhere, also MAVLink 1)
``bad_incompat_flags`` MAVLink 2 incompatibility flags other than "signed"
``unknown_id``         a message id the common dialect does not know (CRC cannot be checked)
``mavlink1``           a valid MAVLink 1 frame while ``accept_mavlink1`` is False (the default)
``malformed``          anything pymavlink refuses for another reason (never raised to the caller)
``sig_bad``            signing on, signature does not match the key
``sig_replayed``       signing on, timestamp not newer than the last accepted one of its stream
                       (link id, sysid, compid), or a new stream more than 60 s behind our clock
``sig_unsigned_rejected`` signing on, an unsigned frame the unsigned-callback did not allow
=====================  ===========================================================================

Accepted frames are counted in ``rx_frames``; sent frames in ``tx_frames`` / ``tx_bytes``.

Resynchronisation: a frame start that turns out not to be a frame (``bad_crc``, ``bad_incompat_flags``,
``unknown_id``, ``truncated``, checked on the header first where it can be) drops one byte and the search
for the next magic byte resumes right after it, so the good frames inside its claimed length (behind a
noise 0xFD on a serial line, a corrupted length byte) are still delivered. It is counted once; the bytes
dropped up to its claimed end or the next good frame are counted in ``resync_bytes`` (not ``garbage``),
and false starts among them are not counted again. A frame whose CRC passed but that is refused
(``mavlink1``, signing, ``malformed``) is skipped whole.

MAVLink 1 policy: **dropped by default** (``accept_mavlink1=False``). The vehicle and the client
speak MAVLink 2 only (signing, 24-bit ids and extension fields need it); MAVProxy/pymavlink start
in MAVLink 1 and switch to 2 as soon as they hear a MAVLink 2 frame, so their first frames are
counted as ``mavlink1`` and nothing is lost. Pass ``accept_mavlink1=True`` to take them; MAVLink 1
frames can never be signed, so with signing on they go through the unsigned callback.

Signing (MAVLink 2, ``incompat_flags`` bit 0, 13-byte trailer): outgoing frames are signed by
pymavlink's ``sign_packet``; incoming signatures are checked here, *before* the timestamp is
recorded (pymavlink's own check records the timestamp of a frame before verifying it, so one forged
frame with a huge timestamp would lock out the real sender). Bad signatures are always rejected;
``allow_unsigned_callback(codec, msgid) -> bool`` decides only about unsigned frames.
"""

from __future__ import annotations

import hashlib
import struct
import time
from collections import Counter
from typing import Callable, NamedTuple, Optional

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["Codec", "Counts", "Outgoing", "mavlink2", "MAVError", "signing_timestamp_now", "DROP_KINDS"]

MAVError = mavlink2.MAVError

_STX2 = 0xFD
_STX1 = 0xFE
_HDR2 = 10
_HDR1 = 6
_SIG_LEN = 13
_IFLAG_SIGNED = 0x01
_MAP = mavlink2.mavlink_map
_HDR2_STRUCT = struct.Struct("<BBBBBBBHB")
_CRC_STRUCT = struct.Struct("<H")

# The X.25 checksum of a frame's bytes after the magic followed by its message type's CRC extra byte: fastcrc's
# MCRF4XX is that CRC (initial 0xFFFF), called directly. One call over a copy costs half of two calls (the frame,
# then the extra byte).
if mavlink2.mcrf4xx is not None:
    _crc16 = mavlink2.mcrf4xx
else:  # pragma: no cover - without fastcrc

    def _crc16(data: bytes) -> int:
        return mavlink2.x25crc(data).crc

_CRC_EXTRA_BYTES = [bytes((b,)) for b in range(256)]


# MAVLink signing epoch: 2015-01-01T00:00:00Z, unit 10 microseconds.
_SIGNING_EPOCH_S = 1420070400
# A new signed stream may start at most this far (10 us units) behind our own timestamp: 60 s.
_NEW_STREAM_WINDOW = 6_000_000

DROP_KINDS = (
    "garbage",
    "truncated",
    "bad_crc",
    "bad_incompat_flags",
    "unknown_id",
    "mavlink1",
    "malformed",
    "sig_bad",
    "sig_replayed",
    "sig_unsigned_rejected",
)


def signing_timestamp_now(wall_s: Optional[float] = None) -> int:
    """MAVLink signing timestamp (10 us units since 2015-01-01 UTC) for a wall time (default now)."""
    if wall_s is None:
        wall_s = time.time()
    return max(0, int((wall_s - _SIGNING_EPOCH_S) * 100_000))


class Counts(Counter):
    """A :class:`~collections.Counter` whose ``c[kind] += 1`` is a plain dict store.

    Counter overrides ``__delitem__`` (to not raise on a missing key), and a class that overrides either half of
    item assignment has every ``c[k] = v`` dispatched through a Python-level method lookup: a count costs about
    1 700 machine instructions instead of 900 (callgrind, CPython 3.11), some fifteen times per lockstep period.
    Deleting a missing key raises ``KeyError`` here, as for a dict; everything else is Counter's."""

    __delitem__ = dict.__delitem__


class _Layout(NamedTuple):
    """How pymavlink's ``MAVLink.decode`` turns one message type's payload into constructor arguments."""

    cls: type
    crc_extra: bytes
    unpacker: struct.Struct
    size: int
    plain: bool
    """The unpacked tuple is the argument list as it is (no arrays, no strings, fields in wire order)."""
    fields: tuple
    """Per constructor argument: (index in the unpacked tuple, array length, is a string)."""


def _layout(cls) -> _Layout:
    unpacker = cls.unpacker
    sample = unpacker.unpack(bytes(unpacker.size))
    lengths = cls.lengths
    fields = tuple((sum(lengths[:o]), lengths[o], isinstance(sample[sum(lengths[:o])], bytes)) for o in cls.orders)
    plain = all(n == 1 and not text for _, n, text in fields) and [i for i, _, _ in fields] == list(range(len(sample)))
    return _Layout(cls, _CRC_EXTRA_BYTES[cls.crc_extra], unpacker, unpacker.size, plain, fields)


_LAYOUTS: dict[int, _Layout] = {msgid: _layout(cls) for msgid, cls in _MAP.items()}
"""Every message id of the dialect: its layout (an id missing here is ``unknown_id``)."""


def _message_v2(frame: bytearray, lay: _Layout, ids: tuple):
    """The message pymavlink's ``MAVLink.decode`` makes of an unsigned-or-signed MAVLink 2 frame of the type of
    ``lay`` whose length is known good (the signature is not checked here); "bad_crc" if the checksum fails.
    ``ids`` is its header after the magic up to the message id: (len, incompat flags, compat flags, seq,
    sysid, compid).

    The same object, attribute for attribute (tests/test_mavlink_codec.py compares them for every message of
    the dialect), in a third of the time: the per-type work pymavlink repeats on every frame (field order,
    array slices, slicing the buffer three times) is done once per type, and the header is read once, by the
    parser."""
    plen = ids[0]
    end = _HDR2 + plen
    (crc,) = _CRC_STRUCT.unpack_from(frame, end)
    if crc != _crc16(frame[1:end] + lay.crc_extra) and not mavlink2.MAVLINK_IGNORE_CRC:
        return "bad_crc"
    if plen >= lay.size:
        t = lay.unpacker.unpack_from(frame, _HDR2)
    else:  # MAVLink 2 trims trailing zeros: put them back
        t = lay.unpacker.unpack(bytes(frame[_HDR2:end]) + bytes(lay.size - plen))
    if lay.plain:
        args = t
    else:
        args = []
        for i, n, text in lay.fields:
            f = t[i]
            if text:
                f = f.rstrip(b"\0")
            elif n != 1:
                f = list(t[i:i + n])
            args.append(f)
    m = lay.cls(*args)
    m._msgbuf = frame
    m._payload = frame[6:end]
    m._crc = crc
    h = m._header
    h.mlen, h.incompat_flags, h.compat_flags, h.seq, h.srcSystem, h.srcComponent = ids
    return m


def _args_packer(cls) -> Optional[Callable[..., bytes]]:
    """payload(*constructor arguments) of message type ``cls``: its generated ``pack`` without the object.

    Written from pymavlink's own layout (``ordered_fieldnames``, ``array_lengths``, ``unpacker``) the way its code
    generator writes ``pack``, with the constructor's defaults; string fields are not handled (None). A type whose
    arguments are its wire values (constructor order is wire order, no arrays, no optional fields) is packed by
    its ``unpacker`` directly, one Python call less."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    if any(t == "char" for t in cls.fieldtypes):
        return None
    if cls.fieldnames == cls.ordered_fieldnames and not any(cls.array_lengths) and not cls.__init__.__defaults__:
        return cls.unpacker.pack
    wire = ", ".join(", ".join(f"{f}[{k}]" for k in range(lengths[f])) if lengths[f] else f
                     for f in cls.ordered_fieldnames)
    ns = {"_pack": cls.unpacker.pack}
    exec(f"def pack({', '.join(cls.fieldnames)}):\n    return _pack({wire})\n", ns)  # noqa: S102 - our text only
    pack = ns["pack"]
    pack.__defaults__ = cls.__init__.__defaults__
    return pack


_PACKERS: dict[type, Optional[Callable[..., bytes]]] = {}
"""The :func:`_args_packer` of each message type sent as an :class:`Outgoing` so far."""


class Outgoing(NamedTuple):
    """A message to send as its pymavlink class and constructor arguments, for the types sent on every tick:
    :meth:`Codec.encode` packs the arguments straight into the frame, without building the pymavlink object
    (the same bytes, tested). Anything else about the message (its fields, ``get_type``) is read from the
    pymavlink object, built on demand."""

    cls: type
    args: tuple

    def get_type(self) -> str:
        return self.cls.msgname

    def message(self) -> mavlink2.MAVLink_message:
        return self.cls(*self.args)

    def __getattr__(self, name: str):
        return getattr(self.message(), name)


class _Sink:
    """pymavlink wants a file to send to; we never use MAVLink.send, only pack."""

    def write(self, _b: bytes) -> None:  # pragma: no cover - never called
        pass


class Codec:
    """MAVLink 2 encoder/decoder with explicit source ids, drop counters and optional signing.

    ``mav`` is a pymavlink ``MAVLink`` object carrying our source ids; use its ``*_encode``
    helpers to build messages and pass them to :meth:`encode`. One Codec per link: the sequence
    number, the signing link id and the stream state of a partial frame belong to one link.
    """

    def __init__(
        self,
        source_system: int,
        source_component: int,
        *,
        accept_mavlink1: bool = False,
    ) -> None:
        if not (0 <= source_system <= 255 and 0 <= source_component <= 255):
            raise ValueError(f"bad MAVLink source ids {source_system}/{source_component}: expected 0..255")
        self.mav = mavlink2.MAVLink(_Sink(), srcSystem=source_system, srcComponent=source_component)
        # decoding object: never given the key, so pymavlink does not check signatures itself
        self._rx = mavlink2.MAVLink(_Sink(), srcSystem=source_system, srcComponent=source_component)
        self.accept_mavlink1 = accept_mavlink1
        self.counters: Counter = Counts()
        self._stream_buf = bytearray()
        self._stream_skip = 0  # resync: end (in _stream_buf) of a bad frame being re-searched
        self._ext_skip: dict = {}  # the same for caller buffers (feed(buf=...)): id -> (buf, end), rare
        # signing
        self._key: Optional[bytes] = None
        self._allow_unsigned: Optional[Callable[["Codec", int], bool]] = None
        self._stream_ts: dict[tuple[int, int, int], int] = {}
        self._sign_wall = True
        self._cur_id = 0

    # ------------------------------------------------------------------ ids
    @property
    def source_system(self) -> int:
        return self.mav.srcSystem

    @property
    def source_component(self) -> int:
        return self.mav.srcComponent

    # ------------------------------------------------------------------ signing
    def setup_signing(
        self,
        key: bytes,
        sign_outgoing: bool = True,
        allow_unsigned_callback: Optional[Callable[["Codec", int], bool]] = None,
        *,
        link_id: int = 0,
        initial_timestamp: Optional[int] = None,
    ) -> None:
        """Turn on MAVLink 2 signing with a 32-byte secret.

        ``sign_outgoing``: sign every frame we encode. Incoming frames are then verified:
        badly signed or replayed frames are dropped; unsigned frames are dropped unless
        ``allow_unsigned_callback(codec, msgid)`` returns True. ``initial_timestamp`` (10 us units
        since 2015-01-01) defaults to the wall clock; pass a fixed value for reproducible bytes.
        """
        key = bytes(key)
        if len(key) != 32:
            raise ValueError(f"MAVLink signing key must be 32 bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"MAVLink signing link id must be 0..255, got {link_id}")
        self._key = key
        self._allow_unsigned = allow_unsigned_callback
        s = self.mav.signing
        s.secret_key = key
        s.link_id = link_id
        s.sign_outgoing = bool(sign_outgoing)
        self._sign_wall = initial_timestamp is None
        s.timestamp = signing_timestamp_now() if initial_timestamp is None else int(initial_timestamp)
        self._stream_ts.clear()

    def disable_signing(self) -> None:
        self._key = None
        self._allow_unsigned = None
        self.mav.signing.secret_key = None
        self.mav.signing.sign_outgoing = False

    @property
    def signing_enabled(self) -> bool:
        return self._key is not None

    def signing_counters(self) -> dict[str, int]:
        """pymavlink-style signing counters: goodsig, badsig, unsigned (accepted), reject (total)."""
        c = self.counters
        return {
            "goodsig": c["goodsig"],
            "badsig": c["sig_bad"],
            "unsigned": c["unsigned_accepted"],
            "reject": c["sig_bad"] + c["sig_replayed"] + c["sig_unsigned_rejected"],
        }

    # ------------------------------------------------------------------ encode
    def encode(self, msg: mavlink2.MAVLink_message | Outgoing) -> bytes:
        """Pack one message with our ids and the next sequence number (signed if signing is on).

        Unsigned frames take a fast path: the payload is packed by the message's own generated ``pack`` (or,
        for an :class:`Outgoing`, from its arguments without building the object), and the header,
        zero-trimming and CRC are done here in one pass (byte-identical to pymavlink's ``_pack``, tested;
        about twice as fast). Signed frames go through pymavlink unchanged.
        """
        mav = self.mav
        if type(msg) is Outgoing:  # type(): an Outgoing's own attribute lookups go through its __getattr__ hook
            cls, args = msg
            pack = _PACKERS.get(cls)
            if pack is None and cls not in _PACKERS:
                pack = _PACKERS[cls] = _args_packer(cls)
            if pack is None or mav.signing.sign_outgoing:
                msg = msg.message()
            else:
                return self._frame(cls.id, cls.crc_extra, pack(*args))
        if mav.signing.sign_outgoing:
            if self._sign_wall:
                # keep our timestamp ahead of the wall clock as the spec asks (never backwards)
                now = signing_timestamp_now()
                if now > mav.signing.timestamp:
                    mav.signing.timestamp = now
            return self._sent(msg.pack(mav))
        self._cur_id = msg._header.msgId
        msg._pack = self._fast_pack  # instance attribute: only this call of this message
        try:
            return msg.pack(mav)
        finally:
            del msg._pack

    def _sent(self, buf: bytes) -> bytes:
        """Count a frame handed out and advance the sequence number."""
        mav = self.mav
        mav.seq = (mav.seq + 1) & 0xFF
        c = self.counters
        c["tx_frames"] += 1
        c["tx_bytes"] += len(buf)
        return buf

    def _fast_pack(self, mav, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        if force_mavlink1:  # pragma: no cover - encode never asks for it
            raise ValueError("MAVLink 1 encoding is not supported")
        return self._frame(self._cur_id, crc_extra, payload)

    def _frame(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        """An unsigned MAVLink 2 frame of ``payload`` (trailing zeros trimmed) with our ids and sequence number,
        handed out (:meth:`_sent`)."""
        mav = self.mav
        p = payload.rstrip(b"\0") or payload[:1]
        body = _HDR2_STRUCT.pack(_STX2, len(p), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                                 msgid & 0xFFFF, msgid >> 16) + p
        return self._sent(body + _CRC_STRUCT.pack(_crc16(body[1:] + _CRC_EXTRA_BYTES[crc_extra])))

    # ------------------------------------------------------------------ decode
    def decode(self, datagram: bytes) -> list:
        """Decode all frames in one datagram. Never raises; every drop is counted by kind."""
        try:
            out: list = []
            self._parse(datagram, 0, out, stream=False)
            return out
        except Exception:  # pragma: no cover - defensive: the parser itself must never escape
            self.counters["malformed"] += 1
            return []

    def feed(self, chunk: bytes, buf: Optional[bytearray] = None) -> list:
        """Stream mode (TCP, serial): decode what is complete, keep a partial trailing frame.

        ``buf`` is the reassembly buffer of one byte stream (default: the codec's own); a server
        with several TCP clients passes one bytearray per connection.
        """
        own = buf is None
        if own:
            buf = self._stream_buf
            skip = self._stream_skip
        else:
            held = self._ext_skip.pop(id(buf), None)
            skip = held[1] if held is not None and held[0] is buf else 0
        try:
            buf += chunk
            out: list = []
            used, skip = self._parse(buf, 0, out, stream=True, skip_end=skip)
            del buf[:used]
            skip = max(0, skip - used)
        except Exception:  # pragma: no cover - defensive
            self.counters["malformed"] += 1
            del buf[:]
            out, skip = [], 0
        if own:
            self._stream_skip = skip
        elif skip:  # rare: waiting for a frame start inside a bad frame; kept only until it is decided
            if len(self._ext_skip) >= 64:
                self._ext_skip.clear()
            self._ext_skip[id(buf)] = (buf, skip)
        return out

    def reset_stream(self) -> None:
        del self._stream_buf[:]
        self._stream_skip = 0

    def _parse(self, data, i: int, out: list, *, stream: bool, skip_end: int = 0) -> tuple[int, int]:
        """Parse frames from data[i:]; return (index of the first unconsumed byte, resync end).

        Resynchronisation: a frame start that fails (bad CRC, bad incompat flags, unknown id, cut
        short in a datagram, refused by pymavlink) drops only its magic byte; the search for the
        next magic resumes one byte later, so good frames inside its claimed length (a noise 0xFD,
        a corrupted length byte) are still found. The failure is counted once by kind; up to the
        claimed end (``skip_end``) the bytes skipped count as ``resync_bytes`` and further false
        starts are not counted again. Frames that pass the CRC but are refused (MAVLink 1, signing)
        are consumed whole. Flags and message id are checked on the header, before waiting for the
        claimed length in stream mode.
        """
        n = len(data)
        c = self.counters
        while i < n:
            b = data[i]
            if b != _STX2 and b != _STX1:
                j = i + 1
                while j < n and data[j] != _STX2 and data[j] != _STX1:
                    j += 1
                if i < skip_end:
                    k = j if j < skip_end else skip_end
                    c["resync_bytes"] += k - i
                    i = k
                    continue
                c["garbage"] += 1
                c["garbage_bytes"] += j - i
                i = j
                continue
            kind = None
            if b == _STX2:
                if n - i < 3:
                    if stream:
                        return i, skip_end
                    kind = "truncated"
                    flen = n - i
                else:
                    if n - i >= _HDR2:  # a whole header, read in one unpack (cheaper than indexing it)
                        header = _HDR2_STRUCT.unpack_from(data, i)
                        _, plen, flags, _, _, _, _, id_low, id_high = header
                    else:
                        plen, flags, id_low = data[i + 1], data[i + 2], None
                    flen = _HDR2 + plen + 2
                    signed = flags & _IFLAG_SIGNED
                    if signed:
                        flen += _SIG_LEN
                    if flags & ~_IFLAG_SIGNED:
                        kind = "bad_incompat_flags"
                    elif id_low is not None:
                        lay = _LAYOUTS.get(id_low | (id_high << 16))
                        if lay is None:
                            kind = "unknown_id"
                    elif stream:
                        return i, skip_end
            else:
                if n - i < 2:
                    if stream:
                        return i, skip_end
                    kind = "truncated"
                    flen = n - i
                else:
                    flen = _HDR1 + data[i + 1] + 2
                    signed = 0
                    if n - i >= _HDR1:
                        if data[i + 5] not in _MAP:
                            kind = "unknown_id"
                    elif stream:
                        return i, skip_end
            if kind is None:
                if n - i < flen:
                    if stream:
                        return i, skip_end
                    kind = "truncated"
                else:
                    frame = bytearray(data[i : i + flen])
                    m = self._decode_v2(frame, lay, header[1:7], signed) if b == _STX2 else self._decode_v1(frame)
                    if m.__class__ is not str:
                        if m is not None:
                            out.append(m)
                            c["rx_frames"] += 1
                        i += flen  # a whole frame (delivered, or refused after its CRC passed): in sync
                        skip_end = 0
                        continue
                    kind = m
            # a false or broken frame start: count it (once per bad frame), drop one byte, search on
            if i >= skip_end:
                c[kind] += 1
                skip_end = i + flen
            c["resync_bytes"] += 1
            i += 1
        return i, skip_end

    def _decode_v2(self, frame: bytearray, lay: _Layout, ids: tuple, signed: int):
        """The message of a MAVLink 2 frame of the type of ``lay`` with the header ``ids`` (as for
        :func:`_message_v2`; flags and id checked by :meth:`_parse`); None if refused after its CRC passed
        (counted here); or the drop kind (a str, not counted here) of a frame that is not one (the parser
        resynchronises)."""
        # what pymavlink's decode gives (signatures are ours, checked below)
        try:
            m = _message_v2(frame, lay, ids)
        except Exception:
            self.counters["malformed"] += 1
            return None
        if m.__class__ is str or self._key is None:
            return m
        c = self.counters
        if signed:
            verdict = self._check_signature(frame)
            if verdict is not None:
                c[verdict] += 1
                return None
            c["goodsig"] += 1
            m._signed = True
            m._link_id = frame[-13]
        elif self._allow_unsigned is not None and self._safe_allow(lay.cls.id):
            c["unsigned_accepted"] += 1
        else:
            c["sig_unsigned_rejected"] += 1
            return None
        return m

    def _decode_v1(self, frame: bytearray):
        """:meth:`_decode_v2` for a MAVLink 1 frame (message id checked by :meth:`_parse`)."""
        c = self.counters
        msgid = frame[5]
        if not self._crc_ok(frame, _HDR1, frame[1], msgid):
            return "bad_crc"
        if not self.accept_mavlink1:
            c["mavlink1"] += 1
            return None
        if self._key is not None:
            if self._allow_unsigned is not None and self._safe_allow(msgid):
                c["unsigned_accepted"] += 1
            else:
                c["sig_unsigned_rejected"] += 1
                return None
        try:
            return self._rx.decode(frame)
        except Exception:
            c["malformed"] += 1
            return None

    @staticmethod
    def _crc_ok(frame: bytearray, hdr: int, plen: int, msgid: int) -> bool:
        crc = mavlink2.x25crc(frame[1 : hdr + plen])
        crc.accumulate(bytes((_MAP[msgid].crc_extra,)))
        return crc.crc == (frame[hdr + plen] | (frame[hdr + plen + 1] << 8))

    def _safe_allow(self, msgid: int) -> bool:
        try:
            return bool(self._allow_unsigned(self, msgid))  # type: ignore[misc]
        except Exception:
            return False

    def _check_signature(self, frame: bytearray) -> Optional[str]:
        """None if good (and the stream timestamp advanced), else the drop kind."""
        key = self._key
        assert key is not None
        h = hashlib.sha256()
        h.update(key)
        h.update(frame[:-6])
        if h.digest()[:6] != bytes(frame[-6:]):
            return "sig_bad"
        link_id = frame[-13]
        tlow, thigh = struct.unpack_from("<IH", frame, len(frame) - 12)
        ts = tlow | (thigh << 32)
        stream_key = (link_id, frame[5], frame[6])
        last = self._stream_ts.get(stream_key)
        if last is not None:
            if ts <= last:
                return "sig_replayed"
        else:
            ours = self.mav.signing.timestamp
            if self._sign_wall:
                ours = max(ours, signing_timestamp_now())
            if ts + _NEW_STREAM_WINDOW < ours:
                return "sig_replayed"
        self._stream_ts[stream_key] = ts
        if ts > self.mav.signing.timestamp:
            self.mav.signing.timestamp = ts
        return None
