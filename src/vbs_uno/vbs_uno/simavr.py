"""The compiled Uno firmware running in libsimavr, as a Python object.

    with SimavrBoard() as board:            # builds if needed, starts the harness paused
        port = board.open_serial_and_boot() # pyserial on the harness pty; boots the firmware
        link = UnoLink(port)                # (vbs_drivers.link) the host side of the line
        link.wait_for_banner()
        board.set_adc0_voltage(1.0)         # transducer output on A0 [V]
        board.set_flow_rate_hz(40.0)        # hall pulses per second on D2
        link.set_pump(+1, 12000)
        board.pin_state().pump_duty         # duty measured on the pump pin (D5)

The harness (src/vbs_uno/harness/vbs_harness.c) owns the pty and the simulated clock; its
stdin/stdout control protocol is documented in docs/protocol.md ("Emulator harness").
Standard library only; pyserial is imported only by `open_serial`.
"""
from __future__ import annotations

import os
import queue
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vbs_uno.board import PUMP_SUPPLY_MV
from vbs_uno.protocol import BAUD_RATE

PACKAGE_DIR = Path(__file__).resolve().parents[1]          # src/vbs_uno
FIRMWARE_DIR = PACKAGE_DIR / "firmware"
HARNESS_DIR = PACKAGE_DIR / "harness"
FIRMWARE_ELF = FIRMWARE_DIR / "build" / "vbs_firmware.elf"
FIRMWARE_HEX = FIRMWARE_DIR / "build" / "vbs_firmware.hex"
HARNESS_BIN = HARNESS_DIR / "build" / "vbs_harness"
SETUP_SCRIPT = PACKAGE_DIR.parents[1] / "scripts" / "setup_avr.sh"


class EmulatorError(RuntimeError):
    pass


def build(quiet: bool = True) -> tuple[Path, Path]:
    """`make` the firmware and the harness (incremental, about 2 s from clean).
    Returns (firmware elf, harness binary)."""
    missing = [tool for tool in ("avr-gcc", "make", "cc") if shutil.which(tool) is None]
    if missing or not Path("/usr/include/simavr/sim_avr.h").exists():
        raise EmulatorError(f"AVR toolchain or libsimavr missing ({', '.join(missing) or 'simavr'})"
                            f": run {SETUP_SCRIPT} (or `make firmware`) first")
    for directory in (FIRMWARE_DIR, HARNESS_DIR):
        result = subprocess.run(["make", "-s", "-C", str(directory)], capture_output=True,
                                text=True)
        if result.returncode != 0:
            raise EmulatorError(f"make -C {directory} failed:\n{result.stdout}{result.stderr}")
        if not quiet and result.stdout:
            print(result.stdout, end="")
    return FIRMWARE_ELF, HARNESS_BIN


@dataclass(frozen=True)
class PinState:
    """One `state` line of the harness: what the board drives and what it is fed."""

    t_ms: float              # [ms] simulated time since the harness started
    pwm_ocr: int             # OCR0B compare value
    pwm_connected: bool      # Timer0 drives D5 (COM0B1); else D5 is a plain output
    pump_duty: float         # [0..1] duty measured from the edges on D5
    pump_dir_high: bool      # D7 level: HIGH = fill routing
    fill_open: bool          # D8 level
    drain_open: bool         # D9 level
    led: bool                # D13 level (failsafe indicator)
    adc0_mv: int             # [mV] voltage applied to A0
    flow_hz: float           # [Hz] pulse rate applied to D2
    pulses_sent: int         # falling edges generated on D2 since start
    resets: int              # resets seen (external `reset` or the AVR watchdog)
    rx_dropped: int          # host->Uno bytes dropped by the harness (its 4 KiB ring full)
    tx_lost: int             # Uno->host bytes lost because nobody read the pty
    pump_high_us: float = 0.0   # [us, simulated] time D5 was HIGH since start (PWM phases)
    fill_high_us: float = 0.0   # [us] time D8 (fill valve) was HIGH since start
    drain_high_us: float = 0.0  # [us] time D9 (drain valve) was HIGH since start
    adc_conversions: int = 0    # ADC conversions the firmware started
    drop_weight: bool = False   # D4 level: the drop-weight release output (HIGH = release)
    pump_on_us: float = 0.0     # [us] time the pump was driven since start (any duty)
    pump_run_duty: float = 0.0  # [0..1] duty of the pump's latest run (kept after it; 0: none)
    pump_run_dir_high: bool = False  # D7 during the pump's latest run (HIGH = fill routing)

    def pump_voltage_v(self, supply_mv: int = PUMP_SUPPLY_MV) -> float:
        """[V] average voltage the PWM driver puts on the pump."""
        return self.pump_duty * supply_mv / 1000.0

    @staticmethod
    def parse(line: str) -> PinState:
        kv = dict(item.split("=", 1) for item in line.split()[1:])
        return PinState(
            t_ms=float(kv["t_ms"]), pwm_ocr=int(kv["pwm_ocr"]),
            pwm_connected=kv["pwm_connected"] == "1", pump_duty=float(kv["pump_duty"]),
            pump_dir_high=kv["pump_dir"] == "1", fill_open=kv["fill"] == "1",
            drain_open=kv["drain"] == "1", led=kv["led"] == "1", adc0_mv=int(kv["adc0_mv"]),
            flow_hz=float(kv["flow_hz"]), pulses_sent=int(kv["pulses_sent"]),
            resets=int(kv["resets"]), rx_dropped=int(kv["rx_dropped"]),
            tx_lost=int(kv["tx_lost"]), pump_high_us=float(kv["pump_high_us"]),
            fill_high_us=float(kv["fill_high_us"]), drain_high_us=float(kv["drain_high_us"]),
            adc_conversions=int(kv["adc_conversions"]), drop_weight=kv.get("drop") == "1",
            pump_on_us=float(kv["pump_on_us"]), pump_run_duty=float(kv["pump_run_duty"]),
            pump_run_dir_high=kv["pump_run_dir"] == "1")


class SimavrBoard:
    """Runs the harness process; a context manager that always stops it."""

    def __init__(self, *, speed: float = 1.0, report_ms: int = 100, build_first: bool = True,
                 log_path: str | os.PathLike | None = None, elf: Path = FIRMWARE_ELF,
                 harness: Path = HARNESS_BIN, seed: int = 1):
        if speed < 0:
            raise ValueError(f"speed={speed} must be >= 0 (0 = as fast as possible)")
        if report_ms < 0:
            raise ValueError(f"report_ms={report_ms} must be >= 0")
        self.speed, self.report_ms = speed, report_ms
        self.build_first, self.log_path = build_first, log_path
        self.elf, self.harness = Path(elf), Path(harness)
        self.seed = seed
        self.pty_path: str | None = None
        self.proc: subprocess.Popen | None = None
        self._state: PinState | None = None
        self._state_count = 0
        self._cond = threading.Condition()
        self._replies: queue.Queue[str] = queue.Queue()
        self._reader: threading.Thread | None = None
        self._log = None
        self._serial = None
        self._booted = False

    # --- lifecycle -------------------------------------------------------------------------
    def start(self) -> SimavrBoard:
        """Start the harness with the CPU held (call `run`, `open_serial_and_boot` or `reset`
        to boot)."""
        if self.proc is not None:
            raise EmulatorError("emulator already started")
        if self.build_first:
            build()
        for path in (self.elf, self.harness):
            if not path.exists():
                raise EmulatorError(f"{path} missing: build with `make firmware`")
        self._log = open(self.log_path, "wb") if self.log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(
            [str(self.harness), "--elf", str(self.elf), "--speed", str(self.speed),
             "--report-ms", str(self.report_ms), "--paused", "--seed", str(self.seed)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True,
            bufsize=1, start_new_session=True)
        ready = self.proc.stdout.readline()
        if not ready.startswith("ready "):
            self.stop()
            raise EmulatorError(f"harness did not start: {ready!r}")
        self.pty_path = dict(kv.split("=", 1) for kv in ready.split()[1:])["pty"]
        self._reader = threading.Thread(target=self._read_stdout, daemon=True)
        self._reader.start()
        return self

    def run(self) -> None:
        """Release the CPU: the firmware boots and prints its banner."""
        self._command("run")
        self._booted = True

    def reset(self) -> None:
        """External reset, as the DTR pulse of a real Uno when its port is opened."""
        self._command("reset")
        self._booted = True

    def stop(self, timeout_s: float = 3.0) -> int | None:
        """Quit the harness (then SIGKILL if it does not go) and close the serial port."""
        if self._serial is not None:
            self._serial.close()
            self._serial = None
        proc, self.proc = self.proc, None
        if proc is None:
            return None
        if proc.poll() is None:
            try:
                proc.stdin.write("quit\n")
                proc.stdin.flush()
                proc.wait(timeout=timeout_s)
            except (BrokenPipeError, OSError, subprocess.TimeoutExpired):
                proc.kill()
                proc.wait()
        for stream in (proc.stdin, proc.stdout):
            try:
                stream.close()
            except OSError:
                pass
        if self._log not in (None, subprocess.DEVNULL):
            self._log.close()
        return proc.returncode

    def __enter__(self) -> SimavrBoard:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- serial side -----------------------------------------------------------------------
    def open_serial(self, timeout_s: float = 0.02):
        """pyserial port on the harness pty (the firmware's UART0 at 115200 8N1)."""
        import serial  # optional dependency: pyserial, only for the serial side

        if self.pty_path is None:
            raise EmulatorError("emulator not started")
        port = serial.Serial(self.pty_path, BAUD_RATE, timeout=timeout_s)
        self._serial = port
        return port

    def open_serial_and_boot(self, timeout_s: float = 0.02):
        """Open the port, then boot (or reset) the firmware as a real Uno does on port open;
        returns the pyserial port, on which the ready banner comes next (the host side,
        vbs_drivers.link.UnoLink, waits for it)."""
        port = self.open_serial(timeout_s)
        if self._booted:
            self.reset()
        else:
            self.run()
        return port

    # --- pins ------------------------------------------------------------------------------
    def set_adc0_voltage(self, volts: float) -> None:
        """[V] transducer output on A0 (0..5 V; the harness quantises to 1 mV)."""
        if not 0.0 <= volts <= 5.0:
            raise ValueError(f"volts={volts} outside the 0-5 V ADC input range")
        self._command(f"adc0 {volts:.4f}")

    def set_flow_rate_hz(self, hz: float) -> None:
        """[pulses/s] hall flow-sensor pulse rate on D2 (0 = no flow)."""
        if hz < 0:
            raise ValueError(f"hz={hz} must be >= 0")
        self._command(f"flow_hz {hz:.6f}")

    def set_adc0_noise(self, std_v: float) -> None:
        """[V] white noise (1 sigma) added to A0 at every conversion start (0 = off), so the
        firmware's oversampled reading dithers as on hardware."""
        if not std_v >= 0.0:
            raise ValueError(f"std_v={std_v} must be >= 0")
        self._command(f"adc0_noise {std_v:.6f}")

    def step(self, ms: float, timeout_s: float | None = None) -> PinState:
        """Lockstep: run exactly `ms` of simulated time (as fast as the host can), then hold
        the CPU; returns the pin state at the end. The first step boots the firmware."""
        if not ms > 0:
            raise ValueError(f"ms={ms} must be > 0")
        self._command(f"step {ms:.3f}", timeout_s if timeout_s is not None
                      else 2.0 + ms / 1000.0 * 5.0)
        self._booted = True
        with self._cond:
            return self._state

    def set_speed(self, speed: float) -> None:
        if speed < 0:
            raise ValueError(f"speed={speed} must be >= 0")
        self._command(f"speed {speed:g}")
        self.speed = speed

    def pin_state(self) -> PinState:
        """A fresh state line: the harness prints it before its "ok report", and the reader
        thread handles lines in order, so it reflects everything the CPU did so far."""
        self._command("report")
        with self._cond:
            return self._state

    @property
    def last_state(self) -> PinState | None:
        return self._state

    def wait_for_state(self, predicate: Callable[[PinState], bool],
                       timeout_s: float = 2.0) -> PinState:
        """Wait for a new state line (periodic or on change) that satisfies predicate."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            seen = self._state_count
            while True:
                if self._state_count > seen:
                    seen = self._state_count
                    if predicate(self._state):
                        return self._state
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.proc is None or self.proc.poll() is not None:
                    raise EmulatorError(f"no matching pin state within {timeout_s} s "
                                        f"(last: {self._state})")
                self._cond.wait(remaining)

    # --- harness I/O -----------------------------------------------------------------------
    def _read_stdout(self) -> None:
        proc = self.proc
        for line in proc.stdout:
            line = line.strip()
            if line.startswith("state "):
                state = PinState.parse(line)
                with self._cond:
                    self._state = state
                    self._state_count += 1
                    self._cond.notify_all()
            elif line.startswith(("ok ", "err ")):
                self._replies.put(line)
        with self._cond:
            self._cond.notify_all()

    def _command(self, text: str, timeout_s: float = 2.0) -> None:
        if self.proc is None or self.proc.poll() is not None:
            raise EmulatorError("harness is not running")
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()
        try:
            reply = self._replies.get(timeout=timeout_s)
        except queue.Empty:
            raise EmulatorError(f"harness did not answer {text!r} within {timeout_s} s") from None
        if not reply.startswith("ok "):
            raise EmulatorError(f"harness refused {text!r}: {reply}")
