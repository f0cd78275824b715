"""The compiled Uno firmware in simavr (via vbs_uno.simavr): banner, ADC counts, pump
PWM, flow pulses, refusals with their reasons, and the link-loss watchdog at wall-clock
speed (the autonomy, guard and pulses in lockstep: test_firmware_autonomy.py).

The emulator runs at wall time (speed 1), so the firmware's millis() is honest; each test
takes well under a few seconds."""
from __future__ import annotations

import time

import firmware_fixtures
import pytest
from vbs_drivers.link import UnoLink
from vbs_sim.profile import load_profile
from vbs_sim.uno_guard import guard_config
from vbs_uno.frames import (
    Ack,
    Banner,
    GuardRequest,
    Nak,
    ProtocolError,
    SetPump,
    Telemetry,
)
from vbs_uno.protocol import Autonomy, Reason

from vbs_uno import board, codec, protocol

pytestmark = pytest.mark.firmware
avr_build = firmware_fixtures.avr_build
uno = firmware_fixtures.uno

PWM_STEP = 1.0 / (board.PWM_TOP + 1)   # one Timer0 compare step of duty
GUARD = guard_config(load_profile("standalone_vbs"))   # what the firmware is built with
DEPTH_12M_V = 1.0      # [V] on A0: ~12.7 m, below the guard's surface level


def _telemetry_after(link: UnoLink, timeout_s: float = 1.0) -> Telemetry:
    """The first telemetry frame sampled after this call: a heartbeat is the fence (the
    firmware handles serial input before it samples the next frame)."""
    link.heartbeat()
    return link.wait_for_telemetry(timeout_s)


def test_ready_banner_reports_versions_supply_and_guard_crc(uno):
    emu, link = uno
    assert link.banner == Banner(protocol.FIRMWARE_VERSION, protocol.PROTOCOL_VERSION,
                                 link.banner.reset_flags, board.PUMP_SUPPLY_MV, board.OVERSAMPLE,
                                 GUARD.crc())
    assert not link.banner.watchdog_reset
    ack = link.request(GuardRequest(link.next_seq()))
    assert ack.values == (*GUARD.wire_values(), GUARD.crc())
    # the banner comes again after a reset (as on port open of a real Uno), before telemetry
    emu.reset()
    assert link.wait_for_banner(2.0).firmware_version == protocol.FIRMWARE_VERSION


@pytest.mark.parametrize("volts", [0.5, 1.0, 2.5, 4.5])
def test_adc_counts_match_eq9_for_sensor_voltage(uno, volts):
    emu, link = uno
    emu.set_adc0_voltage(volts)
    frame = _telemetry_after(link)
    expected = board.adc_counts_for_voltage(volts)     # eq. 9 inverted: V * 1023 / 5
    # 1 count: the AVR converter truncates (simavr: floor(mV * 1023 / 5000)), and a real one
    # uses 1024 steps; the oversampled mean of a noise-free input is that one integer.
    assert frame.pressure_adc_samples == board.OVERSAMPLE
    assert abs(frame.pressure_adc - expected) <= 1.0
    ack = link.sample(protocol.SAMPLE_COUNT_MAX)             # calibration path: raw samples
    count, total, lo, hi = ack.values
    assert count == protocol.SAMPLE_COUNT_MAX and lo == hi and abs(total / count - expected) <= 1.0


@pytest.mark.parametrize("voltage_mv", [board.PUMP_MV_MIN, 12000, board.PUMP_MV_MAX])
def test_pump_pin_duty_matches_commanded_voltage(uno, voltage_mv):
    emu, link = uno
    ack = link.set_pump(+1, voltage_mv)
    assert ack.values == (board.pump_pwm_for_mv(voltage_mv),)
    state = emu.wait_for_state(lambda s: s.pwm_ocr == ack.values[0] and s.pump_duty > 0)
    time.sleep(0.02)                                   # a few full PWM periods on the pin
    state = emu.pin_state()
    # duty = V / V_supply, quantised to the nearest 1/256 step: within half a step; the
    # edge-timed measurement adds < 1e-3 (timer callback granularity in simavr).
    assert state.pump_duty == pytest.approx(voltage_mv / board.PUMP_SUPPLY_MV,
                                            abs=PWM_STEP / 2 + 1e-3)
    assert state.pump_duty == pytest.approx(board.pump_duty_for_pwm(ack.values[0]), abs=1e-3)
    assert state.pump_dir_high                         # +1 = fill routing
    telemetry = _telemetry_after(link)
    assert (telemetry.pump_pwm, telemetry.pump_direction) == (ack.values[0], +1)

    link.set_pump(-1, voltage_mv)
    assert not emu.pin_state().pump_dir_high
    link.set_pump(0, 0)
    emu.wait_for_state(lambda s: s.pump_duty == 0.0)


@pytest.mark.parametrize("rate_hz", [7.5, 37.5, 120.0])
def test_flow_pulses_counted_at_generated_rate(uno, rate_hz):
    emu, link = uno
    link.set_telemetry_period(protocol.TELEMETRY_PERIOD_MS_MIN)
    emu.set_flow_rate_hz(rate_hz)
    first = _telemetry_after(link)
    last = link.wait_for_telemetry(2.0, lambda t: t.uno_time_ms >= first.uno_time_ms + 1000)
    window_s = (last.uno_time_ms - first.uno_time_ms) / 1000.0
    counted = last.flow_pulses - first.flow_pulses
    # +-1 pulse: the window edges fall at arbitrary phases of the square wave; plus 1 ms of
    # millis() granularity at each end (2 ms x rate).
    assert abs(counted - rate_hz * window_s) <= 1.0 + rate_hz * 0.002
    assert emu.pin_state().pulses_sent >= last.flow_pulses      # nothing counted twice


def _refusal_cases() -> list[tuple[str, bytes]]:
    """Lines the firmware must refuse. The expected NAK comes from codec.parse_command,
    the host definition of the same rules."""
    good = codec.encode(SetPump(11, +1, 12000))
    body = good[1:-4]
    wrong_crc = f"{(protocol.crc8(body) ^ 0x5A):02X}".encode()
    long_h = codec.frame_line("H", ["0" * 30 + "7"])              # 41 chars: over the limit
    return [
        ("bad checksum", b"$" + body + b"*" + wrong_crc + b"\n"),
        ("unknown type", codec.frame_line("X", [12])),
        ("report type sent to the Uno",
         codec.frame_line("T", [1, 2, 3, 16, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])),
        ("two-letter type", codec.frame_line("PP", [13, 1, 12000])),
        ("pump missing voltage", codec.frame_line("P", [14, 1])),
        ("heartbeat with extra field", codec.frame_line("H", [15, 1])),
        ("valves one field", codec.frame_line("V", [16, 1])),
        ("pump below 9 V", codec.frame_line("P", [17, 1, board.PUMP_MV_MIN - 1])),
        ("pump above 14 V", codec.frame_line("P", [18, -1, board.PUMP_MV_MAX + 1])),
        ("pump direction 2", codec.frame_line("P", [19, 2, 12000])),
        ("pump off with voltage", codec.frame_line("P", [20, 0, 9000])),
        ("valve level 2", codec.frame_line("V", [21, 2, 0])),
        ("telemetry period below min",
         codec.frame_line("R", [22, protocol.TELEMETRY_PERIOD_MS_MIN - 1])),
        ("telemetry period above max",
         codec.frame_line("R", [23, protocol.TELEMETRY_PERIOD_MS_MAX + 1])),
        ("watchdog below min", codec.frame_line("W", [24, protocol.WATCHDOG_MS_MIN - 1])),
        ("watchdog above max", codec.frame_line("W", [25, protocol.WATCHDOG_MS_MAX + 1])),
        ("zero samples", codec.frame_line("S", [26, 0])),
        ("too many samples", codec.frame_line("S", [27, protocol.SAMPLE_COUNT_MAX + 1])),
        ("seq above max", codec.frame_line("H", [protocol.SEQ_MAX + 1])),
        ("huge number", codec.frame_line("W", [28, 99999999999])),
        ("41 chars", long_h),
        ("60 chars (overflows the line buffer)", b"$VBS1,H," + b"9" * 48 + b"*00\n"),
        ("protocol version 1", codec.frame_line("H", [29], version=1)),
        ("valve pulse 0 ms", codec.frame_line("O", [38, 1, 0])),
        ("valve pulse over the max", codec.frame_line("O", [39, -1, protocol.PULSE_MS_MAX + 1])),
        ("valve pulse direction 0", codec.frame_line("O", [40, 0, 10])),
        ("pump pulse below 9 V", codec.frame_line("U", [41, 1, board.PUMP_MV_MIN - 1, 10])),
        ("pump pulse direction 0", codec.frame_line("U", [42, 0, 12000, 10])),
        ("pump pulse missing ms", codec.frame_line("U", [43, 1, 12000])),
        ("guard request with a field", codec.frame_line("G", [44, 1])),
        ("no dollar", codec.frame_line("H", [30])[1:]),
        ("no star", codec.frame_line("H", [31]).replace(b"*", b"")),
        ("checksum not hex", codec.frame_line("H", [32])[:-3] + b"G0\n"),
        ("control byte", codec.frame_line("H", [33]).replace(b"H", b"\x01")),
        ("talker not VBS", codec.frame_line("H", [34]).replace(b"VBS", b"VBX")),
        ("voltage not a number", codec.frame_line("P", [35, 1, "12a00"])),
        ("seq not a number", codec.frame_line("H", ["x"])),
        ("lone minus", codec.frame_line("P", [36, "-", 12000])),
        ("empty field", codec.frame_line("V", [37, "", 1])),
    ]


def test_every_malformed_or_out_of_range_command_is_refused_with_its_reason(uno):
    emu, link = uno
    cases = _refusal_cases()
    reasons_seen = set()
    for name, line in cases:
        expected = codec.parse_command(line)
        assert isinstance(expected, ProtocolError), f"case {name!r} is valid on the host"
        reply = link.send_raw(line)
        assert reply == Nak(expected.seq, expected.reason), f"{name}: {line!r} -> {reply}"
        reasons_seen.add(expected.reason)
    # every parser reason (REFUSED is the guard's: test_firmware_autonomy.py)
    assert reasons_seen == set(Reason) - {Reason.REFUSED}, (
        f"table misses {set(Reason) - reasons_seen}")
    telemetry = _telemetry_after(link)
    assert telemetry.rejected_commands == len(cases)
    # nothing moved, and the parser still takes a good command afterwards
    assert telemetry.pump_pwm == 0 and not telemetry.fill_valve_open
    assert isinstance(link.set_valves(True, False), Ack)
    assert emu.pin_state().fill_open


def test_config_commands_take_effect(uno):
    emu, link = uno
    link.set_watchdog(5000)
    link.set_telemetry_period(50)
    assert link.heartbeat().values == (5000, 50)
    frames = [link.wait_for_telemetry(1.0) for _ in range(6)]
    gaps = {b.uno_time_ms - a.uno_time_ms for a, b in zip(frames[1:], frames[2:], strict=False)}
    assert gaps <= {50, 51}, gaps          # 1 ms: millis() granularity of the loop
    link.set_valves(False, True)
    state = emu.pin_state()
    assert (state.fill_open, state.drain_open) == (False, True)
    link.set_telemetry_period(0)            # streaming off
    link.poll()
    time.sleep(0.3)
    assert not [f for f in link.poll() if isinstance(f, Telemetry)]


def test_link_loss_drain_starts_when_host_silent_and_ends_on_valid_command(uno):
    emu, link = uno
    timeout_ms = 500
    period_ms = protocol.TELEMETRY_PERIOD_MS_MIN
    emu.set_adc0_voltage(DEPTH_12M_V)                   # under water: it must drain
    link.set_telemetry_period(period_ms)
    link.set_valves(True, False)
    link.set_watchdog(timeout_ms)
    link.set_pump(+1, 12000)                 # last valid command: the host now goes silent
    after_cmd = link.wait_for_telemetry(1.0)
    assert not after_cmd.failsafe_active and after_cmd.pump_pwm > 0
    fired = link.wait_for_telemetry(2.0, lambda t: t.failsafe_active)
    # The command came at most one telemetry period before `after_cmd`; the failsafe frame
    # is at most one period after the firing instant: the delay is timeout +- one period.
    delay_ms = fired.uno_time_ms - after_cmd.uno_time_ms
    assert timeout_ms - period_ms <= delay_ms <= timeout_ms + period_ms + 2
    assert fired.autonomy == Autonomy.LINK_LOSS_DRAIN
    # the host's fill stopped at once, drain open; the pump drains after the valve settles
    assert (fired.fill_valve_open, fired.drain_valve_open) == (False, True)
    assert fired.pump_direction in (0, -1)
    draining = link.wait_for_telemetry(1.0, lambda t: t.pump_pwm > 0)
    assert (draining.pump_direction, draining.pump_pwm) == (
        -1, board.pump_pwm_for_mv(board.PUMP_MV_MAX))
    pins = emu.pin_state()
    assert pins.pump_duty > 0.9 and not pins.pump_dir_high and not pins.fill_open
    assert pins.drain_open and pins.led

    link.heartbeat()                          # any valid command ends it
    cleared = link.wait_for_telemetry(1.0)
    assert not cleared.failsafe_active and cleared.autonomy == Autonomy.HOST
    # pump off, valves closed: the host commands from a known state
    assert (cleared.pump_pwm, cleared.fill_valve_open, cleared.drain_valve_open) == (
        0, False, False)
    pins = emu.pin_state()
    assert not pins.led
    assert pins.resets == 0                   # the 500 ms hardware watchdog never fired


def test_refused_command_does_not_feed_the_watchdog(uno):
    emu, link = uno
    link.set_telemetry_period(protocol.TELEMETRY_PERIOD_MS_MIN)
    link.set_watchdog(protocol.WATCHDOG_MS_MIN)
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:        # a host sending only garbage is a silent host
        link.send_raw(codec.frame_line("P", [1, 1, 99]))
        time.sleep(0.02)
    assert link.wait_for_telemetry(1.0).failsafe_active
