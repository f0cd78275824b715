"""The serial line protocol between the host and the Uno firmware: its constants and tables.

One definition for both sides (docs/protocol.md): the firmware's copy is generated from this
module and `vbs_uno.board` (`vbs_uno.c_header`, run by the firmware Makefile) and a test
compares the committed header with a fresh one.

Frame: ``$VBS<version>,<type>,<fields...>*<CRC-8 as 2 hex digits>\\n``, printable ASCII.
The CRC-8 (polynomial 0x07, initial value 0, no reflection, the SMBus CRC) covers the bytes
between ``$`` and ``*``. Every command carries a host sequence number (0..65535) that the
firmware echoes in its ACK or NAK. Frames are `vbs_uno.frames`, the codec `vbs_uno.codec`.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from vbs_uno.board import ADC_MAX_COUNT, PUMP_MV_MAX, PUMP_MV_MIN, PWM_TOP

# --- versions and link --------------------------------------------------------------------
PROTOCOL_VERSION = 3                # 3: the drop weight (D command, T field, guard release)
FIRMWARE_VERSION = "0.3.0"          # the firmware built from src/vbs_uno/firmware
TALKER = "VBS"
BAUD_RATE = 115200                  # [bit/s] 8N1
COMMAND_LINE_MAX = 40               # [chars] host->Uno line, without '\n' (< 64 B RX buffer)
REPORT_LINE_MAX = 96                # [chars] Uno->host line, without '\n'
CRC8_POLY = 0x07


def crc8(data: bytes) -> int:
    """CRC-8/SMBus (poly 0x07, init 0x00) over `data`; the firmware computes the same."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ CRC8_POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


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
I32_MIN, I32_MAX = -0x80000000, 0x7FFFFFFF
PULSE_MS_MIN = 1
PULSE_MS_MAX = 5000                 # [ms] longest timed pulse (O, U)
VALVE_SETTLE_MS = 50                # [ms] valve open before / after the pump of a pump pulse,
                                    # and before the pump of an autonomous drain
GUARD_SAMPLE_MS = 100               # [ms] the depth guard takes a 16x reading at least this often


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
    REFUSED = 9           # valid, but the firmware's guard refuses it: a fill while its own
                          # reading is at/below the fill floor; any P/V/O/U during GUARD_DRAIN


class Autonomy(enum.IntEnum):
    """What the firmware does on its own (telemetry `autonomy`, UnoTelemetry.autonomy_state)."""

    HOST = 0              # host commands in force
    LINK_LOSS_DRAIN = 1   # no valid command for the watchdog time: pump drains to the surface
    GUARD_DRAIN = 2       # own reading past critical: pump drains whatever the host says
    SAFE_HOLD = 3         # an autonomous drain ended (surfaced, or dry): pump off, valves closed


class DropWeight(enum.IntEnum):
    """The drop weight's latch (telemetry `drop`, D's ACK): attached, or why it was
    released. Irreversible: once released it stays released until the board resets (the
    weight is gone then anyway)."""

    ATTACHED = 0
    HOST = 1              # the host's D command
    DEPTH = 2             # own reading past the guard's release level (persistence filtered)
    GUARD_DRAIN = 3       # GUARD_DRAIN ran release_drain_ms and the reading is not shallower
                          # than where it started


class GuardLevel(enum.IntEnum):
    """The depth guard's level (persistence filtered), telemetry `guard`."""

    OK = 0
    WARNING = 1
    CRITICAL = 2


class PulseState(enum.IntEnum):
    """The timed pulse running (telemetry `pulse`)."""

    NONE = 0
    VALVE = 1             # O: one valve open for its ms, pump off
    PUMP = 2              # U: valve open, settle, pump for its ms, settle, valve closed


class FrameType(str, enum.Enum):
    """The type letter after the version field."""

    # host -> Uno commands
    PUMP = "P"
    VALVES = "V"
    TELEMETRY_PERIOD = "R"
    WATCHDOG = "W"
    HEARTBEAT = "H"
    SAMPLE = "S"
    VALVE_PULSE = "O"
    PUMP_PULSE = "U"
    GUARD_CONFIG = "G"
    DROP_WEIGHT = "D"
    # Uno -> host reports
    BANNER = "B"
    TELEMETRY = "T"
    ACK = "A"
    NAK = "N"


COMMAND_TYPES = frozenset("PVRWHSOUGD")
ACTUATION_TYPES = frozenset("PVOU")    # refused while GUARD_DRAIN runs
REPORT_TYPES = frozenset("BTAN")


# --- field tables (shared by encode and parse) --------------------------------------------
@dataclass(frozen=True)
class FieldSpec:
    name: str
    lo: int
    hi: int


SEQ_FIELD = FieldSpec("seq", 0, SEQ_MAX)
_BOOL = (0, 1)
_PULSE_DIRECTION = FieldSpec("direction", -1, 1)    # 0 refused: a pulse has a direction
_PULSE_MS = FieldSpec("ms", PULSE_MS_MIN, PULSE_MS_MAX)
# The fields of each type, in wire order (ACK and banner have their own tables below).
FIELDS: dict[str, tuple[FieldSpec, ...]] = {
    "P": (SEQ_FIELD, FieldSpec("direction", -1, 1), FieldSpec("voltage_mv", 0, PUMP_MV_MAX)),
    "V": (SEQ_FIELD, FieldSpec("fill_open", *_BOOL), FieldSpec("drain_open", *_BOOL)),
    "R": (SEQ_FIELD, FieldSpec("period_ms", 0, TELEMETRY_PERIOD_MS_MAX)),
    "W": (SEQ_FIELD, FieldSpec("timeout_ms", WATCHDOG_MS_MIN, WATCHDOG_MS_MAX)),
    "H": (SEQ_FIELD,),
    "S": (SEQ_FIELD, FieldSpec("count", SAMPLE_COUNT_MIN, SAMPLE_COUNT_MAX)),
    "O": (SEQ_FIELD, _PULSE_DIRECTION, _PULSE_MS),
    "U": (SEQ_FIELD, _PULSE_DIRECTION, FieldSpec("voltage_mv", PUMP_MV_MIN, PUMP_MV_MAX),
          _PULSE_MS),
    "G": (SEQ_FIELD,),
    "D": (SEQ_FIELD,),
    "T": (FieldSpec("seq", 0, U32_MAX), FieldSpec("uno_time_ms", 0, U32_MAX),
          FieldSpec("pressure_adc_sum", 0, SAMPLE_COUNT_MAX * ADC_MAX_COUNT),
          FieldSpec("pressure_adc_samples", 1, SAMPLE_COUNT_MAX),
          FieldSpec("flow_pulses", 0, U32_MAX),
          FieldSpec("net_flow_pulses", I32_MIN, I32_MAX), FieldSpec("pump_pwm", 0, PWM_TOP),
          FieldSpec("pump_direction", -1, 1), FieldSpec("fill_valve_open", *_BOOL),
          FieldSpec("drain_valve_open", *_BOOL), FieldSpec("autonomy", 0, max(Autonomy)),
          FieldSpec("guard", 0, max(GuardLevel)), FieldSpec("pulse", 0, max(PulseState)),
          FieldSpec("rejected_commands", 0, U32_MAX),
          FieldSpec("drop_weight", 0, max(DropWeight))),
    "N": (FieldSpec("seq", SEQ_UNKNOWN, SEQ_MAX), FieldSpec("reason", 1, max(Reason))),
}
# The guard configuration (vbs_uno.guard.GuardConfig) in wire order: the G ACK's values
# before its CRC, and the bytes the CRC covers (comma-joined decimals).
GUARD_PERSIST_MS_MIN, GUARD_PERSIST_MS_MAX = 100, 60000
GUARD_DRY_MS_MIN, GUARD_DRY_MS_MAX = 500, 60000
GUARD_RELEASE_DRAIN_MS_MIN, GUARD_RELEASE_DRAIN_MS_MAX = 1000, 600000
GUARD_FIELDS = (FieldSpec("warn_counts", 0, ADC_MAX_COUNT),
                FieldSpec("critical_counts", 0, ADC_MAX_COUNT),
                FieldSpec("fill_floor_counts", 0, ADC_MAX_COUNT),
                FieldSpec("surface_counts", 0, ADC_MAX_COUNT),
                FieldSpec("persist_ms", GUARD_PERSIST_MS_MIN, GUARD_PERSIST_MS_MAX),
                FieldSpec("dry_ms", GUARD_DRY_MS_MIN, GUARD_DRY_MS_MAX),
                FieldSpec("release_counts", 0, ADC_MAX_COUNT),
                FieldSpec("release_drain_ms", GUARD_RELEASE_DRAIN_MS_MIN,
                          GUARD_RELEASE_DRAIN_MS_MAX))
# ACK values per acknowledged command type.
ACK_VALUES: dict[str, tuple[FieldSpec, ...]] = {
    "P": (FieldSpec("pwm", 0, PWM_TOP),),
    "V": (), "R": (), "W": (),
    "H": (FieldSpec("watchdog_ms", WATCHDOG_MS_MIN, WATCHDOG_MS_MAX),
          FieldSpec("period_ms", 0, TELEMETRY_PERIOD_MS_MAX)),
    "S": (FieldSpec("count", SAMPLE_COUNT_MIN, SAMPLE_COUNT_MAX),
          FieldSpec("sum", 0, SAMPLE_COUNT_MAX * ADC_MAX_COUNT),
          FieldSpec("min", 0, ADC_MAX_COUNT), FieldSpec("max", 0, ADC_MAX_COUNT)),
    "O": (),
    "U": (FieldSpec("pwm", 0, PWM_TOP),),
    "G": GUARD_FIELDS + (FieldSpec("crc", 0, 255),),
    "D": (FieldSpec("drop_weight", 1, max(DropWeight)),),
}
# The banner's numbers after its N.N.N firmware version.
BANNER_FIELDS = (FieldSpec("protocol_version", 0, SEQ_MAX), FieldSpec("reset_flags", 0, 255),
                 FieldSpec("supply_mv", 0, SEQ_MAX), FieldSpec("oversample", 1, SAMPLE_COUNT_MAX),
                 FieldSpec("guard_crc", 0, 255))
