"""Hardware-in-the-loop plant node: vbs_sim's plant with the compiled Uno firmware (simavr)
between it and the driver, instead of the plant's emulated Uno.

    python -m vbs_bringup.launcher --backend hil --mission hil_short

The launcher starts this as the node named `plant` with `pty_link:=<run dir>/uno.pty` and
the driver with `backend: serial, port: <run dir>/uno.pty`. This node builds the firmware
and the harness if needed (make), starts the harness (its pty is the Uno's UART0), links
`pty_link` to that pty, and steps the plant in real time with vbs_drivers.hil_uno.HilUno
between the plant and the emulated pins. The firmware boots `boot_delay_s` after the
driver's command publishers appear (a real Uno resets when the host opens its port), so
the driver sees the ready banner. Same topics as the plant node, except `uno/telemetry`
(the driver publishes the frames it receives); /diagnostics adds "vbs: uno emulator" with
the emulator's simulated/wall time ratio.
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from std_msgs.msg import Header
from vbs_sim.nodes.common import diagnostic_status, run_node
from vbs_sim.nodes.plant_node import PlantNode
from vbs_sim.parameters import ParameterError
from vbs_uno.simavr import EmulatorError, SimavrBoard

from vbs_drivers.hil_uno import BridgeConfig, HilUno
from vbs_drivers.nodes import hil_plant_params
from vbs_sim import topics

BOOT_POLL_S = 0.05   # [s, wall] how often to look for the driver before booting


class HilPlantNode(PlantNode):
    PARAMETERS = hil_plant_params.PARAMETERS
    CHECKS = hil_plant_params.CHECKS
    board: SimavrBoard | None = None
    pty_link: Path | None = None

    def __init__(self):
        try:
            super().__init__()
        except BaseException:
            self.release_board()
            raise

    def make_uno(self, profile):
        flags = {"publish_clock": self.cfg["publish_clock"], "lockstep": self.cfg["lockstep"],
                 "use_sim_time": self.get_parameter("use_sim_time").value}
        for name, value in flags.items():
            if value:
                raise ParameterError(
                    f"{name} = true: hil_plant runs in real time only (the emulated Uno keeps "
                    "wall time and the driver times its serial link in wall time); set "
                    "publish_clock, lockstep and use_sim_time false (the launcher's "
                    "--backend hil does)")
        self.hil = v = self.cfg
        link = Path(v["pty_link"]) if v["pty_link"] else None
        if link is not None and link.exists() and not link.is_symlink():
            raise ParameterError(f"pty_link = {link}: exists and is not a symlink; refusing "
                                 "to replace it")
        config = BridgeConfig.from_profile(profile)   # ValueError names the profile key
        self.ticks_per_frame = max(1, round(v["cosim_rate_hz"] / v["telemetry_rate_hz"]))

        self.board = SimavrBoard(speed=1.0, report_ms=v["emulator_report_ms"],
                                 build_first=v["emulator_build"],
                                 log_path=v["emulator_log"] or None)
        self.board.start()                          # EmulatorError: toolchain, build, start
        if link is not None:
            tmp = link.with_name(f".{link.name}.{os.getpid()}")
            try:
                tmp.unlink(missing_ok=True)
                os.symlink(self.board.pty_path, tmp)
                os.replace(tmp, link)              # atomic: never a missing or half link
            except OSError as exc:
                raise ParameterError(f"pty_link = {link}: cannot create the link ({exc})"
                                     ) from None
            self.pty_link = link
        self.uno = HilUno(self.board, config, time.monotonic)
        self.uno.sample(self.plant, 0.0)            # A0 right before the firmware's first read

        self.booted = False
        self.boot_start = time.monotonic()
        self.driver_seen_at: float | None = None
        if v["boot_delay_s"] < 0:
            self.boot("at start")
        else:
            self.boot_timer = self.create_timer(BOOT_POLL_S, self.on_boot_check,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"uno emulator: firmware {self.board.elf.name} on {self.board.pty_path}"
            f"{f' (linked from {link})' if link else ''}, real time")
        return self.uno

    # --- boot, as a real Uno resets when the host opens the port ---------------------------
    def on_boot_check(self):
        now = time.monotonic()
        if self.driver_seen_at is None and (self.count_publishers(topics.PUMP_COMMAND) > 0
                                            and self.count_publishers(topics.VALVE_COMMAND) > 0):
            self.driver_seen_at = now
        if self.driver_seen_at is not None and now - self.driver_seen_at >= self.hil[
                "boot_delay_s"]:
            self.boot("driver present")
        elif now - self.boot_start >= self.hil["boot_timeout_s"]:
            self.boot(f"no driver after {self.hil['boot_timeout_s']:.0f} s")

    def boot(self, why: str):
        if self.booted:
            return
        self.uno.boot()
        self.booted = True
        if getattr(self, "boot_timer", None) is not None:
            self.boot_timer.cancel()
        self.get_logger().info(f"uno emulator: firmware booted ({why})")

    # --- diagnostics ----------------------------------------------------------------------
    def publish_diagnostics(self, header: Header):
        super().publish_diagnostics(header)
        timing, pins = self.uno.timing, self.uno.pins
        level = DiagnosticStatus.OK
        message = "firmware running" if self.booted else "not booted"
        window = timing.window_ratio
        if self.booted and window < self.hil["realtime_warn_ratio"]:
            level, message = DiagnosticStatus.WARN, f"emulator behind wall time (x{window:.3f})"
        values = [("sim_wall_ratio", f"{timing.ratio:.4f}"),
                  ("sim_wall_ratio_window", f"{window:.4f}"),
                  ("sim_wall_ratio_min_window", f"{timing.min_window_ratio:.4f}"),
                  ("window_s", f"{timing.window_s:g}"), ("wall_s", f"{timing.wall_s:.2f}"),
                  ("pty", self.board.pty_path), ("adc0_v", f"{self.uno.adc0_v:.4f}"),
                  ("flow_hz", f"{self.uno.flow_rate_hz:.3f}")]
        if pins is not None:
            values += [("emulator_t_ms", f"{pins.t_ms:.1f}"), ("pump_duty", f"{pins.pump_duty:.5f}"),
                       ("resets", pins.resets), ("rx_dropped", pins.rx_dropped),
                       ("tx_lost", pins.tx_lost), ("pulses_sent", pins.pulses_sent)]
        status = diagnostic_status("vbs: uno emulator", level, message, values,
                                   hardware_id="simavr atmega328p")
        self.diag_pub.publish(DiagnosticArray(header=header, status=[status]))

    # --- shutdown -------------------------------------------------------------------------
    def stop(self):
        super().stop()
        uno = getattr(self, "uno", None)
        if uno is not None and self.board is not None:
            t = uno.timing   # printed: after Ctrl-C the ROS context (rosout) is gone
            print(f"hil_plant: uno emulator kept x{t.ratio:.4f} of wall time over "
                  f"{t.wall_s:.1f} s (worst {t.window_s:g} s window x{t.min_window_ratio:.4f})",
                  flush=True)
        self.release_board()

    def release_board(self):
        """Stop the harness and remove the pty link (if it is still ours)."""
        board, self.board = self.board, None
        pty = board.pty_path if board is not None else None
        if board is not None:
            board.stop()
        link, self.pty_link = self.pty_link, None
        if link is not None and link.is_symlink() and os.readlink(link) == pty:
            link.unlink()


def main() -> int:
    return run_node(HilPlantNode, errors=(EmulatorError,))


if __name__ == "__main__":
    sys.exit(main())
