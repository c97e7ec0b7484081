"""Fault injection for the emulator: the ``--fault`` spec and its seeded random streams.

A spec is a comma-separated list of items, for example
``corrupt=0.01,drop-sip=0.05,delay-ms=30,disconnect-after=5,stall-after=8,already-open,
reset-after=12,estop-after=3``. Parsing is pure and gives a frozen :class:`FaultSpec`; a bad item
raises :class:`FaultSpecError` naming the item and what is wrong with it.

Semantics (what :mod:`sim.server` does with each item; all times are simulated seconds):

* ``corrupt=P``: every outgoing byte is, with probability P, XORed with a random non-zero mask
  (all robot->client bytes, sync replies included). The client must drop the bad frames (§8).
* ``drop-sip=P``: every SIP (and the ENCODER packet that rides with it) is dropped with
  probability P.
* ``delay-ms=D``: every SIP is sent D ms after it was built (its contents are the state at build
  time); other replies (SYNC, CONFIG) are not delayed.
* ``disconnect-after=S``, ``stall-after=S``, ``reset-after=S``, ``estop-after=S`` are one-shot
  events on a process-wide fault clock that starts at the first OPEN a client sends. An event
  whose time comes while no session is open fires as soon as the next session opens.

  * disconnect: the server asks the I/O layer to drop the link (TCP close; on a pty the
    session ends and the emulator goes back to the sync state). The next client is served
    normally.
  * stall: the robot goes silent: no SIP or reply of any kind, the drive stops, incoming bytes
    are read and ignored, but the link stays open. The stall lasts until the client disconnects
    (or ``stall-for=S`` seconds, if given); the next session is normal.
  * reset: a 0xFF packet (microcontroller reset, §5.3) is sent, then the robot is back in the
    sync state with motors disabled; the link stays open.
  * estop: the e-stop button is pressed: FLAGS bit 5 set, drive stopped, motion commands
    ignored. It is released ``estop-clear-after=C`` seconds later if given, else when the
    client disconnects; after release the motors are disabled and need ENABLE 1 again.

* ``already-open``: at start-up the robot is still open from a previous session and streams
  0x32 SIPs to the first client as soon as it connects, answering nothing else until it gets a
  CLOSE (what ARIA's connect expects, §2.2); then it is in the sync state as usual.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, fields

__all__ = ["FaultSpec", "FaultSpecError", "FaultRandom", "parse_fault_spec"]


class FaultSpecError(ValueError):
    """A ``--fault`` spec that cannot be parsed; the message names the bad item."""


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """Which faults to inject. The default (all off) is a well-behaved robot."""

    corrupt: float = 0.0
    drop_sip: float = 0.0
    delay_ms: float = 0.0
    disconnect_after_s: float | None = None
    stall_after_s: float | None = None
    stall_for_s: float | None = None
    already_open: bool = False
    reset_after_s: float | None = None
    estop_after_s: float | None = None
    estop_clear_after_s: float | None = None

    @property
    def active(self) -> bool:
        """True if any fault is switched on."""
        return self != FaultSpec()

    def describe(self) -> str:
        """The spec in its canonical text form (parses back to an equal spec)."""
        parts: list[str] = []
        for f in fields(self):
            value = getattr(self, f.name)
            default = f.default
            if value == default:
                continue
            key = _FIELD_TO_KEY[f.name]
            if isinstance(value, bool):
                parts.append(key)
            else:
                parts.append(f"{key}={value:g}")
        return ",".join(parts)


# spec key -> (field name, kind); kind: "prob" in [0, 1], "time" >= 0 seconds, "ms" >= 0, "flag"
_KEYS: dict[str, tuple[str, str]] = {
    "corrupt": ("corrupt", "prob"),
    "drop-sip": ("drop_sip", "prob"),
    "delay-ms": ("delay_ms", "ms"),
    "disconnect-after": ("disconnect_after_s", "time"),
    "stall-after": ("stall_after_s", "time"),
    "stall-for": ("stall_for_s", "time"),
    "already-open": ("already_open", "flag"),
    "reset-after": ("reset_after_s", "time"),
    "estop-after": ("estop_after_s", "time"),
    "estop-clear-after": ("estop_clear_after_s", "time"),
}
_FIELD_TO_KEY = {name: key for key, (name, _kind) in _KEYS.items()}


def parse_fault_spec(text: str) -> FaultSpec:
    """Parse a ``--fault`` spec; an empty string gives no faults.

    Raises:
        FaultSpecError: naming the item that is unknown, repeated, missing its value, not a
            number, or out of range.
    """
    values: dict[str, float | bool] = {}
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        key, sep, value_text = item.partition("=")
        key = key.strip()
        value_text = value_text.strip()
        if key not in _KEYS:
            known = ", ".join(sorted(_KEYS))
            raise FaultSpecError(f"fault item {item!r}: unknown fault {key!r} (known: {known})")
        name, kind = _KEYS[key]
        if name in values:
            raise FaultSpecError(f"fault item {item!r}: {key!r} given twice")
        if kind == "flag":
            if sep:
                raise FaultSpecError(f"fault item {item!r}: {key!r} takes no value")
            values[name] = True
            continue
        if not sep or not value_text:
            raise FaultSpecError(f"fault item {item!r}: {key!r} needs a value, e.g. {key}=1")
        try:
            number = float(value_text)
        except ValueError:
            raise FaultSpecError(
                f"fault item {item!r}: value {value_text!r} is not a number"
            ) from None
        if number != number or number in (float("inf"), float("-inf")):
            raise FaultSpecError(f"fault item {item!r}: value must be finite")
        if kind == "prob" and not 0.0 <= number <= 1.0:
            raise FaultSpecError(f"fault item {item!r}: {key} is a fraction in [0, 1]")
        if kind in ("time", "ms") and number < 0.0:
            raise FaultSpecError(f"fault item {item!r}: {key} must be >= 0")
        values[name] = number
    if "stall_for_s" in values and "stall_after_s" not in values:
        raise FaultSpecError("fault item 'stall-for': needs stall-after as well")
    if "estop_clear_after_s" in values and "estop_after_s" not in values:
        raise FaultSpecError("fault item 'estop-clear-after': needs estop-after as well")
    return FaultSpec(**values)  # type: ignore[arg-type]


class FaultRandom:
    """Seeded random streams, one per fault kind, so that switching one fault on or off does not
    change the draws of another (deterministic for a given ``--seed``)."""

    __slots__ = ("_corrupt", "_drop")

    def __init__(self, seed: int) -> None:
        # String seeds are hashed with SHA-512 by random.seed: stable across runs and processes.
        self._corrupt = random.Random(f"pioneer-sim:{seed}:corrupt")
        self._drop = random.Random(f"pioneer-sim:{seed}:drop-sip")

    def corrupt(self, data: bytes, fraction: float) -> bytes:
        """Return *data* with each byte XORed, with probability *fraction*, by a non-zero mask."""
        if fraction <= 0.0 or not data:
            return data
        out = bytearray(data)
        rng = self._corrupt
        for i in range(len(out)):
            if rng.random() < fraction:
                out[i] ^= rng.randrange(1, 256)
        return bytes(out)

    def drop(self, fraction: float) -> bool:
        """Draw whether to drop the next SIP."""
        return fraction > 0.0 and self._drop.random() < fraction
