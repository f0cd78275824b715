"""Generators of the firmware's headers: firmware/protocol_gen.h (every constant the firmware
and the harness share with vbs_uno.board and vbs_uno.protocol) and firmware/guard_gen.h (a
vehicle's depth guard, `guard_header`, written by `python -m vbs_sim.uno_guard --header`).

    python3 src/vbs_uno/vbs_uno/c_header.py > src/vbs_uno/firmware/protocol_gen.h

The firmware Makefile runs it with the system python3 (no venv, no install): standard
library only, and importable as a file path (see the bottom of this module).
tests/test_protocol_header.py checks that the committed header is what it generates.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

if __name__ == "__main__" and not __package__:
    # run as a file (the firmware Makefile): make the package `vbs_uno` importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from vbs_uno.board import (  # noqa: E402 - after the path set-up above
    ADC_MAX_COUNT,
    ADC_REFERENCE_MV,
    HW_WATCHDOG_MS,
    OVERSAMPLE,
    PIN_DRAIN_VALVE,
    PIN_DROP_WEIGHT,
    PIN_FILL_VALVE,
    PIN_FLOW,
    PIN_PRESSURE,
    PIN_PUMP_DIR,
    PIN_PUMP_PWM,
    PIN_STATUS_LED,
    PRESSURE_ADC_CHANNEL,
    PUMP_MV_MAX,
    PUMP_MV_MIN,
    PUMP_SUPPLY_MV,
    PWM_TOP,
)
from vbs_uno.protocol import (  # noqa: E402
    BAUD_RATE,
    COMMAND_LINE_MAX,
    CRC8_POLY,
    FIRMWARE_VERSION,
    GUARD_SAMPLE_MS,
    PROTOCOL_VERSION,
    PULSE_MS_MAX,
    PULSE_MS_MIN,
    REPORT_LINE_MAX,
    SAMPLE_COUNT_MAX,
    SAMPLE_COUNT_MIN,
    SEQ_MAX,
    SEQ_UNKNOWN,
    TALKER,
    TELEMETRY_PERIOD_MS_DEFAULT,
    TELEMETRY_PERIOD_MS_MAX,
    TELEMETRY_PERIOD_MS_MIN,
    VALVE_SETTLE_MS,
    WATCHDOG_MS_DEFAULT,
    WATCHDOG_MS_MAX,
    WATCHDOG_MS_MIN,
    Autonomy,
    DropWeight,
    FrameType,
    GuardLevel,
    PulseState,
    Reason,
)

if TYPE_CHECKING:
    from vbs_uno.guard import GuardConfig

GENERATOR = "src/vbs_uno/vbs_uno/c_header.py"


def generate() -> str:
    """The text of protocol_gen.h."""
    lines = [
        f"/* Generated from {GENERATOR} -- do not edit.",
        f" * Regenerate: python3 {GENERATOR} */",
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
                      (PIN_STATUS_LED, "STATUS_LED"), (PIN_DROP_WEIGHT, "DROP_WEIGHT"),
                      (PIN_PRESSURE, "PRESSURE")):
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
        f"#define VBS_SAMPLE_COUNT_MAX {SAMPLE_COUNT_MAX}",
        f"#define VBS_PULSE_MS_MIN {PULSE_MS_MIN}",
        f"#define VBS_PULSE_MS_MAX {PULSE_MS_MAX}",
        f"#define VBS_VALVE_SETTLE_MS {VALVE_SETTLE_MS}",
        f"#define VBS_GUARD_SAMPLE_MS {GUARD_SAMPLE_MS}", "",
    ]
    lines += [f"#define VBS_REASON_{r.name} {int(r)}" for r in Reason]
    lines += [""]
    lines += [f"#define VBS_AUTONOMY_{a.name} {int(a)}" for a in Autonomy]
    lines += [f"#define VBS_GUARD_{g.name} {int(g)}" for g in GuardLevel]
    lines += [f"#define VBS_PULSE_{p.name} {int(p)}" for p in PulseState]
    lines += [f"#define VBS_DROP_{d.name} {int(d)}" for d in DropWeight]
    lines += [""]
    lines += [f"#define VBS_TYPE_{t.name} '{t.value}'" for t in FrameType]
    lines += ["", "#endif /* VBS_PROTOCOL_GEN_H */", ""]
    return "\n".join(lines)


GUARD_HEADER_NAME = "guard_gen.h"


def guard_header(config: GuardConfig, source: str, comments: dict[str, str] | None = None
                 ) -> str:
    """The text of firmware/guard_gen.h for `config`; `source` names where it came from (the
    profile), `comments` adds a line per level (e.g. the depth it stands for)."""
    comments = comments or {}
    lines = [
        f"/* Generated by `python -m vbs_sim.uno_guard --header {source}` -- do not edit.",
        " * The firmware's depth guard (vbs_uno.guard.GuardConfig): build configuration.",
        " * Counts: 10-bit ADC mean of the 16x A0 reading (deeper = more counts). */",
        "#ifndef VBS_GUARD_GEN_H", "#define VBS_GUARD_GEN_H", "",
        f'#define VBS_GUARD_SOURCE "{source}"',
    ]
    for name, value in zip(("WARN_COUNTS", "CRITICAL_COUNTS", "FILL_FLOOR_COUNTS",
                            "SURFACE_COUNTS", "PERSIST_MS", "DRY_MS", "RELEASE_COUNTS",
                            "RELEASE_DRAIN_MS"), config.wire_values(),
                           strict=True):
        note = comments.get(name.lower(), "")
        lines.append(f"#define VBS_GUARD_{name} {value}" + (f"   /* {note} */" if note else ""))
    lines += [f"/* CRC-8 of \"{config.wire_text().decode()}\": 0x{config.crc():02X} (the "
              "firmware computes it at boot) */", "", "#endif /* VBS_GUARD_GEN_H */", ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if argv:
        print(f"usage: python3 {GENERATOR}   (prints firmware/protocol_gen.h)", file=sys.stderr)
        return 2
    sys.stdout.write(generate())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
