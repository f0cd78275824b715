"""The firmware's constants come from vbs_uno (board, protocol): the committed protocol_gen.h
must be what vbs_uno.c_header generates now (also when run as a file by the system python3,
as the firmware Makefile does), and the firmware must use its constants, not literals."""
from __future__ import annotations

import re
import shutil
import subprocess

from vbs_sim.profile import DEFAULT_PROFILE, load_profile
from vbs_sim.uno_guard import guard_config, header_text
from vbs_uno.simavr import FIRMWARE_DIR, HARNESS_DIR

from vbs_uno import c_header, protocol


def test_committed_header_matches_the_generator():
    committed = (FIRMWARE_DIR / "protocol_gen.h").read_text()
    assert committed == c_header.generate(), (
        "firmware/protocol_gen.h is stale: run "
        "python3 src/vbs_uno/vbs_uno/c_header.py > src/vbs_uno/firmware/protocol_gen.h")


def test_committed_guard_header_is_the_default_profiles():
    committed = (FIRMWARE_DIR / c_header.GUARD_HEADER_NAME).read_text()
    assert committed == header_text(load_profile(DEFAULT_PROFILE)), (
        "firmware/guard_gen.h is stale: run `make -C src/vbs_uno/firmware "
        "GUARD_PROFILE=standalone_vbs` (or python -m vbs_sim.uno_guard --header)")
    guard = guard_config(load_profile(DEFAULT_PROFILE))
    for name, value in zip(("WARN_COUNTS", "CRITICAL_COUNTS", "FILL_FLOOR_COUNTS",
                            "SURFACE_COUNTS", "PERSIST_MS", "DRY_MS", "RELEASE_COUNTS",
                            "RELEASE_DRAIN_MS"), guard.wire_values(),
                           strict=True):
        assert f"#define VBS_GUARD_{name} {value}" in committed


def test_generator_runs_as_a_file_without_the_venv(tmp_path):
    """The Makefile's call: `python3 ../vbs_uno/c_header.py`, no venv, nothing installed."""
    python3 = shutil.which("python3", path="/usr/local/bin:/usr/bin:/bin")
    assert python3, "a system python3"
    out = subprocess.run([python3, str(FIRMWARE_DIR.parent / "vbs_uno" / "c_header.py")],
                         cwd=tmp_path, env={"PATH": "/usr/bin:/bin"}, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout == c_header.generate()


def test_header_defines_every_reason_and_frame_type_with_protocol_values():
    header = c_header.generate()
    for reason in protocol.Reason:
        assert re.search(rf"#define VBS_REASON_{reason.name} {int(reason)}\b", header)
    for kind in protocol.FrameType:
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
