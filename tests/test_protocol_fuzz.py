"""Property tests of the host parser: random bytes, truncated frames, corrupted frames and
bad checksums never raise and never turn into an actuation command that was not sent."""
from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from vbs_uno.frames import (
    ACTUATION_FRAMES,
    Ack,
    GuardRequest,
    Heartbeat,
    Nak,
    ProtocolError,
    PumpPulse,
    SetPump,
    SetValves,
    SetWatchdog,
    Telemetry,
    ValvePulse,
)

from vbs_uno import board, codec, protocol

NON_ACTUATION = st.one_of(
    st.builds(Heartbeat, st.integers(0, protocol.SEQ_MAX)),
    st.builds(SetWatchdog, st.integers(0, protocol.SEQ_MAX),
              st.integers(protocol.WATCHDOG_MS_MIN, protocol.WATCHDOG_MS_MAX)),
    st.builds(Telemetry, st.integers(0, protocol.U32_MAX), st.integers(0, protocol.U32_MAX),
              st.integers(0, 16 * 1023), st.just(16), st.integers(0, protocol.U32_MAX),
              st.integers(protocol.I32_MIN, protocol.I32_MAX),
              st.integers(0, 255), st.integers(-1, 1), st.booleans(), st.booleans(),
              st.integers(0, 3), st.integers(0, 2), st.integers(0, 2),
              st.integers(0, protocol.U32_MAX)),
    st.builds(GuardRequest, st.integers(0, protocol.SEQ_MAX)),
    st.builds(Ack, st.integers(0, protocol.SEQ_MAX), st.just("P"), st.tuples(st.integers(0, 255))),
    st.builds(Nak, st.integers(-1, protocol.SEQ_MAX), st.sampled_from(list(protocol.Reason))),
)
FRAMES = st.one_of(
    st.builds(SetPump, st.integers(0, protocol.SEQ_MAX), st.just(1),
              st.integers(board.PUMP_MV_MIN, board.PUMP_MV_MAX)),
    st.builds(SetValves, st.integers(0, protocol.SEQ_MAX), st.booleans(), st.booleans()),
    st.builds(ValvePulse, st.integers(0, protocol.SEQ_MAX), st.sampled_from([-1, 1]),
              st.integers(protocol.PULSE_MS_MIN, protocol.PULSE_MS_MAX)),
    st.builds(PumpPulse, st.integers(0, protocol.SEQ_MAX), st.sampled_from([-1, 1]),
              st.integers(board.PUMP_MV_MIN, board.PUMP_MV_MAX),
              st.integers(protocol.PULSE_MS_MIN, protocol.PULSE_MS_MAX)),
    NON_ACTUATION,
)
FUZZ = settings(max_examples=300, deadline=None)


def _is_actuation(result) -> bool:
    return isinstance(result, ACTUATION_FRAMES)


@FUZZ
@given(st.binary(max_size=200))
def test_random_bytes_never_raise_and_never_actuate(data):
    for parse in (codec.parse_line, codec.parse_command):
        result = parse(data)
        assert isinstance(result, ProtocolError) or result == codec.parse_line(codec.encode(result))
        assert not _is_actuation(result)


@FUZZ
@given(st.lists(st.binary(max_size=60), max_size=10))
def test_frame_reader_survives_any_byte_stream(chunks):
    reader = codec.FrameReader(max_len=protocol.REPORT_LINE_MAX)
    for chunk in chunks:
        for item in reader.feed(chunk):
            assert isinstance(item, ProtocolError) or type(item).__name__ in {
                "SetPump", "SetValves", "SetTelemetryPeriod", "SetWatchdog", "Heartbeat",
                "SampleRequest", "ValvePulse", "PumpPulse", "GuardRequest", "Banner",
                "Telemetry", "Ack", "Nak"}


@FUZZ
@given(FRAMES, st.data())
def test_truncated_frames_are_errors(frame, data):
    line = codec.encode(frame).rstrip(b"\n")
    cut = data.draw(st.integers(0, len(line) - 1))
    assert isinstance(codec.parse_line(line[:cut]), ProtocolError)


@FUZZ
@given(FRAMES, st.data())
def test_single_corrupted_byte_is_detected(frame, data):
    # CRC-8 detects every error burst of <= 8 bits, i.e. any single changed byte of the body;
    # a changed checksum digit cannot match either (only a hex letter's case may change).
    line = bytearray(codec.encode(frame).rstrip(b"\n"))
    i = data.draw(st.integers(0, len(line) - 1))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != line[i]))
    line[i] = new
    result = codec.parse_line(bytes(line))
    assert isinstance(result, ProtocolError) or result == frame
    assert not _is_actuation(result) or result == frame


@FUZZ
@given(FRAMES, st.integers(0, 255))
def test_any_wrong_checksum_is_refused(frame, crc):
    line = codec.encode(frame)
    body = line[1:-4]
    if crc == protocol.crc8(body):
        crc ^= 0x01
    result = codec.parse_line(b"$" + body + b"*" + f"{crc:02X}".encode() + b"\n")
    assert isinstance(result, ProtocolError) and result.reason is protocol.Reason.BAD_CHECKSUM


@FUZZ
@given(NON_ACTUATION, st.lists(st.tuples(st.integers(0, 200), st.integers(0, 255)), min_size=1, max_size=6))
def test_corrupted_reports_never_become_actuation_commands(frame, edits):
    line = bytearray(codec.encode(frame))
    for pos, value in edits:
        line[pos % len(line)] = value
    assert not _is_actuation(codec.parse_line(bytes(line)))
    assert not _is_actuation(codec.parse_command(bytes(line)))
