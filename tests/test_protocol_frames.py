"""Host side of the Uno line protocol (vbs_uno.protocol, .frames, .codec, .board and
vbs_drivers.link): encoding, parsing, the line assembler, the PWM conversion and the
one-command-in-flight link. No hardware, no emulator."""
from __future__ import annotations

import threading

import pytest
from vbs_drivers.link import CommandRejected, CommandTimeout, UnoLink
from vbs_uno.frames import (
    Ack,
    Banner,
    DropWeightRelease,
    GuardRequest,
    Heartbeat,
    Nak,
    ProtocolError,
    PumpPulse,
    Reason,
    SampleRequest,
    SetPump,
    SetTelemetryPeriod,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)
from vbs_uno.guard import GuardConfig

from vbs_uno import board, codec, protocol

ALL_FRAMES = [
    SetPump(1, +1, 12000), SetPump(2, -1, board.PUMP_MV_MIN), SetPump(3, 0, 0),
    SetValves(4, True, False), SetTelemetryPeriod(5, 0), SetTelemetryPeriod(6, 20),
    SetWatchdog(7, protocol.WATCHDOG_MS_MAX), Heartbeat(protocol.SEQ_MAX), SampleRequest(9, 64),
    ValvePulse(15, +1, 1), ValvePulse(16, -1, protocol.PULSE_MS_MAX),
    PumpPulse(17, -1, board.PUMP_MV_MAX, 12), PumpPulse(18, +1, board.PUMP_MV_MIN, 1),
    GuardRequest(19), DropWeightRelease(24),
    Banner(protocol.FIRMWARE_VERSION, protocol.PROTOCOL_VERSION, board.MCUSR_WDRF, 14800, 16,
           0x63),
    Telemetry(protocol.U32_MAX, protocol.U32_MAX, 16 * 1023, 16, protocol.U32_MAX,
              protocol.I32_MIN, 255, -1, True, True, 3, 2, 2, protocol.U32_MAX,
              max(protocol.DropWeight)),
    Telemetry(1, 2, 16 * 400, 16, 7, protocol.I32_MAX, 0, 0, False, False, 0, 0, 0, 0),
    Ack(10, "P", (207,)), Ack(11, "V"), Ack(12, "H", (2000, 100)), Ack(13, "S", (4, 40, 9, 11)),
    Ack(20, "O"), Ack(21, "U", (241,)), Ack(22, "G", (416, 421, 413, 103, 2000, 3000, 437, 20000, 0x15)),
    Ack(25, "D", (int(protocol.DropWeight.HOST),)),
    Nak(protocol.SEQ_UNKNOWN, Reason.BAD_CHECKSUM), Nak(14, Reason.OUT_OF_RANGE),
    Nak(23, Reason.REFUSED),
]


def test_crc8_is_the_smbus_crc():
    # published check value of CRC-8/SMBUS (poly 0x07, init 0) over "123456789"
    assert protocol.crc8(b"123456789") == 0xF4


@pytest.mark.parametrize("frame", ALL_FRAMES, ids=lambda f: type(f).__name__)
def test_every_frame_type_roundtrips_through_encode_and_parse(frame):
    line = codec.encode(frame)
    assert line.endswith(b"\n") and line.startswith(
        f"$VBS{protocol.PROTOCOL_VERSION},".encode())
    assert codec.parse_line(line) == frame
    assert codec.parse_line(line.replace(b"\n", b"\r\n")) == frame


def test_commands_fit_the_uno_receive_buffer_and_reports_the_line_limit():
    longest = codec.encode(PumpPulse(protocol.SEQ_MAX, -1, board.PUMP_MV_MAX,
                                     protocol.PULSE_MS_MAX))
    assert len(longest) <= protocol.COMMAND_LINE_MAX + 1 < board.UNO_RX_BUFFER_BYTES
    widest = codec.encode(Telemetry(protocol.U32_MAX, protocol.U32_MAX, 64 * 1023, 64,
                                    protocol.U32_MAX, protocol.I32_MIN, 255, -1, True, True, 3,
                                    2, 2, protocol.U32_MAX, max(protocol.DropWeight)))
    assert len(widest) - 1 <= protocol.REPORT_LINE_MAX


def test_guard_config_crc_covers_its_values_in_wire_order():
    guard = GuardConfig(416, 421, 413, 103, 2000, 3000, 437, 20000)
    assert guard.wire_text() == b"416,421,413,103,2000,3000,437,20000"
    assert guard.crc() == protocol.crc8(guard.wire_text())
    assert GuardConfig.from_wire(guard.wire_values()) == guard
    assert GuardConfig(417, 421, 413, 103, 2000, 3000, 437, 20000).crc() != guard.crc()
    assert GuardConfig(416, 421, 413, 103, 2000, 3000, 438, 20000).crc() != guard.crc()
    with pytest.raises(ValueError, match="ordered"):
        GuardConfig(421, 416, 413, 103, 2000, 3000, 437, 20000)
    with pytest.raises(ValueError, match="ordered"):      # the release is past critical
        GuardConfig(416, 421, 413, 103, 2000, 3000, 421, 20000)
    with pytest.raises(ValueError, match="persist_ms"):
        GuardConfig(416, 421, 413, 103, 50, 3000, 437, 20000)


@pytest.mark.parametrize("frame, field", [
    (SetPump(1, 1, 8999), "voltage_mv"), (SetPump(1, 2, 12000), "direction"),
    (SetPump(1, 0, 12000), "direction 0"), (SetWatchdog(1, 100), "timeout_ms"),
    (ValvePulse(1, 1, 0), "ms"), (ValvePulse(1, 0, 10), "direction"),
    (PumpPulse(1, 1, 12000, protocol.PULSE_MS_MAX + 1), "ms"),
    (PumpPulse(1, -1, 0, 10), "voltage_mv"),
    (SetTelemetryPeriod(1, 10001), "period_ms"), (SampleRequest(1, 0), "count"),
    (Heartbeat(protocol.SEQ_MAX + 1), "seq"),
])
def test_encode_refuses_out_of_range_and_names_the_field(frame, field):
    with pytest.raises(ValueError, match=field):
        codec.encode(frame)


def test_parse_command_refuses_reports_and_parse_line_accepts_them():
    line = codec.encode(Nak(14, Reason.OUT_OF_RANGE))
    assert isinstance(codec.parse_line(line), Nak)
    err = codec.parse_command(line)
    assert isinstance(err, ProtocolError) and err.reason is Reason.UNKNOWN_TYPE


def test_nak_of_a_bad_command_carries_its_seq_only_when_trusted():
    out_of_range = codec.parse_command(codec.frame_line("W", [42, 5]))
    assert (out_of_range.reason, out_of_range.seq) == (Reason.OUT_OF_RANGE, 42)
    good = codec.encode(SetWatchdog(42, 1000))
    corrupted = good.replace(b"42", b"43")
    bad_crc = codec.parse_command(corrupted)
    assert (bad_crc.reason, bad_crc.seq) == (Reason.BAD_CHECKSUM, protocol.SEQ_UNKNOWN)


def test_telemetry_mean_and_sum_bound():
    t = codec.parse_line(codec.encode(next(f for f in ALL_FRAMES if isinstance(f, Telemetry))))
    assert t.pressure_adc == pytest.approx(1023.0)
    too_big = codec.frame_line("T", [0, 0, 16 * 1023 + 1, 16, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    assert codec.parse_line(too_big).reason is Reason.OUT_OF_RANGE


@pytest.mark.parametrize("voltage_mv", range(board.PUMP_MV_MIN, board.PUMP_MV_MAX + 1, 250))
def test_pwm_for_voltage_is_nearest_duty_step(voltage_mv):
    pwm = board.pump_pwm_for_mv(voltage_mv)
    volts = board.pump_voltage_for_pwm(pwm)
    step_v = board.PUMP_SUPPLY_MV / 1000.0 / (board.PWM_TOP + 1)
    assert abs(volts - voltage_mv / 1000.0) <= step_v / 2 + 1e-9   # rounding to one step


def test_line_assembler_splits_across_chunks_and_drops_overlong_lines():
    asm = codec.LineAssembler(max_len=10)
    assert asm.feed(b"abc") == []
    assert asm.feed(b"de\nfg") == [b"abcde"]
    assert asm.feed(b"h\n" + b"x" * 25) == [b"fgh"]
    assert asm.feed(b"yy\nok\n") == [None, b"ok"]
    assert asm.overlong_lines == 1


class FakeUno:
    """A port that answers each command line after `delay_reads` empty reads."""

    def __init__(self, reply=lambda cmd: Ack(cmd.seq, "H", (2000, 100)), delay_reads=2):
        self.reply, self.delay_reads = reply, delay_reads
        self.out = bytearray()
        self.in_flight = 0
        self.max_in_flight = 0
        self._pending: list[tuple[int, bytes]] = []
        self._lock = threading.Lock()

    def write(self, data: bytes) -> int:
        with self._lock:
            cmd = codec.parse_command(data)
            self.in_flight += 1
            self.max_in_flight = max(self.max_in_flight, self.in_flight)
            answer = self.reply(cmd)
            self._pending.append((self.delay_reads, codec.encode(answer) if answer else b""))
        return len(data)

    def read(self, size: int = 1) -> bytes:
        with self._lock:
            if not self._pending:
                return b""
            left, line = self._pending[0]
            if left > 0:
                self._pending[0] = (left - 1, line)
                return b""
            self._pending.pop(0)
            self.in_flight -= 1
            return line


def test_link_keeps_one_command_in_flight_across_threads():
    port = FakeUno()
    link = UnoLink(port)
    threads = [threading.Thread(target=lambda: [link.heartbeat() for _ in range(20)])
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert port.max_in_flight == 1


def test_link_raises_on_nak_and_times_out_without_reply():
    link = UnoLink(FakeUno(reply=lambda cmd: Nak(cmd.seq, Reason.OUT_OF_RANGE)))
    with pytest.raises(CommandRejected) as info:
        link.set_pump(+1, 12000)
    assert info.value.nak.reason is Reason.OUT_OF_RANGE
    silent = UnoLink(FakeUno(reply=lambda cmd: None))
    with pytest.raises(CommandTimeout):
        silent.heartbeat(timeout_s=0.05)
    assert silent.stats.timeouts == 1


def test_link_ignores_a_stale_ack_of_an_abandoned_command():
    link = UnoLink(FakeUno(reply=lambda cmd: Ack((cmd.seq - 1) % (protocol.SEQ_MAX + 1), "H",
                                                   (2000, 100))))
    with pytest.raises(CommandTimeout):
        link.heartbeat(timeout_s=0.05)
    assert link.stats.stale_acks == 1


def test_link_refuses_a_raw_line_larger_than_the_rx_buffer():
    link = UnoLink(FakeUno())
    with pytest.raises(ValueError, match="RX buffer"):
        link.send_raw(b"$" + b"x" * board.UNO_RX_BUFFER_BYTES + b"\n")
