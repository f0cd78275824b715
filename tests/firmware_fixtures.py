"""Fixtures for the tests that compile the Uno firmware and run it in simavr.

`avr_build` (session) installs the toolchain with scripts/setup_avr.sh (quiet and quick when
it is there already, so a fresh machine passes) and builds firmware + harness once.
`uno` starts a fresh simavr board per test, connected and past its banner, and always stops
it.
Import both into a test module: `from firmware_fixtures import avr_build, uno  # noqa: F401`.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from vbs_drivers.link import UnoLink

from vbs_uno import simavr

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def avr_build() -> tuple[Path, Path]:
    result = subprocess.run([str(ROOT / "scripts" / "setup_avr.sh")], capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, f"setup_avr.sh failed:\n{result.stdout}{result.stderr}"
    return simavr.build()


@pytest.fixture
def uno(avr_build, tmp_path):
    """(SimavrBoard, UnoLink) at wall-time speed, booted, banner received."""
    emu = simavr.SimavrBoard(build_first=False, log_path=tmp_path / "harness.log")
    emu.start()
    try:
        link = UnoLink(emu.open_serial_and_boot())
        link.wait_for_banner(3.0)
        yield emu, link
    finally:
        emu.stop()
