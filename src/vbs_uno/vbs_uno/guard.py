"""The firmware's depth guard configuration: build configuration, not a run-time setting.

The levels are 10-bit ADC counts of the mean of the firmware's 16x A0 reading (the reading
the ADC gives at that depth, noise free: `vbs_sim.uno_guard.guard_config(profile)` computes
them from the vehicle profile's depths). Deeper is more counts:

- ``warn_counts``, ``critical_counts``: past the level (mean >= counts) for ``persist_ms``
  raises the guard level to WARNING / CRITICAL; CRITICAL starts GUARD_DRAIN;
- ``fill_floor_counts``: a fill command while the reading is at or past it is NAKed
  REFUSED (and a running fill is stopped);
- ``surface_counts``: at or above the surface (mean <= counts) for ``persist_ms``: the
  link-loss drain has surfaced;
- ``persist_ms``: persistence filter of every level (also for the way back above warning);
- ``dry_ms``: an autonomous drain whose pump ran this long with no flow pulse stops
  (tank empty, or nothing moves);
- ``release_counts``: past it (mean >= counts) for ``persist_ms`` the firmware releases the
  drop weight (protocol.DropWeight.DEPTH), in every autonomy state;
- ``release_drain_ms``: a GUARD_DRAIN that has run this long while the reading is not
  shallower (fewer counts) than at its start releases it (DropWeight.GUARD_DRAIN).

The firmware gets it as the generated header ``firmware/guard_gen.h`` (`guard_header`),
reports its CRC-8 in the banner and the values in the ACK of ``G``; the host compares the
CRC with the one of the configuration it computes from its own profile.
Standard library only.
"""
from __future__ import annotations

from dataclasses import astuple, dataclass, fields

from vbs_uno.protocol import GUARD_FIELDS, crc8


@dataclass(frozen=True)
class GuardConfig:
    warn_counts: int
    critical_counts: int
    fill_floor_counts: int
    surface_counts: int
    persist_ms: int
    dry_ms: int
    release_counts: int
    release_drain_ms: int

    def __post_init__(self):
        for spec, value in zip(GUARD_FIELDS, astuple(self), strict=True):
            if not isinstance(value, int) or not spec.lo <= value <= spec.hi:
                raise ValueError(f"guard {spec.name} = {value!r}: allowed integer "
                                 f"[{spec.lo}, {spec.hi}]")
        if not (self.surface_counts < self.fill_floor_counts <= self.warn_counts
                < self.critical_counts < self.release_counts):
            raise ValueError(
                "guard levels must be ordered surface < fill floor <= warning < critical "
                f"< release (counts {self.surface_counts}, {self.fill_floor_counts}, "
                f"{self.warn_counts}, {self.critical_counts}, {self.release_counts})")

    def wire_values(self) -> tuple[int, ...]:
        """The values in wire order (the G ACK, before the CRC)."""
        return astuple(self)

    def wire_text(self) -> bytes:
        """The bytes the CRC covers: the values as comma-joined decimals (the firmware
        formats the same string from its constants)."""
        return ",".join(str(v) for v in self.wire_values()).encode("ascii")

    def crc(self) -> int:
        """CRC-8/SMBus of `wire_text` (banner `guard_crc`, last value of the G ACK)."""
        return crc8(self.wire_text())

    @classmethod
    def from_wire(cls, values: tuple[int, ...] | list[int]) -> GuardConfig:
        return cls(*values)


GUARD_FIELD_NAMES = tuple(f.name for f in fields(GuardConfig))
assert GUARD_FIELD_NAMES == tuple(spec.name for spec in GUARD_FIELDS)
