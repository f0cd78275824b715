"""The Uno firmware's depth guard for a vehicle: profile depths -> vbs_uno.guard.GuardConfig.

The profile's ``limits:`` keys (units and ranges in vbs_sim.profile.LimitsParams):
``guard_fill_floor_depth_m``, ``guard_warning_depth_m``, ``guard_critical_depth_m``,
``guard_surface_depth_m``, ``guard_persist_s``, ``guard_dry_run_s``, ``guard_release_depth_m``
(the drop weight's release depth), ``guard_release_drain_s``. Each depth becomes the
count the Uno's ADC reads there without noise (transducer eq. 10 inverted, then the
ATmega328P conversion floor(V 2^bits / V_ref), vbs_sim.sensors): the firmware compares the
mean of its 16x reading with it (deeper = more counts).

    python -m vbs_sim.uno_guard                         # the levels of the default profile
    python -m vbs_sim.uno_guard --header auv_3m > src/vbs_uno/firmware/guard_gen.h

The firmware Makefile regenerates ``guard_gen.h`` with the second form (GUARD_PROFILE=...);
the committed one is the default profile's (tests/test_protocol_header.py checks it).
"""
from __future__ import annotations

import argparse
import sys

from vbs_uno.c_header import guard_header
from vbs_uno.guard import GuardConfig

from vbs_sim.profile import DEFAULT_PROFILE, ProfileError, VehicleProfile, load_profile
from vbs_sim.sensors import PressureTransducer, voltage_to_adc_counts

MS_PER_S = 1000.0
DEPTH_KEYS = {"warn_counts": "guard_warning_depth_m",
              "critical_counts": "guard_critical_depth_m",
              "fill_floor_counts": "guard_fill_floor_depth_m",
              "surface_counts": "guard_surface_depth_m",
              "release_counts": "guard_release_depth_m"}


def adc_counts_at_depth(profile: VehicleProfile, depth_m: float) -> int:
    """The noise-free single conversion of the transducer output at `depth_m` [m]."""
    transducer = PressureTransducer.from_profile(profile)
    sea = profile.sea
    p_abs = sea.atmospheric_pressure_pa + sea.density_kgpm3 * sea.gravity_mps2 * depth_m
    return voltage_to_adc_counts(transducer.ideal_voltage_v(p_abs), transducer.adc_vref_v,
                                 transducer.adc_bits)


def depth_at_counts(profile: VehicleProfile, counts: float) -> float:
    """[m] what the host reads for a mean count (eq. 9-11), for reports of the levels."""
    transducer = PressureTransducer.from_profile(profile)
    return transducer.counts_to_depth_m(counts, profile.sea.density_kgpm3,
                                        profile.sea.gravity_mps2)


def guard_config(profile: VehicleProfile) -> GuardConfig:
    """The guard configuration the firmware for this vehicle is built with. ProfileError
    names the limits key when the levels collapse into the same ADC count or are out of
    order."""
    limits = profile.limits
    counts = {name: adc_counts_at_depth(profile, getattr(limits, key))
              for name, key in DEPTH_KEYS.items()}
    try:
        return GuardConfig(**counts, persist_ms=round(limits.guard_persist_s * MS_PER_S),
                           dry_ms=round(limits.guard_dry_run_s * MS_PER_S),
                           release_drain_ms=round(limits.guard_release_drain_s * MS_PER_S))
    except ValueError as exc:
        depths = ", ".join(f"limits.{key} = {getattr(limits, key)} m -> {counts[name]} counts"
                           for name, key in DEPTH_KEYS.items())
        raise ProfileError(f"{exc} ({depths}; one count is about "
                           f"{depth_at_counts(profile, 1) - depth_at_counts(profile, 0):.2f} m)"
                           ) from None


def header_text(profile: VehicleProfile) -> str:
    """firmware/guard_gen.h for this vehicle."""
    config = guard_config(profile)
    limits = profile.limits
    comments = {name: f"{getattr(limits, key):g} m (limits.{key})"
                for name, key in DEPTH_KEYS.items()}
    comments["persist_ms"] = f"limits.guard_persist_s = {limits.guard_persist_s:g} s"
    comments["dry_ms"] = f"limits.guard_dry_run_s = {limits.guard_dry_run_s:g} s"
    comments["release_drain_ms"] = (f"limits.guard_release_drain_s = "
                                    f"{limits.guard_release_drain_s:g} s")
    return guard_header(config, profile.name, comments)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vbs_sim.uno_guard",
                                     description="The Uno firmware's depth guard levels")
    parser.add_argument("profile", nargs="?", default=DEFAULT_PROFILE,
                        help="profile name or YAML path")
    parser.add_argument("--header", action="store_true", help="print firmware/guard_gen.h")
    args = parser.parse_args(argv)
    try:
        profile = load_profile(args.profile)
        if args.header:
            sys.stdout.write(header_text(profile))
            return 0
        config = guard_config(profile)
    except ProfileError as exc:
        print(f"uno_guard: {exc}", file=sys.stderr)
        return 2
    for name, key in DEPTH_KEYS.items():
        value = getattr(config, name)
        print(f"{name:18s} {value:5d} counts  (limits.{key} = "
              f"{getattr(profile.limits, key):g} m; the host reads {depth_at_counts(profile, value):.2f} m)")
    print(f"persist_ms         {config.persist_ms:5d} ms\ndry_ms             {config.dry_ms:5d} ms")
    print(f"release_drain_ms   {config.release_drain_ms:5d} ms")
    print(f"crc                 0x{config.crc():02X}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
