"""Encode and parse the Uno line protocol: frames <-> wire lines, and a byte stream -> frames.

`encode` refuses (ValueError naming the field) what the firmware would refuse, so the host
never sends it; `parse_line` / `parse_command` never raise: garbage gives a `ProtocolError`
whose reason and seq are what the firmware puts in its NAK (the firmware checks in the same
order, firmware/vbs_command.c).
"""
from __future__ import annotations

import re
from collections.abc import Callable

from vbs_uno.board import ADC_MAX_COUNT, PUMP_MV_MAX, PUMP_MV_MIN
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
from vbs_uno.protocol import (
    ACK_VALUES,
    BANNER_FIELDS,
    COMMAND_LINE_MAX,
    COMMAND_TYPES,
    FIELDS,
    PROTOCOL_VERSION,
    REPORT_LINE_MAX,
    REPORT_TYPES,
    SEQ_FIELD,
    SEQ_MAX,
    SEQ_UNKNOWN,
    TALKER,
    TELEMETRY_PERIOD_MS_MIN,
    FieldSpec,
    Reason,
    crc8,
)

_BANNER_VERSION_RE = re.compile(r"[0-9]+\.[0-9]+\.[0-9]+")
_NUMBER_RE = re.compile(r"-?[0-9]+")
_HEX = frozenset(b"0123456789abcdefABCDEF")
_TALKER_RE = re.compile(rb"VBS([0-9]+)")


# --- encoding -----------------------------------------------------------------------------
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


def wire_fields(frame: Frame) -> tuple[str, list[int | str]]:
    """(type letter, the fields in wire order) of a frame, without range checks."""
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
    if isinstance(frame, ValvePulse):
        return "O", [frame.seq, frame.direction, frame.ms]
    if isinstance(frame, PumpPulse):
        return "U", [frame.seq, frame.direction, frame.voltage_mv, frame.ms]
    if isinstance(frame, GuardRequest):
        return "G", [frame.seq]
    if isinstance(frame, DropWeightRelease):
        return "D", [frame.seq]
    if isinstance(frame, Telemetry):
        return "T", [frame.seq, frame.uno_time_ms, frame.pressure_adc_sum,
                     frame.pressure_adc_samples, frame.flow_pulses, frame.net_flow_pulses,
                     frame.pump_pwm, frame.pump_direction, int(frame.fill_valve_open),
                     int(frame.drain_valve_open), frame.autonomy, frame.guard, frame.pulse,
                     frame.rejected_commands, frame.drop_weight]
    if isinstance(frame, Ack):
        return "A", [frame.seq, frame.command, *frame.values]
    if isinstance(frame, Nak):
        return "N", [frame.seq, int(frame.reason)]
    if isinstance(frame, Banner):
        return "B", [frame.firmware_version, frame.protocol_version, frame.reset_flags,
                     frame.supply_mv, frame.oversample, frame.guard_crc]
    raise TypeError(f"not a protocol frame: {frame!r}")


def encode(frame: Frame) -> bytes:
    """The wire line (with '\\n') of `frame`; raises ValueError naming the field that is out
    of range, so the host never sends what the firmware would refuse."""
    type_char, fields = wire_fields(frame)
    if type_char == "A":
        specs = (SEQ_FIELD, *ACK_VALUES.get(frame.command, ()))
        if frame.command not in ACK_VALUES or len(frame.values) != len(specs) - 1:
            raise ValueError(f"ack of {frame.command!r} needs {len(specs) - 1} values")
        for spec, value in zip(specs, [frame.seq, *frame.values], strict=True):
            _check(spec, value)
    elif type_char == "B":
        if not _BANNER_VERSION_RE.fullmatch(frame.firmware_version):
            raise ValueError(f"firmware_version={frame.firmware_version!r} is not N.N.N")
        for spec, value in zip(BANNER_FIELDS, fields[1:], strict=True):
            _check(spec, int(value))
    else:
        for spec, value in zip(FIELDS[type_char], fields, strict=True):
            _check(spec, int(value))
    if type_char == "P" and (why := _pump_check(frame.direction, frame.voltage_mv)):
        raise ValueError(why)
    if type_char in "OU" and frame.direction == 0:
        raise ValueError("direction=0: a pulse fills (+1) or drains (-1)")
    line = frame_line(type_char, fields)
    limit = COMMAND_LINE_MAX if type_char in COMMAND_TYPES else REPORT_LINE_MAX
    if len(line) - 1 > limit:
        raise ValueError(f"encoded line is {len(line) - 1} chars, limit {limit}")
    return line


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
        if len(args) != 1 + len(BANNER_FIELDS):
            return err(Reason.BAD_FIELD_COUNT,
                       f"banner has {len(args)} fields, needs {1 + len(BANNER_FIELDS)}")
        if not _BANNER_VERSION_RE.fullmatch(args[0]):
            return err(Reason.BAD_NUMBER, f"firmware version {args[0]!r}")
        numbers = _numbers(args[1:], BANNER_FIELDS, err)
        if isinstance(numbers, ProtocolError):
            return numbers
        return Banner(args[0], *numbers)
    if kind == "A":
        if len(args) < 2 or args[1] not in ACK_VALUES:
            return err(Reason.BAD_FIELD_COUNT if len(args) < 2 else Reason.UNKNOWN_TYPE,
                       "ack needs <seq>,<command type>")
        specs = (SEQ_FIELD, *ACK_VALUES[args[1]])
        if len(args) - 1 != len(specs):
            return err(Reason.BAD_FIELD_COUNT,
                       f"ack of {args[1]} has {len(args) - 2} values, needs {len(specs) - 1}")
        numbers = _numbers([args[0], *args[2:]], specs, err)
        if isinstance(numbers, ProtocolError):
            return numbers
        return Ack(numbers[0], args[1], tuple(numbers[1:]))

    specs = FIELDS[kind]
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
    if kind in "OU" and numbers[1] == 0:
        return err(Reason.OUT_OF_RANGE, "direction=0: a pulse fills (+1) or drains (-1)", seq)
    if kind == "O":
        return ValvePulse(*numbers)
    if kind == "U":
        return PumpPulse(*numbers)
    if kind == "G":
        return GuardRequest(*numbers)
    if kind == "D":
        return DropWeightRelease(*numbers)
    if kind == "T":
        t = Telemetry(*numbers[:8], bool(numbers[8]), bool(numbers[9]), *numbers[10:])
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
    except Exception as exc:  # the contract is "never raises"
        return ProtocolError(Reason.BAD_FRAMING, f"unparseable ({exc!r})", bytes(line))


def parse_command(line: bytes) -> Command | ProtocolError:
    """Parse a host->Uno line exactly as the firmware does (commands only, 40-char limit).
    The error's `reason` and `seq` are what the firmware puts in its NAK."""
    try:
        return _parse(line, COMMAND_TYPES)  # type: ignore[return-value]
    except Exception as exc:  # the contract is "never raises"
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
