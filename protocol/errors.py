"""Errors of the protocol library, split by who is at fault (the h11 way).

* :class:`LocalProtocolError`: the caller asked for something the protocol cannot express
  (an argument out of range, a string too long, an unknown argument type).  It is also a
  :class:`ValueError`, so generic argument handlers catch it.
* :class:`RemoteProtocolError`: bytes received from the peer do not form a valid packet of the
  type they claim (for example a SIP body shorter than its fixed part).  The streaming decoder
  never raises it: it counts rejected bytes instead (see ``protocol.decoder``).
"""

from __future__ import annotations

__all__ = ["LocalProtocolError", "ProtocolError", "RemoteProtocolError"]


class ProtocolError(Exception):
    """Base class of every error this package raises on purpose."""


class LocalProtocolError(ProtocolError, ValueError):
    """The caller passed something the P2OS protocol cannot encode."""


class RemoteProtocolError(ProtocolError, ValueError):
    """The peer sent bytes that do not decode as the packet they claim to be."""
