"""The frames of the Uno line protocol as dataclasses (vbs_uno.protocol has their fields'
ranges, vbs_uno.codec turns them into lines and back)."""
from __future__ import annotations

from dataclasses import dataclass

from vbs_uno.board import MCUSR_WDRF
from vbs_uno.protocol import REPORT_LINE_MAX, SEQ_UNKNOWN, Autonomy, Reason


# --- host -> Uno commands -------------------------------------------------------------------
@dataclass(frozen=True)
class SetPump:
    """P,<seq>,<direction -1|0|1>,<voltage mV: 0 if off, else 9000..14000>."""

    seq: int
    direction: int
    voltage_mv: int


@dataclass(frozen=True)
class SetValves:
    """V,<seq>,<fill 0|1>,<drain 0|1> (1 = energised = open)."""

    seq: int
    fill_open: bool
    drain_open: bool


@dataclass(frozen=True)
class SetTelemetryPeriod:
    """R,<seq>,<period ms: 0 = off, else 20..10000>."""

    seq: int
    period_ms: int


@dataclass(frozen=True)
class SetWatchdog:
    """W,<seq>,<failsafe timeout ms 200..60000>."""

    seq: int
    timeout_ms: int


@dataclass(frozen=True)
class Heartbeat:
    """H,<seq>: keeps the firmware watchdog fed; the ACK reports the configuration."""

    seq: int


@dataclass(frozen=True)
class SampleRequest:
    """S,<seq>,<count 1..64>: raw A0 samples for calibration, returned in the ACK."""

    seq: int
    count: int


@dataclass(frozen=True)
class ValvePulse:
    """O,<seq>,<direction -1|1>,<ms 1..5000>: pump off, the direction's valve open (fill for
    +1, drain for -1; the other closed) for ms, then closed."""

    seq: int
    direction: int
    ms: int


@dataclass(frozen=True)
class PumpPulse:
    """U,<seq>,<direction -1|1>,<voltage mV 9000..14000>,<ms 1..5000>: the direction's valve
    open (other closed), VALVE_SETTLE_MS, pump on for ms, pump off, VALVE_SETTLE_MS, valve
    closed."""

    seq: int
    direction: int
    voltage_mv: int
    ms: int


@dataclass(frozen=True)
class GuardRequest:
    """G,<seq>: the ACK carries the guard configuration and its CRC-8."""

    seq: int


@dataclass(frozen=True)
class DropWeightRelease:
    """D,<seq>: release the drop weight (irreversible; the ACK carries protocol.DropWeight,
    the latch's state: HOST, or the autonomous reason if it had already let go). Accepted in
    every autonomy state, never REFUSED; a repeat is acknowledged and changes nothing."""

    seq: int


# --- Uno -> host reports --------------------------------------------------------------------
@dataclass(frozen=True)
class Banner:
    """B,<firmware version>,<protocol version>,<MCUSR reset flags>,<supply mV>,<oversample>,
    <guard CRC-8>."""

    firmware_version: str
    protocol_version: int
    reset_flags: int
    supply_mv: int
    oversample: int
    guard_crc: int

    @property
    def watchdog_reset(self) -> bool:
        return bool(self.reset_flags & MCUSR_WDRF)


@dataclass(frozen=True)
class Telemetry:
    """T frame: raw values as the Uno measured them (no unit conversion)."""

    seq: int
    uno_time_ms: int
    pressure_adc_sum: int
    pressure_adc_samples: int
    flow_pulses: int               # u32 total, both directions
    net_flow_pulses: int           # i32: + while the fill path/pump fills, - while draining
    pump_pwm: int
    pump_direction: int
    fill_valve_open: bool
    drain_valve_open: bool
    autonomy: int                  # protocol.Autonomy
    guard: int                     # protocol.GuardLevel
    pulse: int                     # protocol.PulseState
    rejected_commands: int
    drop_weight: int = 0           # protocol.DropWeight (protocol 3)

    @property
    def failsafe_active(self) -> bool:
        """The firmware acts on its own (any autonomy state but HOST)."""
        return self.autonomy != Autonomy.HOST

    @property
    def pressure_adc(self) -> float:
        """[counts] mean of the oversampled analogRead(A0) (eq. 8)."""
        return self.pressure_adc_sum / self.pressure_adc_samples


@dataclass(frozen=True)
class Ack:
    """A,<seq>,<command type>[,values]: P and U -> (pwm,), H -> (watchdog ms, period ms),
    S -> (count, sum, min, max), G -> (the guard configuration..., its CRC), D -> (the drop
    weight's state,); other commands no values."""

    seq: int
    command: str
    values: tuple[int, ...] = ()


@dataclass(frozen=True)
class Nak:
    """N,<seq or -1>,<reason code>."""

    seq: int
    reason: Reason


Command = (SetPump | SetValves | SetTelemetryPeriod | SetWatchdog | Heartbeat | SampleRequest
           | ValvePulse | PumpPulse | GuardRequest | DropWeightRelease)
Report = Banner | Telemetry | Ack | Nak
Frame = Command | Report
ACTUATION_FRAMES = (SetPump, SetValves, ValvePulse, PumpPulse)   # the commands that move water


@dataclass
class ProtocolError(Exception):
    """A line that is not a valid frame. Returned (not raised) by the parsers; also raised
    by the link helpers. `seq` is the command's sequence number when it could be trusted."""

    reason: Reason
    detail: str
    line: bytes = b""
    seq: int = SEQ_UNKNOWN

    def __str__(self) -> str:
        return f"{self.reason.name}: {self.detail} (line {self.line[:REPORT_LINE_MAX]!r})"
