"""Fixtures for the tests that compile the Uno firmware and run it in simavr.

`avr_build` (session) installs the toolchain with scripts/setup_avr.sh (quiet and quick when
it is there already, so a fresh machine passes) and builds firmware + harness once.
`uno` starts a fresh simavr board per test, connected and past its banner, and always stops
it; `lockstep` the same board driven in lockstep (`Lockstep`: exact simulated time).
Import them into a test module (`avr_build = firmware_fixtures.avr_build`, ...).
"""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from vbs_drivers.link import UnoLink
from vbs_uno.codec import FrameReader, encode
from vbs_uno.frames import Ack, Banner, Nak, Telemetry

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


class Lockstep:
    """A SimavrBoard driven in lockstep (`SimavrBoard.step`): the firmware runs exactly the
    simulated milliseconds asked for, as fast as the host can, and the test reads its serial
    output in between. Deterministic timing for the autonomy, guard and pulse tests."""

    def __init__(self, board: simavr.SimavrBoard):
        self.board = board
        self.port = board.open_serial(0.0)
        self.reader = FrameReader()
        self.t_ms = 0.0
        self.pins = None
        self.frames: list = []          # every frame received, in order
        self.telemetry: list[Telemetry] = []
        self.replies: list[Ack | Nak] = []
        self.banner: Banner | None = None

    def _read(self) -> None:
        while data := self.port.read(4096):
            for frame in self.reader.feed(data):
                self.frames.append(frame)
                if isinstance(frame, Telemetry):
                    self.telemetry.append(frame)
                elif isinstance(frame, Ack | Nak):
                    self.replies.append(frame)
                elif isinstance(frame, Banner):
                    self.banner = frame

    def step(self, ms: float):
        self.pins = self.board.step(ms)
        self.t_ms = self.pins.t_ms
        self._read()
        return self.pins

    def run(self, ms: float, chunk_ms: float = 100.0, on_step=None):
        """Run `ms` in chunks; on_step(self) after each (e.g. to move the inputs)."""
        end = self.t_ms + ms
        while self.t_ms < end - 1e-6:
            self.step(min(chunk_ms, end - self.t_ms))
            if on_step is not None:
                on_step(self)
        return self.pins

    def send(self, line_or_frame, timeout_ms: float = 50.0) -> Ack | Nak:
        """Write a command and step 1 ms at a time until its reply."""
        line = line_or_frame if isinstance(line_or_frame, bytes) else encode(line_or_frame)
        seen = len(self.replies)
        self.port.write(line)
        waited = 0.0
        while len(self.replies) == seen:
            if waited >= timeout_ms:
                raise AssertionError(f"no reply to {line!r} within {timeout_ms} ms")
            self.step(1.0)
            waited += 1.0
        return self.replies[seen]


@pytest.fixture
def lockstep(avr_build, tmp_path):
    """A booted Lockstep board (banner received; telemetry at the default period)."""
    emu = simavr.SimavrBoard(build_first=False, log_path=tmp_path / "harness.log")
    emu.start()
    try:
        rig = Lockstep(emu)
        rig.step(20.0)
        assert rig.banner is not None, "no banner in the first 20 ms"
        yield rig
    finally:
        emu.stop()
