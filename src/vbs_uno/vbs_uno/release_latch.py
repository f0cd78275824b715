"""The twin of the firmware's drop-weight release (firmware/vbs_firmware.ino, "drop weight").

The release output (`vbs_uno.board.PIN_DROP_WEIGHT`) is a latch: once set it stays set (the
weight is gone; nothing, and no command, clears it). Three ways to set it:

- the host's D command (`protocol.DropWeight.HOST`);
- the firmware alone, at a guard reading (every GUARD_SAMPLE_MS and with every T frame):
  - ``DEPTH``: the reading has been at or past the guard's ``release_counts`` (the release
    depth) for ``persist_ms``, whatever the autonomy state;
  - ``GUARD_DRAIN``: GUARD_DRAIN has been in force at every reading since a reference reading
    (the first one taken in GUARD_DRAIN) at least ``release_drain_ms`` ago, and this reading
    is not shallower than the reference (the pump drains past critical and the vehicle does
    not rise: a dead drain path, or the sea floods faster than the pump drains).

`FirmwareModel` calls `reading` from its guard reading (with the autonomy state the firmware
has then) and `command` for a D frame. Standard library only.
"""
from __future__ import annotations

from vbs_uno.guard import GuardConfig
from vbs_uno.protocol import DropWeight


class ReleaseLatch:
    def __init__(self, guard: GuardConfig):
        self.guard = guard
        self.state = DropWeight.ATTACHED
        self.released_ms: int | None = None
        self._deep_since_ms: int | None = None        # reading past release_counts since
        self._ref: tuple[int, int, int] | None = None  # GUARD_DRAIN reference (ms, sum, n)

    @property
    def released(self) -> bool:
        return self.state != DropWeight.ATTACHED

    def _release(self, why: DropWeight, now_ms: int) -> None:
        if not self.released:
            self.state, self.released_ms = DropWeight(why), now_ms

    def command(self, now_ms: int) -> DropWeight:
        """The host's D: release (if still attached); the state for the ACK."""
        self._release(DropWeight.HOST, now_ms)
        return self.state

    def reading(self, total: int, n: int, now_ms: int, guard_draining: bool) -> None:
        """One guard reading (n conversions summing to total) at now_ms; `guard_draining`:
        the firmware is in GUARD_DRAIN now."""
        g = self.guard
        if total >= g.release_counts * n:
            if self._deep_since_ms is None:
                self._deep_since_ms = now_ms
        else:
            self._deep_since_ms = None
        if not guard_draining:
            self._ref = None
        elif self._ref is None:
            self._ref = (now_ms, total, n)
        if self.released:
            return
        if self._deep_since_ms is not None and now_ms - self._deep_since_ms >= g.persist_ms:
            self._release(DropWeight.DEPTH, now_ms)
        elif self._ref is not None:
            ref_ms, ref_total, ref_n = self._ref
            if now_ms - ref_ms >= g.release_drain_ms and total * ref_n >= ref_total * n:
                self._release(DropWeight.GUARD_DRAIN, now_ms)
