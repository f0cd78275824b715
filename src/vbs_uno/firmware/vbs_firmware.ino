// VBS Arduino Uno firmware: pressure (A0, oversampled), hall flow pulses (INT0, total and
// signed net), pump PWM (Timer0 OC0B, fast PWM) and direction, fill/drain solenoids,
// telemetry, command protocol v3, millisecond valve/pump pulses (Timer2 1 kHz tick), and
// the autonomy that needs no host: link-loss drain with the pump to the surface, a depth
// guard on its own A0 reading (warning/critical with persistence, GUARD_DRAIN past
// critical, fills refused below the fill floor), safe hold, and the drop-weight release
// (D4, latched: the host's D, or by itself past the release depth or after a guard drain
// that does not make the vehicle rise). Protocol and every constant:
// docs/protocol.md, protocol_gen.h (src/vbs_uno/vbs_uno/c_header.py) and guard_gen.h (the
// vehicle's guard levels, `python -m vbs_sim.uno_guard --header`). The Python twin of this
// logic is src/vbs_uno/vbs_uno/firmware_model.py (tests/test_firmware_conformance.py holds
// them equal). Builds with `make` here or in the Arduino IDE (open this folder).
#include <Arduino.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdio.h>

#include "guard_gen.h"
#include "protocol_gen.h"
#include "vbs_command.h"

#if VBS_HW_WATCHDOG_MS == 500
#define HW_WDT_TIMEOUT WDTO_500MS
#elif VBS_HW_WATCHDOG_MS == 1000
#define HW_WDT_TIMEOUT WDTO_1S
#else
#error "VBS_HW_WATCHDOG_MS must be 500 or 1000"
#endif

static_assert(VBS_PUMP_SUPPLY_MV >= VBS_PUMP_MV_MAX, "supply cannot reach the top pump voltage");
static_assert(VBS_COMMAND_LINE_MAX + 2 < SERIAL_RX_BUFFER_SIZE, "command must fit the RX buffer");
static_assert((uint32_t)VBS_SAMPLE_COUNT_MAX * VBS_ADC_MAX_COUNT <= 65535UL, "ADC sum overflows");
static_assert(VBS_GUARD_SURFACE_COUNTS < VBS_GUARD_FILL_FLOOR_COUNTS &&
              VBS_GUARD_FILL_FLOOR_COUNTS <= VBS_GUARD_WARN_COUNTS &&
              VBS_GUARD_WARN_COUNTS < VBS_GUARD_CRITICAL_COUNTS &&
              VBS_GUARD_CRITICAL_COUNTS < VBS_GUARD_RELEASE_COUNTS, "guard levels out of order");

// MCUSR survives in .noinit: read and cleared before main (the watchdog stays armed after
// a watchdog reset and must be turned off at once).
uint8_t g_reset_flags __attribute__((section(".noinit")));
void save_reset_flags(void) __attribute__((naked, used, section(".init3")));
void save_reset_flags(void) {
  g_reset_flags = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

// --- state shared with the interrupts ---------------------------------------------------
static volatile uint32_t g_flow_pulses = 0;  // every falling edge on D2
static volatile int32_t g_flow_net = 0;      // +1 / -1 / 0 per edge, by g_flow_sign
static volatile int8_t g_flow_sign = 0;      // direction the water moves with these actuators

// The actuators as driven (written by the loop, and by the pulse tick while a pulse runs).
static volatile int8_t g_pump_direction = 0;
static volatile uint8_t g_pump_pwm = 0;
static volatile bool g_fill_open = false;
static volatile bool g_drain_open = false;

// Timed pulse, run by the Timer2 1 kHz tick: every edge falls on a tick, so a pulse of N ms
// is N ticks of 1.000 ms between its edges.
enum PulsePhase : uint8_t {
  PH_NONE, PH_VALVE_ARM, PH_VALVE_ON, PH_PUMP_ARM, PH_PUMP_SETTLE_OPEN, PH_PUMP_ON,
  PH_PUMP_SETTLE_CLOSE
};
static volatile uint8_t g_phase = PH_NONE;
static volatile uint16_t g_phase_left = 0;   // ticks left in the phase
static volatile int8_t g_pulse_dir = 0;
static volatile uint16_t g_pulse_ms = 0;
static volatile uint8_t g_pulse_pwm = 0;

struct FirmwareState {
  uint8_t autonomy;
  uint16_t telemetry_period_ms;
  uint16_t watchdog_ms;
  uint32_t rejected;
  uint32_t telemetry_seq;
  uint32_t last_valid_ms;
  uint32_t last_telemetry_ms;
  uint32_t drain_start_ms;       // autonomous drain: valves set at, pump started at
  uint32_t drain_pump_ms;
  bool drain_pump_on;
  bool hold_surfaced;            // SAFE_HOLD entered at the surface (re-arms if it sinks)
  uint32_t last_flow;            // flow count at the last change, and when
  uint32_t last_flow_ms;
};
static FirmwareState st;

// The depth guard's view of its own A0 readings (persistence filter per level).
struct Since {
  bool on;
  uint32_t ms;
};
struct Guard {
  uint8_t level;
  bool fill_floor;               // last reading at/past the fill floor (no persistence)
  Since warn, critical, shallow, surface, submerged;  // reading past warn / past critical /
                                  // above warn / at or above the surface / below it, since
  uint32_t last_reading_ms;
};
static Guard g;
static uint8_t g_guard_crc;

// The drop weight's release latch (twin: vbs_uno/release_latch.py). Once set, D4 stays HIGH.
struct Release {
  uint8_t state;                 // VBS_DROP_*
  Since deep;                    // reading at/past the release level, since
  bool ref_on;                   // GUARD_DRAIN reference reading: its time and sum
  uint32_t ref_ms;
  uint16_t ref_sum;
};
static Release rel;

static char g_rx[VBS_COMMAND_LINE_MAX + 2];  // + optional '\r' + terminator
static uint8_t g_rx_len = 0;
static bool g_rx_overlong = false;

static void flow_isr() {
  g_flow_pulses++;
  g_flow_net += g_flow_sign;
}

static uint32_t flow_pulses() {
  noInterrupts();
  uint32_t n = g_flow_pulses;
  interrupts();
  return n;
}

// --- actuators (each call is safe from the loop and from the pulse tick) ------------------
// Net flow sign: the pump's direction while it runs; else + with only the fill path open,
// - with only the drain path open; 0 when both are closed (or both open, no pump).
static void update_flow_sign() {
  int8_t sign = 0;
  if (g_pump_direction != 0) sign = g_pump_direction;
  else if (g_fill_open && !g_drain_open) sign = 1;
  else if (g_drain_open && !g_fill_open) sign = -1;
  g_flow_sign = sign;
}

// Average pump voltage = duty * V_supply, duty = (OCR0B + 1) / 256 on Timer0 fast PWM; the
// compare value is rounded to the nearest step (mirrors vbs_uno.board.pump_pwm_for_mv).
static uint8_t pwm_for_mv(uint16_t mv) {
  if (mv == 0) return 0;
  uint32_t steps = ((uint32_t)mv * (VBS_PWM_TOP + 1) + VBS_PUMP_SUPPLY_MV / 2) / VBS_PUMP_SUPPLY_MV;
  if (steps == 0) return 0;
  return steps - 1 > VBS_PWM_TOP ? VBS_PWM_TOP : (uint8_t)(steps - 1);
}

static void set_pump(int8_t direction, uint8_t pwm) {
  uint8_t sreg = SREG;
  noInterrupts();
  g_pump_direction = pwm == 0 ? 0 : direction;
  g_pump_pwm = g_pump_direction == 0 ? 0 : pwm;
  digitalWrite(VBS_PIN_PUMP_DIR, g_pump_direction > 0 ? HIGH : LOW);
  analogWrite(VBS_PIN_PUMP_PWM, g_pump_pwm);
  update_flow_sign();
  SREG = sreg;
}

static void set_valves(bool fill_open, bool drain_open) {
  uint8_t sreg = SREG;
  noInterrupts();
  g_fill_open = fill_open;
  g_drain_open = drain_open;
  digitalWrite(VBS_PIN_FILL_VALVE, fill_open ? HIGH : LOW);
  digitalWrite(VBS_PIN_DRAIN_VALVE, drain_open ? HIGH : LOW);
  update_flow_sign();
  SREG = sreg;
}

static void set_idle() {            // pump off first, then both valves closed
  set_pump(0, 0);
  set_valves(false, false);
}

// --- timed pulses -----------------------------------------------------------------------
ISR(TIMER2_COMPA_vect) {
  switch (g_phase) {
    case PH_VALVE_ARM:
      set_valves(g_pulse_dir > 0, g_pulse_dir < 0);
      g_phase_left = g_pulse_ms;
      g_phase = PH_VALVE_ON;
      break;
    case PH_VALVE_ON:
      if (--g_phase_left == 0) {
        set_valves(false, false);
        g_phase = PH_NONE;
      }
      break;
    case PH_PUMP_ARM:
      set_valves(g_pulse_dir > 0, g_pulse_dir < 0);
      g_phase_left = VBS_VALVE_SETTLE_MS;
      g_phase = PH_PUMP_SETTLE_OPEN;
      break;
    case PH_PUMP_SETTLE_OPEN:
      if (--g_phase_left == 0) {
        set_pump(g_pulse_dir, g_pulse_pwm);
        g_phase_left = g_pulse_ms;
        g_phase = PH_PUMP_ON;
      }
      break;
    case PH_PUMP_ON:
      if (--g_phase_left == 0) {
        set_pump(0, 0);
        g_phase_left = VBS_VALVE_SETTLE_MS;
        g_phase = PH_PUMP_SETTLE_CLOSE;
      }
      break;
    case PH_PUMP_SETTLE_CLOSE:
      if (--g_phase_left == 0) {
        set_valves(false, false);
        g_phase = PH_NONE;
      }
      break;
    default:
      break;
  }
}

static uint8_t pulse_state() {
  uint8_t phase = g_phase;
  if (phase == PH_NONE) return VBS_PULSE_NONE;
  return phase <= PH_VALVE_ON ? VBS_PULSE_VALVE : VBS_PULSE_PUMP;
}

static bool pulse_fills() { return g_phase != PH_NONE && g_pulse_dir > 0; }

// Stop a running pulse: pump off first, then both valves closed.
static void cancel_pulse() {
  noInterrupts();
  bool running = g_phase != PH_NONE;
  g_phase = PH_NONE;
  interrupts();
  if (running) set_idle();
}

// Arm a pulse: pump off, valves closed now; the next tick opens the direction's valve.
static void start_pulse(uint8_t arm_phase, int8_t direction, uint16_t ms, uint8_t pwm) {
  cancel_pulse();
  set_idle();
  noInterrupts();
  g_pulse_dir = direction;
  g_pulse_ms = ms;
  g_pulse_pwm = pwm;
  g_phase = arm_phase;
  interrupts();
}

// --- frames out ------------------------------------------------------------------------
static void send_body(const char *body) {
  char tail[4];
  snprintf(tail, sizeof tail, "%02X", vbs_crc8(body, strlen(body)));
  Serial.write('$');
  Serial.write(body);
  Serial.write('*');
  Serial.write(tail);
  Serial.write('\n');
}

static char g_tx[VBS_REPORT_LINE_MAX];

static void send_ack(int32_t seq, char type, const char *values) {
  snprintf(g_tx, sizeof g_tx, VBS_TALKER "%d,%c,%ld,%c%s", VBS_PROTOCOL_VERSION, VBS_TYPE_ACK,
           (long)seq, type, values);
  send_body(g_tx);
}

static void send_nak(int32_t seq, uint8_t reason) {
  st.rejected++;
  snprintf(g_tx, sizeof g_tx, VBS_TALKER "%d,%c,%ld,%u", VBS_PROTOCOL_VERSION, VBS_TYPE_NAK,
           (long)seq, reason);
  send_body(g_tx);
}

// The guard configuration as comma-joined decimals: what its CRC covers and what G returns.
static int format_guard(char *buf, size_t n) {
  return snprintf(buf, n, "%u,%u,%u,%u,%u,%u,%u,%lu", (unsigned)VBS_GUARD_WARN_COUNTS,
                  (unsigned)VBS_GUARD_CRITICAL_COUNTS, (unsigned)VBS_GUARD_FILL_FLOOR_COUNTS,
                  (unsigned)VBS_GUARD_SURFACE_COUNTS, (unsigned)VBS_GUARD_PERSIST_MS,
                  (unsigned)VBS_GUARD_DRY_MS, (unsigned)VBS_GUARD_RELEASE_COUNTS,
                  (unsigned long)VBS_GUARD_RELEASE_DRAIN_MS);
}

static void send_banner() {
  snprintf(g_tx, sizeof g_tx, VBS_TALKER "%d,%c,%s,%d,%u,%lu,%d,%u", VBS_PROTOCOL_VERSION,
           VBS_TYPE_BANNER, VBS_FIRMWARE_VERSION, VBS_PROTOCOL_VERSION, g_reset_flags,
           (unsigned long)VBS_PUMP_SUPPLY_MV, VBS_OVERSAMPLE, g_guard_crc);
  send_body(g_tx);
}

struct AdcSamples {
  uint16_t sum, min, max;
};

static AdcSamples sample_pressure(uint8_t n) {  // eq. 8: V_s = analogRead(A0)
  AdcSamples s = {0, VBS_ADC_MAX_COUNT, 0};
  for (uint8_t i = 0; i < n; ++i) {
    uint16_t v = analogRead(VBS_PRESSURE_ADC_CHANNEL);
    s.sum += v;
    if (v < s.min) s.min = v;
    if (v > s.max) s.max = v;
  }
  return s;
}

// --- depth guard ------------------------------------------------------------------------
static void track(Since *s, bool condition, uint32_t now) {
  if (!condition) s->on = false;
  else if (!s->on) { s->on = true; s->ms = now; }
}

static bool held(const Since *s, uint32_t now) {
  return s->on && now - s->ms >= VBS_GUARD_PERSIST_MS;
}

static bool surfaced(uint32_t now) { return held(&g.surface, now); }

// A fill below the floor is refused; one running when the reading gets there is stopped.
static void stop_fills() {
  if (pulse_fills()) cancel_pulse();
  if (g_pump_direction > 0) set_pump(0, 0);
  if (g_fill_open) set_valves(false, g_drain_open);
}

// --- drop weight ------------------------------------------------------------------------
static void release_weight(uint8_t why) {
  if (rel.state != VBS_DROP_ATTACHED) return;   // latched: the first reason stays
  rel.state = why;
  digitalWrite(VBS_PIN_DROP_WEIGHT, HIGH);
}

// At every guard reading: past the release level for persist_ms, or a GUARD_DRAIN that has
// run release_drain_ms since its first reading without the reading getting shallower.
static void release_reading(uint16_t sum, uint8_t n, uint32_t now) {
  track(&rel.deep, sum >= (uint16_t)VBS_GUARD_RELEASE_COUNTS * n, now);
  if (st.autonomy != VBS_AUTONOMY_GUARD_DRAIN) {
    rel.ref_on = false;
  } else if (!rel.ref_on) {
    rel.ref_on = true;
    rel.ref_ms = now;
    rel.ref_sum = sum;
  }
  if (rel.state != VBS_DROP_ATTACHED) return;
  if (held(&rel.deep, now)) release_weight(VBS_DROP_DEPTH);
  else if (rel.ref_on && now - rel.ref_ms >= VBS_GUARD_RELEASE_DRAIN_MS && sum >= rel.ref_sum)
    release_weight(VBS_DROP_GUARD_DRAIN);
}

// One 16x reading of A0 (n samples summing to sum) at now: levels with persistence.
static void guard_reading(uint16_t sum, uint8_t n, uint32_t now) {
  g.last_reading_ms = now;
  bool past_warn = sum >= (uint16_t)VBS_GUARD_WARN_COUNTS * n;
  track(&g.warn, past_warn, now);
  track(&g.critical, sum >= (uint16_t)VBS_GUARD_CRITICAL_COUNTS * n, now);
  track(&g.shallow, !past_warn, now);
  bool at_surface = sum <= (uint16_t)VBS_GUARD_SURFACE_COUNTS * n;
  track(&g.surface, at_surface, now);
  track(&g.submerged, !at_surface, now);
  g.fill_floor = sum >= (uint16_t)VBS_GUARD_FILL_FLOOR_COUNTS * n;
  if (held(&g.critical, now)) g.level = VBS_GUARD_CRITICAL;
  else if (g.level == VBS_GUARD_OK && held(&g.warn, now)) g.level = VBS_GUARD_WARNING;
  else if (g.level != VBS_GUARD_OK && held(&g.shallow, now)) g.level = VBS_GUARD_OK;
  release_reading(sum, n, now);
  if (g.fill_floor && st.autonomy == VBS_AUTONOMY_HOST) stop_fills();
}

static void guard_sample(uint32_t now) {
  AdcSamples s = sample_pressure(VBS_OVERSAMPLE);
  guard_reading(s.sum, VBS_OVERSAMPLE, now);
}

// --- autonomy ---------------------------------------------------------------------------
static void set_autonomy(uint8_t autonomy) {
  st.autonomy = autonomy;
  digitalWrite(VBS_PIN_STATUS_LED, autonomy == VBS_AUTONOMY_HOST ? LOW : HIGH);
}

// Drain with the pump: fill closed, drain open, the pump after VALVE_SETTLE_MS.
static void begin_drain(uint8_t kind, uint32_t now) {
  bool draining = st.autonomy == VBS_AUTONOMY_LINK_LOSS_DRAIN ||
                  st.autonomy == VBS_AUTONOMY_GUARD_DRAIN;
  set_autonomy(kind);
  if (draining) return;                      // link loss -> guard: same action, goes on
  cancel_pulse();
  set_pump(0, 0);
  set_valves(false, true);
  st.drain_start_ms = now;
  st.drain_pump_on = false;
}

static void end_drain(uint8_t next, uint32_t now) {
  set_idle();
  st.drain_pump_on = false;
  st.hold_surfaced = next == VBS_AUTONOMY_SAFE_HOLD && surfaced(now);
  set_autonomy(next);
}

static void autonomy_update(uint32_t now) {
  uint32_t flow = flow_pulses();
  if (flow != st.last_flow) {
    st.last_flow = flow;
    st.last_flow_ms = now;
  }
  bool silent = now - st.last_valid_ms >= st.watchdog_ms;
  uint8_t a = st.autonomy;
  if (g.level == VBS_GUARD_CRITICAL &&
      (a == VBS_AUTONOMY_HOST || a == VBS_AUTONOMY_LINK_LOSS_DRAIN)) {
    begin_drain(VBS_AUTONOMY_GUARD_DRAIN, now);
  } else if (a == VBS_AUTONOMY_HOST && silent) {            // link loss
    if (surfaced(now)) end_drain(VBS_AUTONOMY_SAFE_HOLD, now);
    else begin_drain(VBS_AUTONOMY_LINK_LOSS_DRAIN, now);
  } else if (a == VBS_AUTONOMY_SAFE_HOLD && st.hold_surfaced && held(&g.submerged, now)) {
    begin_drain(VBS_AUTONOMY_LINK_LOSS_DRAIN, now);         // a surfaced hold sank again
  }
  a = st.autonomy;
  if (a != VBS_AUTONOMY_LINK_LOSS_DRAIN && a != VBS_AUTONOMY_GUARD_DRAIN) return;
  if (!st.drain_pump_on && now - st.drain_start_ms >= VBS_VALVE_SETTLE_MS) {
    set_pump(-1, pwm_for_mv(VBS_PUMP_MV_MAX));
    st.drain_pump_on = true;
    st.drain_pump_ms = now;
  }
  if (a == VBS_AUTONOMY_GUARD_DRAIN && g.level == VBS_GUARD_OK) {
    end_drain(VBS_AUTONOMY_HOST, now);       // back above warning for persist_ms
  } else if (a == VBS_AUTONOMY_LINK_LOSS_DRAIN && surfaced(now)) {
    end_drain(VBS_AUTONOMY_SAFE_HOLD, now);
  } else if (st.drain_pump_on && now - st.drain_pump_ms >= VBS_GUARD_DRY_MS &&
             now - st.last_flow_ms >= VBS_GUARD_DRY_MS) {
    end_drain(VBS_AUTONOMY_SAFE_HOLD, now);  // pump ran dry: tank empty or nothing moves
  }
}

// --- telemetry --------------------------------------------------------------------------
static void send_telemetry(uint32_t now) {
  AdcSamples s = sample_pressure(VBS_OVERSAMPLE);
  guard_reading(s.sum, VBS_OVERSAMPLE, now);
  noInterrupts();
  uint32_t pulses = g_flow_pulses;
  int32_t net = g_flow_net;
  uint8_t pwm = g_pump_pwm;
  int8_t dir = g_pump_direction;
  bool fill = g_fill_open, drain = g_drain_open;
  interrupts();
  snprintf(g_tx, sizeof g_tx,
           VBS_TALKER "%d,%c,%lu,%lu,%u,%d,%lu,%ld,%u,%d,%d,%d,%u,%u,%u,%lu,%u",
           VBS_PROTOCOL_VERSION, VBS_TYPE_TELEMETRY, (unsigned long)st.telemetry_seq++,
           (unsigned long)now, s.sum, VBS_OVERSAMPLE, (unsigned long)pulses, (long)net, pwm,
           dir, fill, drain, st.autonomy, g.level, pulse_state(), (unsigned long)st.rejected,
           rel.state);
  send_body(g_tx);
}

// --- commands in -----------------------------------------------------------------------
static bool is_idle(const vbs_command_t *cmd) {
  return (cmd->type == VBS_TYPE_PUMP && cmd->arg[0] == 0) ||
         (cmd->type == VBS_TYPE_VALVES && cmd->arg[0] == 0 && cmd->arg[1] == 0);
}

static bool is_actuation(char type) {
  return type == VBS_TYPE_PUMP || type == VBS_TYPE_VALVES || type == VBS_TYPE_VALVE_PULSE ||
         type == VBS_TYPE_PUMP_PULSE;
}

static bool is_fill(const vbs_command_t *cmd) {
  switch (cmd->type) {
    case VBS_TYPE_PUMP: case VBS_TYPE_VALVE_PULSE: case VBS_TYPE_PUMP_PULSE:
      return cmd->arg[0] > 0;
    case VBS_TYPE_VALVES:
      return cmd->arg[0] != 0;
    default:
      return false;
  }
}

static void handle_line(const char *line, uint8_t len, uint32_t now) {
  vbs_command_t cmd;
  vbs_parse_command(line, len, &cmd);
  if (cmd.reason != VBS_REASON_OK) {
    send_nak(cmd.seq, cmd.reason);
    return;
  }
  // A well-formed command proves a live host (it feeds the watchdog) even when the guard
  // refuses it; only an accepted one ends an autonomous drain or hold.
  st.last_valid_ms = now;
  if ((is_actuation(cmd.type) && st.autonomy == VBS_AUTONOMY_GUARD_DRAIN) ||
      (is_fill(&cmd) && g.fill_floor)) {
    send_nak(cmd.seq, VBS_REASON_REFUSED);
    return;
  }
  if (st.autonomy == VBS_AUTONOMY_LINK_LOSS_DRAIN || st.autonomy == VBS_AUTONOMY_SAFE_HOLD)
    end_drain(VBS_AUTONOMY_HOST, now);       // pump off, valves closed, then the command
  bool keep_pulse = g_phase != PH_NONE && is_idle(&cmd);
  char values[56] = "";
  switch (cmd.type) {
    case VBS_TYPE_PUMP:
      if (!keep_pulse) {
        cancel_pulse();
        set_pump((int8_t)cmd.arg[0], cmd.arg[0] == 0 ? 0 : pwm_for_mv((uint16_t)cmd.arg[1]));
      }
      snprintf(values, sizeof values, ",%u",
               cmd.arg[0] == 0 ? 0 : pwm_for_mv((uint16_t)cmd.arg[1]));
      break;
    case VBS_TYPE_VALVES:
      if (!keep_pulse) {
        cancel_pulse();
        set_valves(cmd.arg[0] != 0, cmd.arg[1] != 0);
      }
      break;
    case VBS_TYPE_VALVE_PULSE:
      start_pulse(PH_VALVE_ARM, (int8_t)cmd.arg[0], (uint16_t)cmd.arg[1], 0);
      break;
    case VBS_TYPE_PUMP_PULSE: {
      uint8_t pwm = pwm_for_mv((uint16_t)cmd.arg[1]);
      start_pulse(PH_PUMP_ARM, (int8_t)cmd.arg[0], (uint16_t)cmd.arg[2], pwm);
      snprintf(values, sizeof values, ",%u", pwm);
      break;
    }
    case VBS_TYPE_TELEMETRY_PERIOD:
      st.telemetry_period_ms = (uint16_t)cmd.arg[0];
      st.last_telemetry_ms = now;
      break;
    case VBS_TYPE_WATCHDOG:
      st.watchdog_ms = (uint16_t)cmd.arg[0];
      break;
    case VBS_TYPE_HEARTBEAT:
      snprintf(values, sizeof values, ",%u,%u", st.watchdog_ms, st.telemetry_period_ms);
      break;
    case VBS_TYPE_SAMPLE: {
      AdcSamples s = sample_pressure((uint8_t)cmd.arg[0]);
      snprintf(values, sizeof values, ",%u,%u,%u,%u", (unsigned)cmd.arg[0], s.sum, s.min, s.max);
      break;
    }
    case VBS_TYPE_GUARD_CONFIG: {
      values[0] = ',';
      int n = format_guard(values + 1, sizeof values - 1);
      snprintf(values + 1 + n, sizeof values - 1 - n, ",%u", g_guard_crc);
      break;
    }
    case VBS_TYPE_DROP_WEIGHT:                 // irreversible; a repeat changes nothing
      release_weight(VBS_DROP_HOST);
      snprintf(values, sizeof values, ",%u", rel.state);
      break;
  }
  send_ack(cmd.seq, cmd.type, values);
}

static void poll_serial(uint32_t now) {
  while (Serial.available() > 0) {
    char c = (char)Serial.read();
    if (c == '\n') {
      if (g_rx_overlong) {
        send_nak(VBS_SEQ_UNKNOWN, VBS_REASON_TOO_LONG);
      } else {
        if (g_rx_len > 0 && g_rx[g_rx_len - 1] == '\r') g_rx_len--;
        if (g_rx_len > 0) handle_line(g_rx, g_rx_len, now);  // empty lines are ignored
      }
      g_rx_len = 0;
      g_rx_overlong = false;
    } else if (!g_rx_overlong) {
      if (g_rx_len < VBS_COMMAND_LINE_MAX + 1) {
        g_rx[g_rx_len++] = c;
      } else {
        g_rx_overlong = true;
      }
    }
  }
}

// Idle sleep until the next interrupt (the pulse tick every 1 ms, Timer0 every 1.024 ms, a
// received byte, a flow pulse, the TX buffer draining): saves power, and lets the emulator
// skip idle cycles.
static void idle_until_interrupt() {
  set_sleep_mode(SLEEP_MODE_IDLE);
  noInterrupts();
  if (Serial.available() > 0) {  // a byte came in since the poll: handle it first
    interrupts();
    return;
  }
  sleep_enable();
  interrupts();  // sei takes effect after the next instruction: no wake-up is lost
  sleep_cpu();
  sleep_disable();
}

// Timer2: CTC, clk/64, OCR2A 249 -> a compare interrupt every 1.000 ms (the pulse tick).
static void start_pulse_tick() {
  TCCR2A = _BV(WGM21);
  TCCR2B = _BV(CS22);
  OCR2A = 249;
  TCNT2 = 0;
  TIFR2 = _BV(OCF2A);
  TIMSK2 = _BV(OCIE2A);
}

void setup() {
  pinMode(VBS_PIN_PUMP_PWM, OUTPUT);
  pinMode(VBS_PIN_PUMP_DIR, OUTPUT);
  pinMode(VBS_PIN_FILL_VALVE, OUTPUT);
  pinMode(VBS_PIN_DRAIN_VALVE, OUTPUT);
  pinMode(VBS_PIN_STATUS_LED, OUTPUT);
  digitalWrite(VBS_PIN_DROP_WEIGHT, LOW);   // attached (an output, driven LOW, from boot)
  pinMode(VBS_PIN_DROP_WEIGHT, OUTPUT);
  pinMode(VBS_PIN_FLOW, INPUT_PULLUP);
  st.telemetry_period_ms = VBS_TELEMETRY_PERIOD_MS_DEFAULT;
  st.watchdog_ms = VBS_WATCHDOG_MS_DEFAULT;
  set_idle();
  set_autonomy(VBS_AUTONOMY_HOST);
  char text[48];
  g_guard_crc = vbs_crc8(text, (size_t)format_guard(text, sizeof text));
  attachInterrupt(digitalPinToInterrupt(VBS_PIN_FLOW), flow_isr, FALLING);
  start_pulse_tick();
  Serial.begin(VBS_BAUD_RATE);
  uint32_t now = millis();
  guard_sample(now);                        // the guard has a reading before anything else
  send_banner();
  st.last_valid_ms = st.last_telemetry_ms = st.last_flow_ms = now;
  wdt_enable(HW_WDT_TIMEOUT);
}

void loop() {
  wdt_reset();
  uint32_t now = millis();
  poll_serial(now);
  if (now - g.last_reading_ms >= VBS_GUARD_SAMPLE_MS) guard_sample(now);
  autonomy_update(now);
  if (st.telemetry_period_ms != 0 && now - st.last_telemetry_ms >= st.telemetry_period_ms) {
    st.last_telemetry_ms += st.telemetry_period_ms;
    if (now - st.last_telemetry_ms >= st.telemetry_period_ms) st.last_telemetry_ms = now;
    send_telemetry(now);
  }
  idle_until_interrupt();
}
