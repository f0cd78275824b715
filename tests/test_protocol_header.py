"""The firmware's constants come from protocol.py: the committed protocol_gen.h must be what
protocol.c_header() generates now, and the firmware must use its constants, not literals."""
from __future__ import annotations

import re

from vbs_drivers.emulator import FIRMWARE_DIR, HARNESS_DIR

from vbs_drivers import protocol as p


def test_committed_header_matches_protocol_py():
    committed = (FIRMWARE_DIR / "protocol_gen.h").read_text()
    assert committed == p.c_header(), (
        "firmware/protocol_gen.h is stale: run "
        "python3 src/vbs_drivers/vbs_drivers/protocol.py --c-header > "
        "src/vbs_drivers/firmware/protocol_gen.h")


def test_header_defines_every_reason_and_frame_type_with_protocol_values():
    header = p.c_header()
    for reason in p.Reason:
        assert re.search(rf"#define VBS_REASON_{reason.name} {int(reason)}\b", header)
    for kind in p.FrameType:
        assert f"#define VBS_TYPE_{kind.name} '{kind.value}'" in header


def test_firmware_sources_use_generated_pins_not_literals():
    sources = [FIRMWARE_DIR / "vbs_firmware.ino", FIRMWARE_DIR / "vbs_command.h",
               HARNESS_DIR / "vbs_harness.c"]
    for path in sources:
        text = path.read_text()
        assert '#include "protocol_gen.h"' in text, path
        # pinMode/digitalWrite/analogWrite/attachInterrupt take a VBS_PIN_* name
        for call in re.findall(r"\b(?:pinMode|digitalWrite|analogWrite)\(([^,]+),", text):
            assert call.strip().startswith("VBS_PIN_"), f"{path.name}: literal pin {call}"
