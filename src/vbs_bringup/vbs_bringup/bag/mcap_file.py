"""Whether an MCAP file is complete: its magic at both ends and a footer whose summary lies
inside the file, read from the file's two ends alone (no MCAP parsing, no bag reader: the
recorder and the repair check their files with it)."""
from __future__ import annotations

from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LENGTH = 1 + 8 + 8 + 8 + 4  # opcode, record length, summary start, offset start, crc


def check_mcap_file(path: Path) -> str | None:
    """Why an MCAP file cannot be read as a complete file, or None if it is intact."""
    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC) + _FOOTER_LENGTH:
        return f"truncated: only {size} bytes, smaller than an empty MCAP file"
    with open(path, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            return "not an MCAP file (no MCAP magic at the start)"
        f.seek(size - len(MCAP_MAGIC) - _FOOTER_LENGTH)
        tail = f.read()
    if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or tail[0] != 0x02:
        return (f"truncated or damaged: no MCAP footer at the end of its {size} bytes "
                "(was the writer killed before closing the bag?)")
    summary_start = int.from_bytes(tail[9:17], "little")
    if summary_start > size:
        return f"damaged: footer points to a summary at byte {summary_start} past the end"
    return None
