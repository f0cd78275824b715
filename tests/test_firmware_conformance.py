"""The twin (vbs_uno.firmware_model.FirmwareModel, which the sim backend's Uno runs on) and
the compiled firmware in simavr get the same scripted inputs (A0 voltage, hall pulse rate,
command lines at given milliseconds) and must agree: every reply (ACK values, NAK reasons,
REFUSED), the autonomy, guard and drop-weight transitions (within a telemetry period plus
the guard's reading interval), each pin's active time over the script (pulses within the
1 ms tick) and the drop-weight pin (D4) at the end.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import firmware_fixtures
import pytest
from vbs_sim.profile import load_profile
from vbs_sim.uno_guard import guard_config
from vbs_uno.firmware_model import FirmwareModel
from vbs_uno.frames import (
    DropWeightRelease,
    GuardRequest,
    Heartbeat,
    PumpPulse,
    SampleRequest,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)
from vbs_uno.protocol import GUARD_SAMPLE_MS, Autonomy, DropWeight

from vbs_uno import board, codec

pytestmark = pytest.mark.firmware
avr_build = firmware_fixtures.avr_build
lockstep = firmware_fixtures.lockstep

GUARD = guard_config(load_profile("standalone_vbs"))
PERIOD_MS = 20                      # telemetry period of both, set by the first command
# A transition is seen in a telemetry frame: up to a period late, plus a guard reading
# interval for the levels (the twin and the firmware take their readings at different
# phases), plus the firmware's boot time (a few ms before its clock starts).
TRANSITION_TOL_MS = PERIOD_MS + GUARD_SAMPLE_MS + 10
PIN_TOL_MS = 1.1                    # the 1 kHz pulse tick / millis() granularity


def counts_mv(counts: float) -> int:
    """[mV] on A0 in the middle of a count of simavr's converter (mV * 1023 / 5000)."""
    return round((counts + 0.5) * board.ADC_REFERENCE_MV / board.ADC_MAX_COUNT)


def simavr_counts(mv: int) -> int:
    return min(board.ADC_MAX_COUNT, mv * board.ADC_MAX_COUNT // board.ADC_REFERENCE_MV)


@dataclass(frozen=True)
class Ev:
    t_ms: int
    kind: str            # "adc" (counts), "flow" (Hz), "cmd" (a command frame)
    value: object


@dataclass
class Result:
    replies: list
    autonomy: list[tuple[int, int]]      # (ms, state) at each change
    guard: list[tuple[int, int]]
    fill_ms: float
    drain_ms: float
    pump_high_ms: float                  # the pump pin's PWM high time (duty x time running)
    drop: list[tuple[int, int]] = None   # (ms, protocol.DropWeight) at each change
    drop_pin: bool = False               # D4 (the release output) at the end


def _changes(frames: list[Telemetry], field: str) -> list[tuple[int, int]]:
    out, last = [], None
    for t in frames:
        v = getattr(t, field)
        if v != last:
            out.append((t.uno_time_ms, v))
            last = v
    return out


def run_firmware(rig, script: list[Ev], end_ms: int) -> Result:
    start = rig.board.pin_state()
    replies = []
    for ev in script:
        if ev.t_ms > rig.t_ms:
            rig.run(ev.t_ms - rig.t_ms, chunk_ms=50)
        if ev.kind == "adc":
            rig.board.set_adc0_voltage(counts_mv(ev.value) / 1000.0)
        elif ev.kind == "flow":
            rig.board.set_flow_rate_hz(ev.value)
        else:
            replies.append(rig.send(ev.value))
    rig.run(end_ms - rig.t_ms, chunk_ms=50)
    pins = rig.pins
    return Result(replies, _changes(rig.telemetry, "autonomy"), _changes(rig.telemetry, "guard"),
                  (pins.fill_high_us - start.fill_high_us) / 1000.0,
                  (pins.drain_high_us - start.drain_high_us) / 1000.0,
                  (pins.pump_high_us - start.pump_high_us) / 1000.0,
                  _changes(rig.telemetry, "drop_weight"), pins.drop_weight)


def run_twin(script: list[Ev], end_ms: int) -> Result:
    adc = {"counts": 0}
    model = FirmwareModel(GUARD, adc=lambda n: [adc["counts"]] * n)
    model.boot(0)
    flow_hz, flow_t0, flow_sent = 0.0, 0, 0
    events = sorted(script, key=lambda e: e.t_ms)
    replies, frames = [], []
    fill = drain = pump = 0.0
    next_frame = None
    i = 0
    for t in range(0, end_ms + 1):
        model.advance(t)
        if flow_hz > 0:                              # falling edges of the square wave
            due = math.floor((t - flow_t0) * flow_hz / 1000.0)
            model.flow(due - flow_sent, t)
            flow_sent = due
        while i < len(events) and events[i].t_ms == t:
            ev = events[i]
            i += 1
            if ev.kind == "adc":
                adc["counts"] = simavr_counts(counts_mv(ev.value))
            elif ev.kind == "flow":
                flow_hz, flow_t0, flow_sent = ev.value, t, 0
            else:
                replies.append(model.handle_line(ev.value, t) if isinstance(ev.value, bytes)
                               else model.handle(ev.value, t))
                if isinstance(ev.value, SetTelemetryPeriod):
                    next_frame = t + ev.value.period_ms
        if next_frame is not None and t >= next_frame:
            frames.append(model.telemetry(t))
            next_frame += PERIOD_MS
        out = model.outputs
        fill += out.fill_open
        drain += out.drain_open
        pump += board.pump_duty_for_pwm(out.pump_pwm)
    return Result(replies, _changes(frames, "autonomy"), _changes(frames, "guard"),
                  fill, drain, pump, _changes(frames, "drop_weight"),
                  model.outputs.drop_weight_released)


def assert_same(twin: Result, fw: Result) -> None:
    assert twin.replies == fw.replies
    assert twin.drop_pin == fw.drop_pin
    for name in ("autonomy", "guard", "drop"):
        a, b = getattr(twin, name), getattr(fw, name)
        assert [v for _, v in a] == [v for _, v in b], f"{name}: twin {a} firmware {b}"
        for (ta, _), (tb, _) in zip(a[1:], b[1:], strict=True):
            assert abs(ta - tb) <= TRANSITION_TOL_MS, f"{name}: twin {a} firmware {b}"
    # active time per pin over the script: pulses and settles to the tick; autonomous
    # phases end at a transition, so their share is allowed the transition tolerance
    extra = TRANSITION_TOL_MS * (len(twin.autonomy) - 1)
    for name in ("fill_ms", "drain_ms", "pump_high_ms"):
        a, b = getattr(twin, name), getattr(fw, name)
        assert abs(a - b) <= PIN_TOL_MS * 4 + extra, f"{name}: twin {a:.3f} firmware {b:.3f}"


def _script_pulses_and_refusals() -> list[Ev]:
    c = lambda t, cmd: Ev(t, "cmd", cmd)   # noqa: E731 - a table
    return [
        c(30, SetTelemetryPeriod(1, PERIOD_MS)), Ev(30, "adc", 300),
        c(100, ValvePulse(2, +1, 12)), c(103, SetPump(3, 0, 0)), c(106, SetValves(4, 0, 0)),
        c(200, PumpPulse(5, -1, 12000, 40)), c(260, SetValves(6, False, False)),
        c(500, ValvePulse(7, -1, 300)), c(600, SetValves(8, True, False)),   # cancels
        c(700, SetValves(9, False, False)),
        c(800, SampleRequest(10, 8)), c(820, GuardRequest(11)), c(840, SetWatchdog(12, 5000)),
        c(860, Heartbeat(13)), c(880, codec.frame_line("O", [14, 0, 5])),
        c(900, codec.frame_line("U", [15, 1, 8000, 5])),
        Ev(1000, "adc", GUARD.fill_floor_counts - 3),
        c(1100, SetValves(16, True, False)), c(1120, SetPump(17, +1, 12000)),
        Ev(1300, "adc", GUARD.fill_floor_counts + 1),            # the running fill stops
        c(1500, SetValves(18, True, False)), c(1520, ValvePulse(19, +1, 10)),
        c(1540, PumpPulse(20, +1, 12000, 10)), c(1560, SetPump(21, -1, 12000)),
        c(1580, ValvePulse(22, -1, 25)), c(1700, SetPump(23, 0, 0)),
        c(1800, DropWeightRelease(24)), c(1850, DropWeightRelease(25)),   # host; a repeat
    ]


def _script_link_loss() -> list[Ev]:
    c = lambda t, cmd: Ev(t, "cmd", cmd)   # noqa: E731
    return [
        c(30, SetTelemetryPeriod(1, PERIOD_MS)), Ev(30, "adc", 300),
        c(40, SetValves(2, True, False)),       # then silent: the watchdog (2 s) expires
        Ev(2200, "flow", 40.0),                 # the drain moves water
        Ev(5000, "adc", GUARD.surface_counts - 2),     # surfaced -> SAFE_HOLD after 2 s
        Ev(8000, "adc", GUARD.surface_counts + 20),    # sinks again -> drain again
        Ev(9000, "flow", 0.0),                  # ... with nothing moving: dry
        c(16000, Heartbeat(3)),                 # the host is back
    ]


def _script_guard() -> list[Ev]:
    c = lambda t, cmd: Ev(t, "cmd", cmd)   # noqa: E731
    hb = [c(t, Heartbeat(100 + t // 500)) for t in range(500, 14000, 500)]
    return sorted(hb + [
        c(30, SetTelemetryPeriod(1, PERIOD_MS)), Ev(30, "adc", 300),
        Ev(600, "adc", GUARD.warn_counts + 1),       # WARNING after the persistence
        Ev(3000, "adc", GUARD.critical_counts + 2),  # CRITICAL -> GUARD_DRAIN
        Ev(3000, "flow", 30.0),
        c(5600, SetValves(50, False, True)), c(5620, SetPump(51, 0, 0)),     # refused
        c(5640, GuardRequest(52)),
        Ev(6000, "adc", GUARD.warn_counts - 2),      # above warning: back to the host
        c(9000, SetValves(53, True, False)),
        Ev(9500, "adc", GUARD.critical_counts + 2),  # critical again, no flow: dry stop
        Ev(9500, "flow", 0.0),
    ], key=lambda e: e.t_ms)


def _script_drop_weight_by_depth() -> list[Ev]:
    """Past the release depth (and critical): GUARD_DRAIN and, after the persistence, the
    firmware drops the weight by itself; the host's D then reports why."""
    c = lambda t, cmd: Ev(t, "cmd", cmd)   # noqa: E731
    hb = [c(t, Heartbeat(100 + t // 500)) for t in range(500, 4000, 500)]
    return sorted(hb + [
        c(30, SetTelemetryPeriod(1, PERIOD_MS)), Ev(30, "adc", 300),
        c(200, GuardRequest(2)),                       # the release level is in the config
        Ev(600, "adc", GUARD.release_counts + 1), Ev(600, "flow", 30.0),
        c(3500, DropWeightRelease(3)), c(3600, DropWeightRelease(4)),
    ], key=lambda e: e.t_ms)


H, LL, GD, SH = (Autonomy.HOST, Autonomy.LINK_LOSS_DRAIN, Autonomy.GUARD_DRAIN,
                  Autonomy.SAFE_HOLD)


# (the GUARD_DRAIN release needs release_drain_ms = 20 s of guard drain: too long for
# the suite in simavr; its rule is checked on the twin in tests/test_drop_weight.py)
ATT, HOST, DEPTH = DropWeight.ATTACHED, DropWeight.HOST, DropWeight.DEPTH


@pytest.mark.parametrize("script, end_ms, expected, drop", [
    (_script_pulses_and_refusals(), 2000, [H], [ATT, HOST]),
    (_script_link_loss(), 16500, [H, LL, SH, LL, SH, H], [ATT]),
    (_script_guard(), 16000, [H, GD, H, GD, SH], [ATT]),
    (_script_drop_weight_by_depth(), 4000, [H, GD], [ATT, DEPTH]),
], ids=["pulses_and_refusals", "link_loss", "guard", "drop_weight_depth"])
def test_twin_and_firmware_agree_on_the_same_script(lockstep, script, end_ms, expected, drop):
    fw = run_firmware(lockstep, script, end_ms)
    twin = run_twin(script, end_ms)
    print(f"autonomy twin {twin.autonomy}\n         firmware {fw.autonomy}\n"
          f"guard twin {twin.guard}\n      firmware {fw.guard}\n"
          f"fill/drain/pump-high ms twin {twin.fill_ms:.1f}/{twin.drain_ms:.1f}/"
          f"{twin.pump_high_ms:.1f} firmware {fw.fill_ms:.3f}/{fw.drain_ms:.3f}/"
          f"{fw.pump_high_ms:.3f}\ndrop weight twin {twin.drop} firmware {fw.drop}")
    assert [v for _, v in fw.autonomy] == expected    # the script reaches what it is for
    assert [v for _, v in fw.drop] == drop and fw.drop_pin == (len(drop) > 1)
    assert_same(twin, fw)
