// VBS Arduino Uno firmware: pressure (A0, oversampled), hall flow pulses (INT0), pump PWM
// (Timer0 OC0B, fast PWM) and direction, fill/drain solenoids, telemetry, command protocol
// and a failsafe watchdog. Protocol and every constant: docs/protocol.md, protocol_gen.h
// (generated from src/vbs_drivers/vbs_drivers/protocol.py). Builds with `make` here or in the
// Arduino IDE (open this folder).
#include <Arduino.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdio.h>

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

// MCUSR survives in .noinit: read and cleared before main (the watchdog stays armed after
// a watchdog reset and must be turned off at once).
uint8_t g_reset_flags __attribute__((section(".noinit")));
void save_reset_flags(void) __attribute__((naked, used, section(".init3")));
void save_reset_flags(void) {
  g_reset_flags = MCUSR;
  MCUSR = 0;
  wdt_disable();
}

static volatile uint32_t g_flow_pulses = 0;

struct FirmwareState {
  int8_t pump_direction;
  uint8_t pump_pwm;
  bool fill_open;
  bool drain_open;
  bool failsafe;
  uint16_t telemetry_period_ms;
  uint16_t watchdog_ms;
  uint32_t rejected;
  uint32_t telemetry_seq;
  uint32_t last_valid_ms;
  uint32_t last_telemetry_ms;
};
static FirmwareState st;

static char g_rx[VBS_COMMAND_LINE_MAX + 2];  // + optional '\r' + terminator
static uint8_t g_rx_len = 0;
static bool g_rx_overlong = false;

static void flow_isr() { g_flow_pulses++; }

static uint32_t flow_pulses() {
  noInterrupts();
  uint32_t n = g_flow_pulses;
  interrupts();
  return n;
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

static void send_banner() {
  snprintf(g_tx, sizeof g_tx, VBS_TALKER "%d,%c,%s,%d,%u,%lu,%d", VBS_PROTOCOL_VERSION,
           VBS_TYPE_BANNER, VBS_FIRMWARE_VERSION, VBS_PROTOCOL_VERSION, g_reset_flags,
           (unsigned long)VBS_PUMP_SUPPLY_MV, VBS_OVERSAMPLE);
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

static void send_telemetry(uint32_t now_ms) {
  AdcSamples s = sample_pressure(VBS_OVERSAMPLE);
  snprintf(g_tx, sizeof g_tx, VBS_TALKER "%d,%c,%lu,%lu,%u,%d,%lu,%u,%d,%d,%d,%d,%lu",
           VBS_PROTOCOL_VERSION, VBS_TYPE_TELEMETRY, (unsigned long)st.telemetry_seq++,
           (unsigned long)now_ms, s.sum, VBS_OVERSAMPLE, (unsigned long)flow_pulses(),
           st.pump_pwm, st.pump_direction, st.fill_open, st.drain_open, st.failsafe,
           (unsigned long)st.rejected);
  send_body(g_tx);
}

// --- actuators -------------------------------------------------------------------------
// Average pump voltage = duty * V_supply, duty = (OCR0B + 1) / 256 on Timer0 fast PWM; the
// compare value is rounded to the nearest step (mirrors protocol.pump_pwm_for_mv).
static uint8_t pwm_for_mv(uint16_t mv) {
  if (mv == 0) return 0;
  uint32_t steps = ((uint32_t)mv * (VBS_PWM_TOP + 1) + VBS_PUMP_SUPPLY_MV / 2) / VBS_PUMP_SUPPLY_MV;
  if (steps == 0) return 0;
  return steps - 1 > VBS_PWM_TOP ? VBS_PWM_TOP : (uint8_t)(steps - 1);
}

static void apply_pump(int8_t direction, uint16_t mv) {
  st.pump_direction = direction;
  st.pump_pwm = direction == 0 ? 0 : pwm_for_mv(mv);
  digitalWrite(VBS_PIN_PUMP_DIR, direction > 0 ? HIGH : LOW);
  analogWrite(VBS_PIN_PUMP_PWM, st.pump_pwm);
}

static void apply_valves(bool fill_open, bool drain_open) {
  st.fill_open = fill_open;
  st.drain_open = drain_open;
  digitalWrite(VBS_PIN_FILL_VALVE, fill_open ? HIGH : LOW);
  digitalWrite(VBS_PIN_DRAIN_VALVE, drain_open ? HIGH : LOW);
}

// Failsafe: pump off, fill path closed, drain path open (the vehicle rises), held until a
// valid command arrives; actuators then stay put until commanded.
static void enter_failsafe() {
  apply_pump(0, 0);
  apply_valves(false, true);
  st.failsafe = true;
  digitalWrite(VBS_PIN_STATUS_LED, HIGH);
}

// --- commands in -----------------------------------------------------------------------
static void handle_line(const char *line, uint8_t len, uint32_t now_ms) {
  vbs_command_t cmd;
  vbs_parse_command(line, len, &cmd);
  if (cmd.reason != VBS_REASON_OK) {
    send_nak(cmd.seq, cmd.reason);
    return;
  }
  st.last_valid_ms = now_ms;
  if (st.failsafe) {
    st.failsafe = false;
    digitalWrite(VBS_PIN_STATUS_LED, LOW);
  }
  char values[24] = "";
  switch (cmd.type) {
    case VBS_TYPE_PUMP:
      apply_pump((int8_t)cmd.arg[0], (uint16_t)cmd.arg[1]);
      snprintf(values, sizeof values, ",%u", st.pump_pwm);
      break;
    case VBS_TYPE_VALVES:
      apply_valves(cmd.arg[0] != 0, cmd.arg[1] != 0);
      break;
    case VBS_TYPE_TELEMETRY_PERIOD:
      st.telemetry_period_ms = (uint16_t)cmd.arg[0];
      st.last_telemetry_ms = now_ms;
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
  }
  send_ack(cmd.seq, cmd.type, values);
}

static void poll_serial(uint32_t now_ms) {
  while (Serial.available() > 0) {
    char c = (char)Serial.read();
    if (c == '\n') {
      if (g_rx_overlong) {
        send_nak(VBS_SEQ_UNKNOWN, VBS_REASON_TOO_LONG);
      } else {
        if (g_rx_len > 0 && g_rx[g_rx_len - 1] == '\r') g_rx_len--;
        if (g_rx_len > 0) handle_line(g_rx, g_rx_len, now_ms);  // empty lines are ignored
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

// Idle sleep until the next interrupt (Timer0 tick every 1.024 ms, a received byte, a flow
// pulse, the TX buffer draining): saves power, and lets the emulator skip idle cycles.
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

void setup() {
  pinMode(VBS_PIN_PUMP_PWM, OUTPUT);
  pinMode(VBS_PIN_PUMP_DIR, OUTPUT);
  pinMode(VBS_PIN_FILL_VALVE, OUTPUT);
  pinMode(VBS_PIN_DRAIN_VALVE, OUTPUT);
  pinMode(VBS_PIN_STATUS_LED, OUTPUT);
  pinMode(VBS_PIN_FLOW, INPUT_PULLUP);
  st.telemetry_period_ms = VBS_TELEMETRY_PERIOD_MS_DEFAULT;
  st.watchdog_ms = VBS_WATCHDOG_MS_DEFAULT;
  apply_pump(0, 0);
  apply_valves(false, false);
  digitalWrite(VBS_PIN_STATUS_LED, LOW);
  attachInterrupt(digitalPinToInterrupt(VBS_PIN_FLOW), flow_isr, FALLING);
  Serial.begin(VBS_BAUD_RATE);
  send_banner();
  st.last_valid_ms = st.last_telemetry_ms = millis();
  wdt_enable(HW_WDT_TIMEOUT);
}

void loop() {
  wdt_reset();
  uint32_t now = millis();
  poll_serial(now);
  if (!st.failsafe && now - st.last_valid_ms >= st.watchdog_ms) enter_failsafe();
  if (st.telemetry_period_ms != 0 && now - st.last_telemetry_ms >= st.telemetry_period_ms) {
    st.last_telemetry_ms += st.telemetry_period_ms;
    if (now - st.last_telemetry_ms >= st.telemetry_period_ms) st.last_telemetry_ms = now;
    send_telemetry(now);
  }
  idle_until_interrupt();
}
