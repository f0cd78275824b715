"""Serial line protocol between the host driver and the Arduino Uno firmware.

Single source of truth (see docs/protocol.md): the firmware's constants are generated from
this module (`python3 protocol.py --c-header > firmware/protocol_gen.h`, done by the firmware
Makefile) and a test compares the committed header with a fresh one. Standard library only,
so the firmware build needs no venv and no pyserial.

Frame: ``$VBS<version>,<type>,<fields...>*<CRC-8 as 2 hex digits>\\n``, printable ASCII.
The CRC-8 (polynomial 0x07, initial value 0, no reflection, the SMBus CRC) covers the bytes
between ``$`` and ``*``. Every command carries a host sequence number (0..65535) that the
firmware echoes in its ACK or NAK.
"""
from __future__ import annotations

import enum
import re
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

# --- versions and link --------------------------------------------------------------------
PROTOCOL_VERSION = 1
FIRMWARE_VERSION = "0.1.0"          # the firmware built from src/vbs_drivers/firmware
TALKER = "VBS"
BAUD_RATE = 115200                  # [bit/s] 8N1
UNO_RX_BUFFER_BYTES = 64            # HardwareSerial receive ring buffer of the Uno
COMMAND_LINE_MAX = 40               # [chars] host->Uno line, without '\n' (< 64 B RX buffer)
REPORT_LINE_MAX = 96                # [chars] Uno->host line, without '\n'
CRC8_POLY = 0x07

# --- hardware (paper Fig. 7) --------------------------------------------------------------


@dataclass(frozen=True)
class Pin:
    """An Uno pin: Arduino number and the ATmega328P port/bit behind it."""

    arduino: int
    port: str          # 'B', 'C' or 'D'
    bit: int
    role: str


PIN_PRESSURE = Pin(14, "C", 0, "A0: pressure transducer output (analogRead, eq. 8)")
PIN_FLOW = Pin(2, "D", 2, "hall flow sensor, INT0, falling edge, internal pull-up")
PIN_PUMP_PWM = Pin(5, "D", 5, "pump MOSFET driver gate, Timer0 OC0B fast PWM ~977 Hz")
PIN_PUMP_DIR = Pin(7, "D", 7, "pump routing/direction relay: HIGH = fill, LOW = drain")
PIN_FILL_VALVE = Pin(8, "B", 0, "fill (sea inlet) solenoid driver: HIGH = energised = open")
PIN_DRAIN_VALVE = Pin(9, "B", 1, "drain (outlet) solenoid driver: HIGH = energised = open")
PIN_STATUS_LED = Pin(13, "B", 5, "on-board LED: on while the failsafe holds")
PINS = (PIN_PRESSURE, PIN_FLOW, PIN_PUMP_PWM, PIN_PUMP_DIR, PIN_FILL_VALVE, PIN_DRAIN_VALVE,
        PIN_STATUS_LED)
PRESSURE_ADC_CHANNEL = 0            # A0

ADC_MAX_COUNT = 1023                # 10-bit analogRead (eq. 8)
ADC_REFERENCE_MV = 5000             # [mV] AVcc reference (eq. 9: V = 5/1023 * counts)
OVERSAMPLE = 16                     # analogRead samples averaged into one telemetry frame
PUMP_SUPPLY_MV = 14800              # [mV] battery feeding the PWM driver (4S Li-ion nominal)
PUMP_MV_MIN = 9000                  # [mV] pump voltage range of the paper (9-14 V)
PUMP_MV_MAX = 14000
PWM_TOP = 255                       # Timer0 8-bit fast PWM: duty = (OCR + 1) / 256
HW_WATCHDOG_MS = 500                # AVR hardware watchdog (firmware hang -> reset)

# --- command ranges (inclusive) -----------------------------------------------------------
SEQ_MAX = 65535
SEQ_UNKNOWN = -1                    # NAK sequence when the frame could not be trusted
TELEMETRY_PERIOD_MS_DEFAULT = 100
TELEMETRY_PERIOD_MS_MIN = 20        # 0 = streaming off
TELEMETRY_PERIOD_MS_MAX = 10000
WATCHDOG_MS_DEFAULT = 2000
WATCHDOG_MS_MIN = 200
WATCHDOG_MS_MAX = 60000
SAMPLE_COUNT_MIN = 1
SAMPLE_COUNT_MAX = 64
U32_MAX = 0xFFFFFFFF


class Reason(enum.IntEnum):
    """Why a line was refused (the firmware sends the number in its NAK)."""

    BAD_CHECKSUM = 1      # CRC-8 does not match
    UNKNOWN_TYPE = 2      # type letter is not a known (command) type
    BAD_FIELD_COUNT = 3   # wrong number of fields for the type
    OUT_OF_RANGE = 4      # a number outside its documented range
    TOO_LONG = 5          # line longer than the limit for its direction
    BAD_VERSION = 6       # $VBS<n> with n != PROTOCOL_VERSION
    BAD_FRAMING = 7       # no leading '$', no '*' + 2 hex digits at the end, non-printable
    BAD_NUMBER = 8        # a field that must be a decimal integer is not


class FrameType(str, enum.Enum):
    """The type letter after the version field."""

    # host -> Uno commands
    PUMP = "P"
    VALVES = "V"
    TELEMETRY_PERIOD = "R"
    WATCHDOG = "W"
    HEARTBEAT = "H"
    SAMPLE = "S"
    # Uno -> host reports
    BANNER = "B"
    TELEMETRY = "T"
    ACK = "A"
    NAK = "N"


COMMAND_TYPES = frozenset("PVRWHS")
REPORT_TYPES = frozenset("BTAN")
ACTUATION_TYPES = frozenset("PV")    # commands that move water


# --- frames -------------------------------------------------------------------------------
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
class Banner:
    """B,<firmware version>,<protocol version>,<MCUSR reset flags>,<supply mV>,<oversample>."""

    firmware_version: str
    protocol_version: int
    reset_flags: int
    supply_mv: int
    oversample: int

    @property
    def watchdog_reset(self) -> bool:
        return bool(self.reset_flags & MCUSR_WDRF)


MCUSR_PORF, MCUSR_EXTRF, MCUSR_BORF, MCUSR_WDRF = 1, 2, 4, 8


@dataclass(frozen=True)
class Telemetry:
    """T frame: raw values as the Uno measured them (no unit conversion)."""

    seq: int
    uno_time_ms: int
    pressure_adc_sum: int
    pressure_adc_samples: int
    flow_pulses: int
    pump_pwm: int
    pump_direction: int
    fill_valve_open: bool
    drain_valve_open: bool
    failsafe_active: bool
    rejected_commands: int

    @property
    def pressure_adc(self) -> float:
        """[counts] mean of the oversampled analogRead(A0) (eq. 8)."""
        return self.pressure_adc_sum / self.pressure_adc_samples


@dataclass(frozen=True)
class Ack:
    """A,<seq>,<command type>[,values]: P -> (pwm,), H -> (watchdog ms, period ms),
    S -> (count, sum, min, max); other commands no values."""

    seq: int
    command: str
    values: tuple[int, ...] = ()


@dataclass(frozen=True)
class Nak:
    """N,<seq or -1>,<reason code>."""

    seq: int
    reason: Reason


Command = SetPump | SetValves | SetTelemetryPeriod | SetWatchdog | Heartbeat | SampleRequest
Report = Banner | Telemetry | Ack | Nak
Frame = Command | Report
ACTUATION_FRAMES = (SetPump, SetValves)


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


# --- field tables (shared by encode and parse) --------------------------------------------
@dataclass(frozen=True)
class FieldSpec:
    name: str
    lo: int
    hi: int


_SEQ = FieldSpec("seq", 0, SEQ_MAX)
_BOOL = (0, 1)
_FIELDS: dict[str, tuple[FieldSpec, ...]] = {
    "P": (_SEQ, FieldSpec("direction", -1, 1), FieldSpec("voltage_mv", 0, PUMP_MV_MAX)),
    "V": (_SEQ, FieldSpec("fill_open", *_BOOL), FieldSpec("drain_open", *_BOOL)),
    "R": (_SEQ, FieldSpec("period_ms", 0, TELEMETRY_PERIOD_MS_MAX)),
    "W": (_SEQ, FieldSpec("timeout_ms", WATCHDOG_MS_MIN, WATCHDOG_MS_MAX)),
    "H": (_SEQ,),
    "S": (_SEQ, FieldSpec("count", SAMPLE_COUNT_MIN, SAMPLE_COUNT_MAX)),
    "T": (FieldSpec("seq", 0, U32_MAX), FieldSpec("uno_time_ms", 0, U32_MAX),
          FieldSpec("pressure_adc_sum", 0, SAMPLE_COUNT_MAX * ADC_MAX_COUNT),
          FieldSpec("pressure_adc_samples", 1, SAMPLE_COUNT_MAX),
          FieldSpec("flow_pulses", 0, U32_MAX), FieldSpec("pump_pwm", 0, PWM_TOP),
          FieldSpec("pump_direction", -1, 1), FieldSpec("fill_valve_open", *_BOOL),
          FieldSpec("drain_valve_open", *_BOOL), FieldSpec("failsafe_active", *_BOOL),
          FieldSpec("rejected_commands", 0, U32_MAX)),
    "N": (FieldSpec("seq", SEQ_UNKNOWN, SEQ_MAX), FieldSpec("reason", 1, max(Reason))),
}
# ACK values per acknowledged command type.
_ACK_VALUES: dict[str, tuple[FieldSpec, ...]] = {
    "P": (FieldSpec("pwm", 0, PWM_TOP),),
    "V": (), "R": (), "W": (),
    "H": (FieldSpec("watchdog_ms", WATCHDOG_MS_MIN, WATCHDOG_MS_MAX),
          FieldSpec("period_ms", 0, TELEMETRY_PERIOD_MS_MAX)),
    "S": (FieldSpec("count", SAMPLE_COUNT_MIN, SAMPLE_COUNT_MAX),
          FieldSpec("sum", 0, SAMPLE_COUNT_MAX * ADC_MAX_COUNT),
          FieldSpec("min", 0, ADC_MAX_COUNT), FieldSpec("max", 0, ADC_MAX_COUNT)),
}
_BANNER_VERSION_RE = re.compile(r"[0-9]+\.[0-9]+\.[0-9]+")
_NUMBER_RE = re.compile(r"-?[0-9]+")
_HEX = frozenset(b"0123456789abcdefABCDEF")
_TALKER_RE = re.compile(rb"VBS([0-9]+)")


def crc8(data: bytes) -> int:
    """CRC-8/SMBus (poly 0x07, init 0x00) over `data`; the firmware computes the same."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def frame_line(type_char: str, fields: list[int | str] | tuple[int | str, ...],
               version: int = PROTOCOL_VERSION) -> bytes:
    """Low-level: build ``$VBS<v>,<type>,<fields>*CC\\n`` with no range checks (tests use it
    to send deliberately bad commands)."""
    body = ",".join([f"{TALKER}{version}", type_char, *(str(f) for f in fields)]).encode("ascii")
    return b"$" + body + b"*" + f"{crc8(body):02X}".encode("ascii") + b"\n"


def _check(spec: FieldSpec, value: int) -> None:
    if not spec.lo <= value <= spec.hi:
        raise ValueError(f"{spec.name}={value} outside [{spec.lo}, {spec.hi}]")


def _pump_check(direction: int, voltage_mv: int) -> str:
    """'' if the pump command is consistent, else what is wrong (firmware applies the same)."""
    if direction == 0 and voltage_mv != 0:
        return f"voltage_mv={voltage_mv} with direction 0 (off needs 0)"
    if direction != 0 and not PUMP_MV_MIN <= voltage_mv <= PUMP_MV_MAX:
        return f"voltage_mv={voltage_mv} outside [{PUMP_MV_MIN}, {PUMP_MV_MAX}] while running"
    return ""


def _fields_of(frame: Frame) -> tuple[str, list[int | str]]:
    if isinstance(frame, SetPump):
        return "P", [frame.seq, frame.direction, frame.voltage_mv]
    if isinstance(frame, SetValves):
        return "V", [frame.seq, int(frame.fill_open), int(frame.drain_open)]
    if isinstance(frame, SetTelemetryPeriod):
        return "R", [frame.seq, frame.period_ms]
    if isinstance(frame, SetWatchdog):
        return "W", [frame.seq, frame.timeout_ms]
    if isinstance(frame, Heartbeat):
        return "H", [frame.seq]
    if isinstance(frame, SampleRequest):
        return "S", [frame.seq, frame.count]
    if isinstance(frame, Telemetry):
        return "T", [frame.seq, frame.uno_time_ms, frame.pressure_adc_sum,
                     frame.pressure_adc_samples, frame.flow_pulses, frame.pump_pwm,
                     frame.pump_direction, int(frame.fill_valve_open),
                     int(frame.drain_valve_open), int(frame.failsafe_active),
                     frame.rejected_commands]
    if isinstance(frame, Ack):
        return "A", [frame.seq, frame.command, *frame.values]
    if isinstance(frame, Nak):
        return "N", [frame.seq, int(frame.reason)]
    if isinstance(frame, Banner):
        return "B", [frame.firmware_version, frame.protocol_version, frame.reset_flags,
                     frame.supply_mv, frame.oversample]
    raise TypeError(f"not a protocol frame: {frame!r}")


def encode(frame: Frame) -> bytes:
    """The wire line (with '\\n') of `frame`; raises ValueError naming the field that is out
    of range, so the host never sends what the firmware would refuse."""
    type_char, fields = _fields_of(frame)
    if type_char == "A":
        specs = (_SEQ, *_ACK_VALUES.get(frame.command, ()))
        if frame.command not in _ACK_VALUES or len(frame.values) != len(specs) - 1:
            raise ValueError(f"ack of {frame.command!r} needs {len(specs) - 1} values")
        for spec, value in zip(specs, [frame.seq, *frame.values], strict=True):
            _check(spec, value)
    elif type_char == "B":
        if not _BANNER_VERSION_RE.fullmatch(frame.firmware_version):
            raise ValueError(f"firmware_version={frame.firmware_version!r} is not N.N.N")
    else:
        for spec, value in zip(_FIELDS[type_char], fields, strict=True):
            _check(spec, int(value))
    if type_char == "P" and (why := _pump_check(frame.direction, frame.voltage_mv)):
        raise ValueError(why)
    line = frame_line(type_char, fields)
    limit = COMMAND_LINE_MAX if type_char in COMMAND_TYPES else REPORT_LINE_MAX
    if len(line) - 1 > limit:
        raise ValueError(f"encoded line is {len(line) - 1} chars, limit {limit}")
    return line


def encode_pump(seq: int, direction: int, voltage_mv: int) -> bytes:
    return encode(SetPump(seq, direction, voltage_mv))


def encode_valves(seq: int, fill_open: bool, drain_open: bool) -> bytes:
    return encode(SetValves(seq, fill_open, drain_open))


def encode_telemetry_period(seq: int, period_ms: int) -> bytes:
    return encode(SetTelemetryPeriod(seq, period_ms))


def encode_watchdog(seq: int, timeout_ms: int) -> bytes:
    return encode(SetWatchdog(seq, timeout_ms))


def encode_heartbeat(seq: int) -> bytes:
    return encode(Heartbeat(seq))


def encode_sample_request(seq: int, count: int) -> bytes:
    return encode(SampleRequest(seq, count))


# --- parsing ------------------------------------------------------------------------------
def _parse(line: bytes, allowed: frozenset[str]) -> Frame | ProtocolError:
    raw = bytes(line)
    if raw.endswith(b"\n"):
        raw = raw[:-1]
    if raw.endswith(b"\r"):
        raw = raw[:-1]

    def err(reason: Reason, detail: str, seq: int = SEQ_UNKNOWN) -> ProtocolError:
        return ProtocolError(reason, detail, bytes(line), seq)

    is_command_dir = allowed == COMMAND_TYPES
    limit = COMMAND_LINE_MAX if is_command_dir else REPORT_LINE_MAX
    if len(raw) > limit:
        return err(Reason.TOO_LONG, f"{len(raw)} chars, limit {limit}")
    if any(b < 0x20 or b > 0x7E for b in raw):
        return err(Reason.BAD_FRAMING, "non-printable byte")
    if len(raw) < 4 or raw[0:1] != b"$" or raw[-3:-2] != b"*" \
            or raw[-2] not in _HEX or raw[-1] not in _HEX:
        return err(Reason.BAD_FRAMING, "expected $<body>*<2 hex digits>")
    body = raw[1:-3]
    if crc8(body) != int(raw[-2:], 16):
        return err(Reason.BAD_CHECKSUM, f"crc8 {crc8(body):02X} != {raw[-2:].decode()}")
    tokens = body.decode("ascii").split(",")
    talker = _TALKER_RE.fullmatch(tokens[0].encode())
    if talker is None:
        return err(Reason.BAD_FRAMING, f"talker {tokens[0]!r} is not VBS<version>")
    if int(talker.group(1)) != PROTOCOL_VERSION:
        return err(Reason.BAD_VERSION, f"version {talker.group(1)} != {PROTOCOL_VERSION}")
    if len(tokens) < 2 or len(tokens[1]) != 1 or tokens[1] not in allowed:
        return err(Reason.UNKNOWN_TYPE, f"type {tokens[1] if len(tokens) > 1 else ''!r}")
    kind, args = tokens[1], tokens[2:]
    seq = SEQ_UNKNOWN
    if kind in COMMAND_TYPES and args and _NUMBER_RE.fullmatch(args[0]) \
            and 0 <= int(args[0]) <= SEQ_MAX:
        seq = int(args[0])

    if kind == "B":
        if len(args) != 5:
            return err(Reason.BAD_FIELD_COUNT, f"banner has {len(args)} fields, needs 5")
        if not _BANNER_VERSION_RE.fullmatch(args[0]):
            return err(Reason.BAD_NUMBER, f"firmware version {args[0]!r}")
        specs: tuple[FieldSpec, ...] = (FieldSpec("protocol_version", 0, SEQ_MAX),
                                        FieldSpec("reset_flags", 0, 255),
                                        FieldSpec("supply_mv", 0, SEQ_MAX),
                                        FieldSpec("oversample", 1, SAMPLE_COUNT_MAX))
        numbers = _numbers(args[1:], specs, err)
        if isinstance(numbers, ProtocolError):
            return numbers
        return Banner(args[0], *numbers)
    if kind == "A":
        if len(args) < 2 or args[1] not in _ACK_VALUES:
            return err(Reason.BAD_FIELD_COUNT if len(args) < 2 else Reason.UNKNOWN_TYPE,
                       "ack needs <seq>,<command type>")
        specs = (_SEQ, *_ACK_VALUES[args[1]])
        if len(args) - 1 != len(specs):
            return err(Reason.BAD_FIELD_COUNT,
                       f"ack of {args[1]} has {len(args) - 2} values, needs {len(specs) - 1}")
        numbers = _numbers([args[0], *args[2:]], specs, err)
        if isinstance(numbers, ProtocolError):
            return numbers
        return Ack(numbers[0], args[1], tuple(numbers[1:]))

    specs = _FIELDS[kind]
    if len(args) != len(specs):
        return err(Reason.BAD_FIELD_COUNT,
                   f"{kind} has {len(args)} fields, needs {len(specs)}", seq)
    numbers = _numbers(args, specs, err, seq)
    if isinstance(numbers, ProtocolError):
        return numbers
    if kind == "P":
        why = _pump_check(numbers[1], numbers[2])
        return err(Reason.OUT_OF_RANGE, why, seq) if why else SetPump(*numbers)
    if kind == "V":
        return SetValves(numbers[0], bool(numbers[1]), bool(numbers[2]))
    if kind == "R":
        if 0 < numbers[1] < TELEMETRY_PERIOD_MS_MIN:
            return err(Reason.OUT_OF_RANGE, f"period_ms={numbers[1]} below "
                       f"{TELEMETRY_PERIOD_MS_MIN} (0 = off)", seq)
        return SetTelemetryPeriod(*numbers)
    if kind == "W":
        return SetWatchdog(*numbers)
    if kind == "H":
        return Heartbeat(*numbers)
    if kind == "S":
        return SampleRequest(*numbers)
    if kind == "T":
        t = Telemetry(*numbers[:7], *(bool(v) for v in numbers[7:10]), numbers[10])
        if t.pressure_adc_sum > t.pressure_adc_samples * ADC_MAX_COUNT:
            return err(Reason.OUT_OF_RANGE, f"pressure_adc_sum={t.pressure_adc_sum} > "
                       f"{t.pressure_adc_samples} x {ADC_MAX_COUNT}")
        return t
    return Nak(numbers[0], Reason(numbers[1]))  # kind == "N"


def _numbers(tokens: list[str], specs: tuple[FieldSpec, ...],
             err: Callable[..., ProtocolError], seq: int = SEQ_UNKNOWN
             ) -> list[int] | ProtocolError:
    values = []
    for token, spec in zip(tokens, specs, strict=True):
        if not _NUMBER_RE.fullmatch(token):
            return err(Reason.BAD_NUMBER, f"{spec.name}={token!r} is not an integer", seq)
        value = int(token)
        if not spec.lo <= value <= spec.hi:
            return err(Reason.OUT_OF_RANGE,
                       f"{spec.name}={value} outside [{spec.lo}, {spec.hi}]", seq)
        values.append(value)
    return values


def parse_line(line: bytes) -> Frame | ProtocolError:
    """Parse one line of either direction. Never raises: garbage gives a ProtocolError."""
    try:
        return _parse(line, COMMAND_TYPES | REPORT_TYPES)
    except Exception as exc:  # noqa: BLE001 - the contract is "never raises"
        return ProtocolError(Reason.BAD_FRAMING, f"unparseable ({exc!r})", bytes(line))


def parse_command(line: bytes) -> Command | ProtocolError:
    """Parse a host->Uno line exactly as the firmware does (commands only, 40-char limit).
    The error's `reason` and `seq` are what the firmware puts in its NAK."""
    try:
        return _parse(line, COMMAND_TYPES)  # type: ignore[return-value]
    except Exception as exc:  # noqa: BLE001
        return ProtocolError(Reason.BAD_FRAMING, f"unparseable ({exc!r})", bytes(line))


class LineAssembler:
    """Splits a byte stream into lines (without '\\n'). A line longer than `max_len` is
    dropped up to its newline and returned as `None` so the caller can count it."""

    def __init__(self, max_len: int = REPORT_LINE_MAX):
        if max_len < 1:
            raise ValueError(f"max_len={max_len} must be >= 1")
        self.max_len = max_len
        self._buf = bytearray()
        self._overlong = False
        self.overlong_lines = 0

    def feed(self, data: bytes) -> list[bytes | None]:
        out: list[bytes | None] = []
        data = bytes(data)
        start = 0
        while True:
            nl = data.find(b"\n", start)
            part = data[start:] if nl < 0 else data[start:nl]
            if not self._overlong:
                self._buf += part
                if len(self._buf) > self.max_len:
                    self._overlong = True
                    self._buf.clear()
            if nl < 0:
                return out
            if self._overlong:
                self.overlong_lines += 1
                out.append(None)
            else:
                out.append(bytes(self._buf))
            self._buf.clear()
            self._overlong = False
            start = nl + 1


class FrameReader:
    """LineAssembler + parse_line: bytes in, frames or ProtocolErrors out."""

    def __init__(self, max_len: int = REPORT_LINE_MAX):
        self.assembler = LineAssembler(max_len)

    def feed(self, data: bytes) -> list[Frame | ProtocolError]:
        out: list[Frame | ProtocolError] = []
        for line in self.assembler.feed(data):
            if line is None:
                out.append(ProtocolError(Reason.TOO_LONG,
                                         f"line over {self.assembler.max_len} chars"))
            elif line.strip():
                out.append(parse_line(line))
        return out


# --- conversions the firmware applies (mirrored for tests and the driver) -----------------
def pump_pwm_for_mv(voltage_mv: int, supply_mv: int = PUMP_SUPPLY_MV) -> int:
    """Timer0 compare value the firmware writes for a pump voltage: average pin voltage
    duty * V_supply with duty = (OCR + 1) / 256 (fast PWM), rounded to the nearest step."""
    if voltage_mv <= 0:
        return 0
    steps = (voltage_mv * (PWM_TOP + 1) + supply_mv // 2) // supply_mv   # = duty * 256
    return max(0, min(PWM_TOP, steps - 1))


def pump_duty_for_pwm(pwm: int) -> float:
    """Duty on the pump pin for analogWrite(pwm) on Timer0 fast PWM (0 and 255 are the
    constant LOW/HIGH that the Arduino core writes)."""
    if pwm <= 0:
        return 0.0
    if pwm >= PWM_TOP:
        return 1.0
    return (pwm + 1) / (PWM_TOP + 1)


def pump_voltage_for_pwm(pwm: int, supply_mv: int = PUMP_SUPPLY_MV) -> float:
    """[V] average pump voltage for a compare value (PWM driver into the pump)."""
    return pump_duty_for_pwm(pwm) * supply_mv / 1000.0


def adc_counts_for_voltage(voltage_v: float) -> float:
    """Ideal counts for a sensor voltage, inverse of eq. 9 (V = 5/1023 * counts)."""
    return voltage_v * ADC_MAX_COUNT * 1000.0 / ADC_REFERENCE_MV


# --- request/response link over any byte port ---------------------------------------------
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

    def next_seq(self) -> int:
        return self._next_seq()


# --- C header for the firmware (and the harness) ------------------------------------------
def c_header() -> str:
    """protocol_gen.h: every constant the firmware and harness share with this module."""
    lines = [
        "/* Generated from src/vbs_drivers/vbs_drivers/protocol.py -- do not edit.",
        " * Regenerate: python3 src/vbs_drivers/vbs_drivers/protocol.py --c-header */",
        "#ifndef VBS_PROTOCOL_GEN_H", "#define VBS_PROTOCOL_GEN_H", "",
        f"#define VBS_PROTOCOL_VERSION {PROTOCOL_VERSION}",
        f'#define VBS_FIRMWARE_VERSION "{FIRMWARE_VERSION}"',
        f'#define VBS_TALKER "{TALKER}"',
        f"#define VBS_BAUD_RATE {BAUD_RATE}UL",
        f"#define VBS_COMMAND_LINE_MAX {COMMAND_LINE_MAX}",
        f"#define VBS_REPORT_LINE_MAX {REPORT_LINE_MAX}",
        f"#define VBS_CRC8_POLY 0x{CRC8_POLY:02X}", "",
    ]
    for pin, name in ((PIN_FLOW, "FLOW"), (PIN_PUMP_PWM, "PUMP_PWM"), (PIN_PUMP_DIR, "PUMP_DIR"),
                      (PIN_FILL_VALVE, "FILL_VALVE"), (PIN_DRAIN_VALVE, "DRAIN_VALVE"),
                      (PIN_STATUS_LED, "STATUS_LED"), (PIN_PRESSURE, "PRESSURE")):
        lines += [f"#define VBS_PIN_{name} {pin.arduino}      /* {pin.role} */",
                  f"#define VBS_PIN_{name}_PORT '{pin.port}'",
                  f"#define VBS_PIN_{name}_BIT {pin.bit}"]
    lines += [
        f"#define VBS_PRESSURE_ADC_CHANNEL {PRESSURE_ADC_CHANNEL}", "",
        f"#define VBS_ADC_MAX_COUNT {ADC_MAX_COUNT}",
        f"#define VBS_ADC_REFERENCE_MV {ADC_REFERENCE_MV}",
        f"#define VBS_OVERSAMPLE {OVERSAMPLE}",
        f"#define VBS_PUMP_SUPPLY_MV {PUMP_SUPPLY_MV}UL",
        f"#define VBS_PUMP_MV_MIN {PUMP_MV_MIN}",
        f"#define VBS_PUMP_MV_MAX {PUMP_MV_MAX}",
        f"#define VBS_PWM_TOP {PWM_TOP}",
        f"#define VBS_HW_WATCHDOG_MS {HW_WATCHDOG_MS}", "",
        f"#define VBS_SEQ_MAX {SEQ_MAX}UL",
        f"#define VBS_SEQ_UNKNOWN ({SEQ_UNKNOWN})",
        f"#define VBS_TELEMETRY_PERIOD_MS_DEFAULT {TELEMETRY_PERIOD_MS_DEFAULT}",
        f"#define VBS_TELEMETRY_PERIOD_MS_MIN {TELEMETRY_PERIOD_MS_MIN}",
        f"#define VBS_TELEMETRY_PERIOD_MS_MAX {TELEMETRY_PERIOD_MS_MAX}",
        f"#define VBS_WATCHDOG_MS_DEFAULT {WATCHDOG_MS_DEFAULT}",
        f"#define VBS_WATCHDOG_MS_MIN {WATCHDOG_MS_MIN}",
        f"#define VBS_WATCHDOG_MS_MAX {WATCHDOG_MS_MAX}",
        f"#define VBS_SAMPLE_COUNT_MIN {SAMPLE_COUNT_MIN}",
        f"#define VBS_SAMPLE_COUNT_MAX {SAMPLE_COUNT_MAX}", "",
    ]
    lines += [f"#define VBS_REASON_{r.name} {int(r)}" for r in Reason]
    lines += [""]
    lines += [f"#define VBS_TYPE_{t.name} '{t.value}'" for t in FrameType]
    lines += ["", "#endif /* VBS_PROTOCOL_GEN_H */", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1:] == ["--c-header"]:
        sys.stdout.write(c_header())
    else:
        sys.exit("usage: protocol.py --c-header   (prints firmware/protocol_gen.h)")
