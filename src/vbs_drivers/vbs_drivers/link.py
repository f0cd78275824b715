"""Host side of the Uno link: the threaded request/response protocol over any byte port.

`UnoLink` waits for the firmware's ready banner, keeps exactly one command in flight and
hands the telemetry on; the frames and their codec are `vbs_uno` (docs/protocol.md).
"""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from vbs_uno.board import UNO_RX_BUFFER_BYTES
from vbs_uno.codec import FrameReader, encode
from vbs_uno.frames import (
    Ack,
    Banner,
    Command,
    DropWeightRelease,
    Frame,
    GuardRequest,
    Heartbeat,
    Nak,
    ProtocolError,
    PumpPulse,
    SampleRequest,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig
from vbs_uno.protocol import PROTOCOL_VERSION, SEQ_MAX, DropWeight, Reason


class BytePort(Protocol):
    """What UnoLink needs of a port: pyserial's Serial (with a read timeout) fits."""

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int | None: ...


class CommandRejected(Exception):
    def __init__(self, command: Command, nak: Nak):
        super().__init__(f"firmware refused {command!r}: {nak.reason.name}")
        self.command, self.nak = command, nak


class CommandTimeout(TimeoutError):
    pass


@dataclass
class LinkStats:
    telemetry: int = 0
    errors: int = 0                  # lines that did not parse (noise, CRC, ...)
    naks: int = 0
    stale_acks: int = 0              # ACK/NAK of a command we had given up on
    timeouts: int = 0
    banners: int = 0
    last_error: ProtocolError | None = None
    reasons: dict[str, int] = field(default_factory=dict)


class UnoLink:
    """Host side of the link: waits for the banner, keeps exactly one command in flight
    (so the Uno's 64-byte RX buffer can never overflow: a command is <= 41 bytes), and
    hands telemetry to `on_telemetry` or the `telemetry` deque (newest last)."""

    def __init__(self, port: BytePort, *, on_telemetry: Callable[[Telemetry], None] | None = None,
                 telemetry_backlog: int = 256, clock: Callable[[], float] = time.monotonic):
        self.port = port
        self.reader = FrameReader()
        self.on_telemetry = on_telemetry
        self.telemetry: deque[Telemetry] = deque(maxlen=telemetry_backlog)
        self.banner: Banner | None = None
        self.stats = LinkStats()
        self._clock = clock
        self._seq = 0
        self._lock = threading.Lock()      # one command in flight
        self._inbox: deque[Frame] = deque()

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % (SEQ_MAX + 1)
        return self._seq

    def _fill(self) -> None:
        """One read from the port; parsed frames go to the inbox (and telemetry/banner to
        their own slots as well)."""
        data = self.port.read(256)
        for item in self.reader.feed(data or b""):
            if isinstance(item, ProtocolError):
                self.stats.errors += 1
                self.stats.last_error = item
                self.stats.reasons[item.reason.name] = self.stats.reasons.get(
                    item.reason.name, 0) + 1
                continue
            if isinstance(item, Telemetry):
                self.stats.telemetry += 1
                self.telemetry.append(item)
                if self.on_telemetry is not None:
                    self.on_telemetry(item)
            elif isinstance(item, Banner):
                self.stats.banners += 1
                self.banner = item
            self._inbox.append(item)

    def poll(self) -> list[Frame]:
        """Read what the port has (one read call); return every frame not yet consumed."""
        self._fill()
        frames = list(self._inbox)
        self._inbox.clear()
        return frames

    def _next(self, deadline: float) -> Frame | None:
        while not self._inbox:
            if self._clock() >= deadline:
                return None
            self._fill()
        return self._inbox.popleft()

    def wait_for_banner(self, timeout_s: float = 5.0) -> Banner:
        """Block until the firmware's ready banner (sent at every reset) arrives; frames
        before it are dropped."""
        deadline = self._clock() + timeout_s
        while (frame := self._next(deadline)) is not None:
            if isinstance(frame, Banner):
                if frame.protocol_version != PROTOCOL_VERSION:
                    raise ProtocolError(Reason.BAD_VERSION,
                                        f"firmware speaks protocol {frame.protocol_version}")
                return frame
        raise CommandTimeout(f"no ready banner within {timeout_s} s")

    def wait_for_telemetry(self, timeout_s: float = 2.0,
                           predicate: Callable[[Telemetry], bool] = lambda t: True) -> Telemetry:
        """The next unconsumed telemetry frame that satisfies predicate. Right after a
        request() returns, that is the first frame sent after the command took effect."""
        deadline = self._clock() + timeout_s
        while (frame := self._next(deadline)) is not None:
            if isinstance(frame, Telemetry) and predicate(frame):
                return frame
        raise CommandTimeout(f"no matching telemetry within {timeout_s} s")

    def _await_reply(self, deadline: float, seq: int | None) -> Ack | Nak | None:
        # frames before the reply are consumed (telemetry is still recorded); those after
        # it stay in the inbox
        while (frame := self._next(deadline)) is not None:
            if isinstance(frame, Ack | Nak):
                if seq is None or frame.seq == seq:
                    return frame
                self.stats.stale_acks += 1
        return None

    def request(self, command: Command, timeout_s: float = 0.5) -> Ack:
        """Send one command and wait for its ACK (raises CommandRejected on NAK,
        CommandTimeout if neither arrives). Thread-safe; never two in flight."""
        line = encode(command)
        with self._lock:
            self.port.write(line)
            reply = self._await_reply(self._clock() + timeout_s, command.seq)
            if reply is None:
                self.stats.timeouts += 1
                raise CommandTimeout(f"no ACK for {command!r} within {timeout_s} s")
            if isinstance(reply, Nak):
                self.stats.naks += 1
                raise CommandRejected(command, reply)
            return reply

    def send_raw(self, line: bytes, timeout_s: float = 0.5) -> Ack | Nak:
        """Send a pre-built line (tests of the firmware's refusals) and return the first
        ACK or NAK; same one-in-flight rule."""
        if len(line) > UNO_RX_BUFFER_BYTES:
            raise ValueError(f"{len(line)} bytes would overflow the Uno's RX buffer")
        with self._lock:
            self.port.write(line)
            reply = self._await_reply(self._clock() + timeout_s, None)
            if reply is None:
                self.stats.timeouts += 1
                raise CommandTimeout(f"no ACK/NAK for {line!r} within {timeout_s} s")
            return reply

    # convenience commands (each assigns the next sequence number)
    def set_pump(self, direction: int, voltage_mv: int, timeout_s: float = 0.5) -> Ack:
        return self.request(SetPump(self._next_seq(), direction, voltage_mv), timeout_s)

    def set_valves(self, fill_open: bool, drain_open: bool, timeout_s: float = 0.5) -> Ack:
        return self.request(SetValves(self._next_seq(), fill_open, drain_open), timeout_s)

    def set_telemetry_period(self, period_ms: int, timeout_s: float = 0.5) -> Ack:
        return self.request(SetTelemetryPeriod(self._next_seq(), period_ms), timeout_s)

    def set_watchdog(self, timeout_ms: int, timeout_s: float = 0.5) -> Ack:
        return self.request(SetWatchdog(self._next_seq(), timeout_ms), timeout_s)

    def heartbeat(self, timeout_s: float = 0.5) -> Ack:
        return self.request(Heartbeat(self._next_seq()), timeout_s)

    def sample(self, count: int, timeout_s: float = 0.5) -> Ack:
        return self.request(SampleRequest(self._next_seq(), count), timeout_s)

    def valve_pulse(self, direction: int, ms: int, timeout_s: float = 0.5) -> Ack:
        """O: the direction's valve (+1 fill, -1 drain) open for ms, pump off."""
        return self.request(ValvePulse(self._next_seq(), direction, ms), timeout_s)

    def pump_pulse(self, direction: int, voltage_mv: int, ms: int,
                   timeout_s: float = 0.5) -> Ack:
        """U: valve open, settle, pump ms at voltage_mv, settle, valve closed."""
        return self.request(PumpPulse(self._next_seq(), direction, voltage_mv, ms), timeout_s)

    def release_drop_weight(self, timeout_s: float = 0.5) -> DropWeight:
        """D: release the drop weight (irreversible); the latch's state from the ACK."""
        return DropWeight(self.request(DropWeightRelease(self._next_seq()), timeout_s).values[0])

    def guard_config(self, timeout_s: float = 0.5) -> GuardConfig:
        """G: the firmware's guard configuration; ProtocolError if its CRC does not match
        its values (a corrupted or inconsistent firmware)."""
        ack = self.request(GuardRequest(self._next_seq()), timeout_s)
        config = GuardConfig.from_wire(ack.values[:-1])
        if config.crc() != ack.values[-1]:
            raise ProtocolError(Reason.BAD_CHECKSUM,
                                f"guard values {config.wire_text()!r} have CRC "
                                f"{config.crc():02X}, the firmware says {ack.values[-1]:02X}")
        return config

    def next_seq(self) -> int:
        return self._next_seq()
