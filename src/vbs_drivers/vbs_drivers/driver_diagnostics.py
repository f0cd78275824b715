"""The driver's /diagnostics statuses, from DriverCore's state and the backend's LinkHealth.
No ROS in here (the node turns DiagStatus into diagnostic_msgs).

| name | level | says |
|---|---|---|
| `vbs_driver: link` | ERROR link down; ERROR guard CRC mismatch; WARN the Uno's autonomy (link-loss drain, guard drain, safe hold) or guard level | backend, frames, errors, firmware version, the Uno's autonomy/guard/pulse states, uptime, guard levels + CRC match (serial) |
| `vbs_driver: lifecycle` | WARN not armed | armed, lifecycle state |
| `vbs_driver: commands` | WARN stale/none/rejected | counts, stale failsafe, limited_by, rates, steps |
| `vbs_driver: authority` | WARN a second publisher / refusals | owner, publishers of the command topics, refused per source |
| `vbs_driver: failsafes` | ERROR any latched | each latched reason with its detail and whether its condition is gone (clearable) |
| `vbs_driver: interlocks` | WARN any active | active interlocks and the directions they block |
| `vbs_driver: no_return` | WARN when the present state would stop deeper than the limit | margin to the no-return depth, fill allowance, stop depth, excess, velocity |
| `vbs_driver: pump_proof` | ERROR drain path dead (`pump_no_flow`); WARN unproven with no allowance left (fills past the ceiling, and past its few grams, wait for a proof) | proven for [s], ceiling, allowance, proofs passed/failed, dry pulses, refreshes, the last verdict |
| `vbs_driver: drop_weight` | ERROR released (the mission is over: ascending) | attached/released, reason, time, detail, the Uno's latch, the flooding check (inflow vs the pump's drain), thresholds |
| `vbs_driver: calibration` | WARN no file | the calibration record in use |
| `vbs_driver: estimates` | OK | depth, water, percent, recovered water |
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from vbs_uno.board import pump_voltage_for_pwm

from vbs_drivers import calibration_procedures as procedures
from vbs_drivers.backends.base import LinkHealth

OK, WARN, ERROR, STALE = 0, 1, 2, 3   # diagnostic_msgs/DiagnosticStatus levels
AUTONOMY_NAMES = {0: "HOST", 1: "LINK_LOSS_DRAIN", 2: "GUARD_DRAIN", 3: "SAFE_HOLD"}
GUARD_NAMES = {0: "OK", 1: "WARNING", 2: "CRITICAL"}
PULSE_NAMES = {0: "NONE", 1: "VALVE", 2: "PUMP"}
GUARD_LEVELS = {"warn_counts": "warning", "critical_counts": "critical",
                "fill_floor_counts": "fill_floor", "surface_counts": "surface",
                "release_counts": "drop_weight_release"}
DROP_NAMES = {0: "ATTACHED", 1: "HOST", 2: "DEPTH", 3: "GUARD_DRAIN"}   # protocol.DropWeight


@dataclass(frozen=True)
class DiagStatus:
    name: str
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


def _fmt(x: float, spec: str = ".3f") -> str:
    return format(x, spec) if math.isfinite(x) else str(x)


def link_status(core: Any, link: LinkHealth) -> DiagStatus:
    frame = core._last_frame
    values = {
        "backend": link.backend, "state": link.state, "frames": str(link.frames),
        "malformed_lines": str(link.malformed_lines), "naks": str(link.naks),
        "timeouts": str(link.timeouts), "unmatched_replies": str(link.unmatched_replies),
        "reconnects": str(link.reconnects), "commands_sent": str(link.commands_sent),
        "pulses_sent": str(link.pulses_sent),
        "seconds_since_frame": f"{link.seconds_since_frame:.3f}",
        "dropped_frames": str(core.converter.dropped_frames),
        "firmware_version": link.firmware_version, "last_error": link.last_error,
    }
    guard_match = link.guard_crc_match           # serial backend (protocol 2, G command)
    guard = link.guard_config
    if guard is not None:
        model = core.converter.model
        for name, label in GUARD_LEVELS.items():   # as depths, read as the driver reads
            counts = getattr(guard, name)
            values[f"guard_{name}"] = str(counts)
            depth = (model.counts_to_voltage(counts) - model.offset_v) * \
                model.slope_mpa_per_v * 1e6 / (model.water_density_kgpm3 * model.gravity_mps2)
            values[f"guard_{label}_depth_m"] = f"{depth:.2f}"
        values["guard_persist_ms"] = str(guard.persist_ms)
        values["guard_dry_ms"] = str(guard.dry_ms)
        values["guard_release_drain_ms"] = str(guard.release_drain_ms)
    if link.guard_crc is not None:
        values["guard_crc"] = f"0x{link.guard_crc:02x}"
    values["guard_crc_match"] = "unchecked" if guard_match is None else str(guard_match)
    autonomy = 0
    if frame is not None:
        autonomy = frame.autonomy_state
        values.update({
            "firmware_failsafe": str(frame.failsafe_active),
            "firmware_rejected_commands": str(frame.rejected_commands),
            "pump_pwm": str(frame.pump_pwm),
            "pump_voltage_v_from_pwm": f"{pump_voltage_for_pwm(frame.pump_pwm):.2f}",
            "uno_autonomy": AUTONOMY_NAMES.get(frame.autonomy_state, str(frame.autonomy_state)),
            "uno_guard": GUARD_NAMES.get(frame.guard_level, str(frame.guard_level)),
            "uno_pulse": PULSE_NAMES.get(frame.pulse_state, str(frame.pulse_state)),
            "uno_net_flow_pulses": str(frame.net_flow_pulses),
            "uno_uptime_s": f"{frame.uno_time_ms / 1000.0:.1f}"})
    if guard_match is False:
        level, msg = ERROR, ("firmware guard configuration CRC differs from the profile's: "
                             "built for another vehicle, the driver will not arm"
                             + ("" if link.connected else f"; link {link.state}"))
    elif not link.connected:
        level, msg = ERROR, f"link {link.state}"
    elif autonomy:
        level, msg = WARN, f"Uno autonomy: {AUTONOMY_NAMES.get(autonomy, autonomy)}"
    elif frame is not None and frame.failsafe_active:
        level, msg = WARN, "firmware failsafe active"
    elif frame is not None and frame.guard_level:
        level, msg = WARN, f"Uno depth guard {GUARD_NAMES.get(frame.guard_level)}"
    else:
        level, msg = OK, "streaming"
    return DiagStatus("vbs_driver: link", level, msg, values)


def command_statuses(core: Any) -> list[DiagStatus]:
    st = core.allocator.status
    out = [DiagStatus("vbs_driver: lifecycle", OK if core.armed else WARN,
                      "armed" if core.armed else "not active: holding, commands not obeyed",
                      {"armed": str(core.armed)})]
    new_rejects = st.rejected_count - core._diag_rejected
    core._diag_rejected = st.rejected_count
    if core.stale_active:
        level, msg = WARN, (f"failsafe: ballast commands stale > "
                            f"{core.params['command_timeout_s']} s, action "
                            f"{core.params['failsafe_action']}")
    elif core.last_ballast_ns is None:
        level, msg = WARN, ("no ballast command yet: " +
                            ("the Uno's drain goes on" if core.uno_drain_seen else "holding"))
    elif new_rejects:
        level, msg = WARN, f"{new_rejects} command(s) rejected: {st.last_reject_reason}"
    else:
        level, msg = OK, "commands fresh"
    out.append(DiagStatus("vbs_driver: commands", level, msg, {
        "accepted": str(st.accepted_count), "rejected": str(st.rejected_count),
        "last_reject_reason": st.last_reject_reason,
        "failsafe_active": str(core.failsafe_active),
        "failsafe_count": str(core.failsafe_count),
        "ignored_during_calibration": str(core.ignored_during_calibration),
        "limited_by": st.limited_by,
        "wanted_rate_kg_s": f"{st.wanted_rate_kg_s:.5f}",
        "allocated_rate_kg_s": f"{st.allocated_rate_kg_s:.5f}",
        "sequencer_phase": core.allocator.sequencer.state.phase.value,
        "last_step_id": str(st.last_step_id), "last_step_mass_kg": f"{st.last_step_mass_kg:.5f}",
        "pulses_started": str(st.pulses_started), "pulse_active": str(st.pulse_active)}))
    a = core.authority.status
    others = core.authority.second_publishers()
    if others:
        level, msg = WARN, f"second publisher(s) refused: {', '.join(others)}"
    elif a.refused:
        level, msg = WARN, f"refused: {a.last_refusal}"
    else:
        level, msg = OK, f"owner {a.owner}" if a.owner else "no owner yet"
    out.append(DiagStatus("vbs_driver: authority", level, msg, {
        "owner": a.owner, "handovers": str(a.handovers), "last_refusal": a.last_refusal,
        **{f"publishers {t}": ",".join(p) for t, p in a.publishers.items()},
        **{f"refused {s}": str(n) for s, n in a.refused.items()}}))
    return out


def safety_statuses(core: Any) -> list[DiagStatus]:
    mon = core.monitor
    latched = mon.latched
    values = {"reasons": core.failsafe_reason, "unusable_frames": str(mon.unusable_frames),
              **{f"fired {r}": str(n) for r, n in mon.fired_count.items()}}
    for r, latch in latched.items():
        values[f"{r}"] = (f"{latch.detail} (since {latch.since_s:.2f} s; "
                          f"{'present' if r in mon.active else 'gone: clear_failsafe'})")
    if latched:
        level, msg = ERROR, f"latched, ascending: {', '.join(latched)}"
    elif mon.active:
        level, msg = WARN, f"condition present: {', '.join(sorted(mon.active))}"
    else:
        level, msg = OK, "none"
    out = [DiagStatus("vbs_driver: failsafes", level, msg, values)]
    st = core.allocator.status
    names = sorted(st.active_interlocks)
    out.append(DiagStatus("vbs_driver: interlocks", WARN if names else OK,
                          ", ".join(names) if names else "none active",
                          {n: ",".join(str(d) for d in sorted(ds))
                           for n, ds in st.active_interlocks.items()}))
    r, guard = core.recovery.state, core.recovery
    past = r.fill_allowance_kg < 0.0 and r.excess_kg > 0.0
    out.append(DiagStatus(
        "vbs_driver: no_return", WARN if past else OK,
        (f"an emergency drain now would stop at {_fmt(r.stop_depth_m, '.1f')} m, past "
         f"{guard.stop_limit_m:.1f} m" if past else
         f"margin {_fmt(r.margin_m, '.1f')} m"),
        {"no_return_margin_m": _fmt(r.margin_m, ".2f"),
         "fill_allowance_kg": _fmt(r.fill_allowance_kg, ".4f"),
         "stop_depth_m": _fmt(r.stop_depth_m, ".2f"), "excess_kg": _fmt(r.excess_kg, ".4f"),
         "velocity_mps": _fmt(r.velocity_mps, ".3f"), "stop_limit_m": f"{guard.stop_limit_m:.1f}",
         "delay_s": f"{guard.cfg.delay_s:.1f}"}))
    frame, tank = core._last_frame, core._last_tank
    if frame is not None and tank is not None:
        level, msg, values = core.proof.status(frame.stamp_s, tank.water_mass_kg,
                                               core._last_reading.proof_allowance_kg)
        out.append(DiagStatus("vbs_driver: pump_proof", level, msg, values))
    out.append(drop_weight_status(core))
    return out


def drop_weight_status(core: Any) -> DiagStatus:
    p, frame = core.drop_weight, core._last_frame
    uno = DROP_NAMES.get(frame.drop_weight_state, "?") if frame is not None else "no frame"
    values = {"released": str(p.released), "reason": p.reason, "detail": p.detail,
              "released_t_s": _fmt(p.released_t_s, ".2f"), "uno_latch": uno,
              "flooding_kgps": f"{p.flooding_kgps:.4f}",
              "pump_drain_kgps": _fmt(p.pump_drain_kgps, ".4f"),
              **{f"drop_weight.{k}": str(v) for k, v in vars(p.cfg).items()}}
    if p.released:
        return DiagStatus("vbs_driver: drop_weight", ERROR,
                          f"released ({p.reason}) at {p.released_t_s:.1f} s: {p.detail}; "
                          "ascending, the mission is over", values)
    return DiagStatus("vbs_driver: drop_weight", WARN if uno != "ATTACHED" and frame else OK,
                      "attached", values)


def other_statuses(core: Any) -> list[DiagStatus]:
    c = core.calibration
    model = core.converter.model
    out = [DiagStatus(
        "vbs_driver: calibration", OK if c.loaded else WARN,
        ("loaded " + c.path if c.loaded else "no calibration file: profile values")
        + f" ({c.summary()})",
        {"file": c.path, "loaded": str(c.loaded),
         "pressure_offset_v": f"{model.offset_v:.5f}",
         "adc_conversion": model.conversion,
         "pulses_per_litre": f"{model.pulses_per_litre:.3f}",
         "pump_curve_points": str(len(c.pump_curve_voltage_v)),
         "allocator_pump_curve": type(core.allocator.pump).__name__,
         **{f"updated_{k}": v for k, v in c.updated.items()},
         "running": (procedures.KIND_NAMES[core.procedure.kind]
                     if core.procedure is not None else "")})]
    pressure, tank = core._last_pressure, core._last_tank
    if pressure is not None and tank is not None:
        flow = core.converter.flow
        out.append(DiagStatus("vbs_driver: estimates", OK, "ok", {
            "depth_m": f"{pressure.depth_m:.3f}",
            "depth_std_m": f"{math.sqrt(pressure.depth_variance_m2):.4f}",
            "pressure_pa": f"{pressure.absolute_pa:.1f}",
            "water_mass_kg": f"{tank.water_mass_kg:.4f}",
            "water_mass_std_kg": f"{math.sqrt(tank.water_mass_variance_kg2):.4f}",
            "ballast_percent": f"{core.scale.mass_to_percent(tank.water_mass_kg):.2f}",
            "initial_water_at": flow.initial_at,
            "recovered_from_uno_kg": f"{flow.recovered_kg:.4f}",
            "signed_flow_count": str(flow.signed),
            "flow_counter_resets": str(flow.counter_resets),
            "unattributed_pulses": str(flow.unattributed_pulses)}))
    return out


def driver_diagnostics(core: Any, link: LinkHealth) -> list[DiagStatus]:
    """Every status, in the table's order (call with the core's lock held)."""
    return [link_status(core, link), *command_statuses(core), *safety_statuses(core),
            *other_statuses(core)]
