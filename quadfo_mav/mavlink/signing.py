"""MAVLink 2 signing keys.

``load_key(path) -> bytes`` reads a 32-byte secret from a key file holding either the 32 raw bytes
or 64 hexadecimal characters (surrounding whitespace allowed). The file must not be readable or
writable by group or others (``chmod 600 FILE``); anything else raises :class:`SigningKeyError`
(a ``ValueError``) with one clear line naming the file.

``allow_unsigned_ids(*msgids)`` builds an ``allow_unsigned_callback`` for
:meth:`quadfo_mav.mavlink.codec.Codec.setup_signing` that lets only the listed message ids through
unsigned (e.g. ``RADIO_STATUS`` from a radio modem that cannot sign). With no ids, nothing unsigned
is accepted, which is what the SITL does when a key is given.
"""

from __future__ import annotations

import os
import stat
import string

__all__ = ["SigningKeyError", "load_key", "allow_unsigned_ids", "KEY_LEN"]

KEY_LEN = 32
_HEX = set(string.hexdigits)


class SigningKeyError(ValueError):
    """A signing key file that must not be used (missing, wrong permissions, wrong size)."""


def load_key(path: str | os.PathLike) -> bytes:
    """Return the 32-byte signing secret stored in ``path`` (raw, or 64 hex characters)."""
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise SigningKeyError(f"signing key file '{p}' does not exist") from None
    except OSError as e:
        raise SigningKeyError(f"signing key file '{p}' cannot be read: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"signing key file '{p}' is not a regular file")
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise SigningKeyError(
            f"signing key file '{p}' is accessible by group/others (mode {mode:04o}); run: chmod 600 '{p}'"
        )
    try:
        with open(p, "rb") as f:
            data = f.read(4096)
            # the size is reported from the open file, not the capped read (nor the stat above, a
            # file may be replaced in between)
            size = max(len(data), os.fstat(f.fileno()).st_size)
    except OSError as e:
        raise SigningKeyError(f"signing key file '{p}' cannot be read: {e.strerror}") from None
    if len(data) == KEY_LEN:
        return bytes(data)
    text = data.strip()
    if len(text) == 2 * KEY_LEN and all(chr(ch) in _HEX for ch in text):
        return bytes.fromhex(text.decode("ascii"))
    raise SigningKeyError(
        f"signing key file '{p}' must hold exactly 32 raw bytes or 64 hex characters, got {size} bytes"
    )


def allow_unsigned_ids(*msgids: int):
    """An ``allow_unsigned_callback`` accepting only the given message ids unsigned."""
    allowed = frozenset(int(m) for m in msgids)

    def _allow(_codec, msgid: int) -> bool:
        return msgid in allowed

    return _allow
