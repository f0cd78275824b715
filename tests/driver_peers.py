"""Helpers for the driver's DDS tests: a synthetic Uno publishing telemetry on a synthetic
sim-time clock, the driver process with a tmp calibration file, stamp conversions.

Import into a test module: ``from driver_peers import UnoSource, start_driver, stamp, stamp_s``.
"""
from __future__ import annotations

import threading
import time

from builtin_interfaces.msg import Time

from vbs_interfaces.msg import UnoTelemetry

RHO_G = 1025.0 * 9.81


def adc_at(depth_m: float) -> float:
    """Mean counts of the profile's transducer at a depth (eq. 9-11 inverse, no bias)."""
    return (0.5 + RHO_G * depth_m / 0.4e6) * 1023 / 5.0


def stamp(t_s: float) -> Time:
    sec = int(t_s)
    return Time(sec=sec, nanosec=int(round((t_s - sec) * 1e9)))


def stamp_s(s: Time) -> float:
    return s.sec + s.nanosec * 1e-9


class UnoSource:
    """Publishes Uno-style telemetry every ``period_s`` (wall) on a synthetic clock advancing
    by ``period_s`` a frame, in a thread. ``adc``, ``flow_pulses``, ``net_flow_pulses``,
    ``pump_direction`` ... may be changed while it runs; ``jitter`` adds a tiny per-frame
    change to the reading (a dithered 16x mean is never bit-identical at rest)."""

    def __init__(self, node, depth_m: float = 20.0, period_s: float = 0.05,
                 topic: str = "uno/telemetry", jitter: bool = True):
        self.pub = node.create_publisher(UnoTelemetry, topic, 10)
        self.period_s = period_s
        self.t = 0.0
        self.seq = 0
        self.adc = adc_at(depth_m)
        self.jitter = jitter
        self.fields: dict = {}
        self.paused = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while not self._stop.is_set():
            if not self.paused:
                m = UnoTelemetry()
                self.t += self.period_s
                self.seq += 1
                m.header.stamp = stamp(self.t)
                m.seq = self.seq
                m.uno_time_ms = int(self.t * 1000)
                m.pressure_adc = self.adc + (0.01 * (self.seq % 3) if self.jitter else 0.0)
                m.pressure_adc_samples = 16
                for k, v in self.fields.items():
                    setattr(m, k, v)
                self.pub.publish(m)
            time.sleep(self.period_s)

    def stop(self):
        self._stop.set()
        self._thread.join(timeout=2)


SYNTHETIC_WATER = "pump_proof.enabled:=false"   # no water moves: the drain proof off


def start_driver(start_python, tmp_path, *extra: str, name: str = "driver"):
    """The driver node (sim backend) with its own calibration file; waits for "driver ready"
    (or, lifecycle, "driver ... unconfigured"); ``extra`` are ``-p`` overrides. The drain
    path's proof is off (``SYNTHETIC_WATER``): a synthetic Uno moves no water, so every
    proof would fail (its own tests: tests/test_pump_proof.py)."""
    args = ["-m", "vbs_drivers.nodes.driver_node", "--ros-args",
            "-p", f"calibration_file:={tmp_path / 'cal.yaml'}",
            "-p", "initial_water_mass_kg:=2.5", "-p", "diagnostics_period_s:=0.2",
            "-p", SYNTHETIC_WATER]
    for e in extra:
        args += ["-p", e]
    p = start_python(*args, name=name)
    assert p.wait_for_output("driver ready", 40), p.output()
    return p
