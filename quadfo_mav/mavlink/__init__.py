"""MAVLink shell shared by the bundled SITL and the offboard client.

- :mod:`.codec`    -- :class:`Codec`: MAVLink 2 encode/decode with explicit ids, drop counters, signing
- :mod:`.link`     -- :func:`open_link`: asyncio UDP/TCP/serial links from pymavlink-style URLs
- :mod:`.tlog`     -- :class:`TlogWriter`, :func:`read_tlog`
- :mod:`.signing`  -- :func:`load_key` (key files), :func:`allow_unsigned_ids`
- :mod:`.px4`      -- PX4 custom modes, base_mode, INT32 byte-wise params, type masks, MAV_* constants
"""

from .codec import Codec, mavlink2
from .link import LinkError, Received, open_link, parse_url
from .signing import SigningKeyError, load_key
from .tlog import TlogWriter, read_tlog

__all__ = [
    "Codec",
    "mavlink2",
    "open_link",
    "parse_url",
    "Received",
    "LinkError",
    "TlogWriter",
    "read_tlog",
    "load_key",
    "SigningKeyError",
]
