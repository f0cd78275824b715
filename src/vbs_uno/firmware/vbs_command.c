/* Host->Uno command parser; see vbs_command.h and docs/protocol.md. */
#include "vbs_command.h"

#define MAX_TOKENS 8            /* more commas than this only matter for the field count */
#define NUMBER_SATURATION 1000000L  /* above every command range: saturate, then range-fail */

typedef struct {
  const char *start;
  uint8_t len;
} token_t;

uint8_t vbs_crc8(const char *data, size_t n) {
  uint8_t crc = 0;
  for (size_t i = 0; i < n; ++i) {
    crc ^= (uint8_t)data[i];
    for (uint8_t b = 0; b < 8; ++b)
      crc = (crc & 0x80) ? (uint8_t)((crc << 1) ^ VBS_CRC8_POLY) : (uint8_t)(crc << 1);
  }
  return crc;
}

static int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/* -?[0-9]+ into *value (saturated); 0 if the token is not such a number. */
static int parse_int(const token_t *t, int32_t *value) {
  uint8_t i = 0;
  int negative = 0;
  if (t->len > 0 && t->start[0] == '-') {
    negative = 1;
    i = 1;
  }
  if (i >= t->len) return 0;
  int32_t v = 0;
  for (; i < t->len; ++i) {
    char c = t->start[i];
    if (c < '0' || c > '9') return 0;
    if (v < NUMBER_SATURATION) v = v * 10 + (c - '0');
  }
  *value = negative ? -v : v;
  return 1;
}

static int in_range(int32_t v, int32_t lo, int32_t hi) { return v >= lo && v <= hi; }

void vbs_parse_command(const char *line, size_t len, vbs_command_t *out) {
  out->type = 0;
  out->seq = VBS_SEQ_UNKNOWN;
  out->arg[0] = out->arg[1] = out->arg[2] = 0;
  out->reason = VBS_REASON_OK;

  if (len > VBS_COMMAND_LINE_MAX) { out->reason = VBS_REASON_TOO_LONG; return; }
  for (size_t i = 0; i < len; ++i) {
    if ((uint8_t)line[i] < 0x20 || (uint8_t)line[i] > 0x7E) {
      out->reason = VBS_REASON_BAD_FRAMING;
      return;
    }
  }
  if (len < 4 || line[0] != '$' || line[len - 3] != '*' || hex_value(line[len - 2]) < 0 ||
      hex_value(line[len - 1]) < 0) {
    out->reason = VBS_REASON_BAD_FRAMING;
    return;
  }
  const char *body = line + 1;
  size_t body_len = len - 4;
  uint8_t sent = (uint8_t)(hex_value(line[len - 2]) * 16 + hex_value(line[len - 1]));
  if (vbs_crc8(body, body_len) != sent) { out->reason = VBS_REASON_BAD_CHECKSUM; return; }

  token_t tok[MAX_TOKENS];
  uint8_t ntok = 0;
  size_t start = 0;
  for (size_t i = 0; i <= body_len; ++i) {
    if (i == body_len || body[i] == ',') {
      if (ntok < MAX_TOKENS) {
        tok[ntok].start = body + start;
        tok[ntok].len = (uint8_t)(i - start);
      }
      if (ntok < 255) ++ntok;
      start = i + 1;
    }
  }

  /* talker: VBS<digits> */
  const token_t *talker = &tok[0];
  if (talker->len < 4 || talker->start[0] != 'V' || talker->start[1] != 'B' ||
      talker->start[2] != 'S') {
    out->reason = VBS_REASON_BAD_FRAMING;
    return;
  }
  token_t version_tok = {talker->start + 3, (uint8_t)(talker->len - 3)};
  int32_t version;
  if (version_tok.start[0] == '-' || !parse_int(&version_tok, &version)) {
    out->reason = VBS_REASON_BAD_FRAMING;
    return;
  }
  if (version != VBS_PROTOCOL_VERSION) { out->reason = VBS_REASON_BAD_VERSION; return; }

  uint8_t expected_args;
  char type = (ntok >= 2 && tok[1].len == 1) ? tok[1].start[0] : 0;
  switch (type) {
    case VBS_TYPE_PUMP: case VBS_TYPE_VALVES: expected_args = 3; break;
    case VBS_TYPE_TELEMETRY_PERIOD: case VBS_TYPE_WATCHDOG: case VBS_TYPE_SAMPLE:
      expected_args = 2; break;
    case VBS_TYPE_HEARTBEAT: case VBS_TYPE_GUARD_CONFIG: case VBS_TYPE_DROP_WEIGHT:
      expected_args = 1; break;
    case VBS_TYPE_VALVE_PULSE: expected_args = 3; break;
    case VBS_TYPE_PUMP_PULSE: expected_args = 4; break;
    default: out->reason = VBS_REASON_UNKNOWN_TYPE; return;
  }
  uint8_t nargs = (uint8_t)(ntok - 2);
  const token_t *args = &tok[2];
  int32_t v[4];
  if (nargs >= 1 && parse_int(&args[0], &v[0]) &&
      in_range(v[0], 0, (int32_t)VBS_SEQ_MAX))
    out->seq = v[0];
  if (nargs != expected_args) { out->reason = VBS_REASON_BAD_FIELD_COUNT; return; }

  int32_t lo[4] = {0, 0, 0, 0}, hi[4] = {(int32_t)VBS_SEQ_MAX, 0, 0, 0};
  switch (type) {
    case VBS_TYPE_PUMP: lo[1] = -1; hi[1] = 1; lo[2] = 0; hi[2] = VBS_PUMP_MV_MAX; break;
    case VBS_TYPE_VALVES: hi[1] = 1; hi[2] = 1; break;
    case VBS_TYPE_TELEMETRY_PERIOD: hi[1] = VBS_TELEMETRY_PERIOD_MS_MAX; break;
    case VBS_TYPE_WATCHDOG: lo[1] = VBS_WATCHDOG_MS_MIN; hi[1] = VBS_WATCHDOG_MS_MAX; break;
    case VBS_TYPE_SAMPLE: lo[1] = VBS_SAMPLE_COUNT_MIN; hi[1] = VBS_SAMPLE_COUNT_MAX; break;
    case VBS_TYPE_VALVE_PULSE:
      lo[1] = -1; hi[1] = 1; lo[2] = VBS_PULSE_MS_MIN; hi[2] = VBS_PULSE_MS_MAX; break;
    case VBS_TYPE_PUMP_PULSE:
      lo[1] = -1; hi[1] = 1; lo[2] = VBS_PUMP_MV_MIN; hi[2] = VBS_PUMP_MV_MAX;
      lo[3] = VBS_PULSE_MS_MIN; hi[3] = VBS_PULSE_MS_MAX; break;
    default: break;
  }
  for (uint8_t i = 0; i < nargs; ++i) {
    if (!parse_int(&args[i], &v[i])) { out->reason = VBS_REASON_BAD_NUMBER; return; }
    if (!in_range(v[i], lo[i], hi[i])) { out->reason = VBS_REASON_OUT_OF_RANGE; return; }
  }
  if (type == VBS_TYPE_PUMP) {
    int ok = (v[1] == 0) ? (v[2] == 0) : in_range(v[2], VBS_PUMP_MV_MIN, VBS_PUMP_MV_MAX);
    if (!ok) { out->reason = VBS_REASON_OUT_OF_RANGE; return; }
  }
  if (type == VBS_TYPE_TELEMETRY_PERIOD && v[1] > 0 && v[1] < VBS_TELEMETRY_PERIOD_MS_MIN) {
    out->reason = VBS_REASON_OUT_OF_RANGE;
    return;
  }
  if ((type == VBS_TYPE_VALVE_PULSE || type == VBS_TYPE_PUMP_PULSE) && v[1] == 0) {
    out->reason = VBS_REASON_OUT_OF_RANGE;   /* a pulse fills (+1) or drains (-1) */
    return;
  }
  out->type = type;
  for (uint8_t i = 1; i < nargs; ++i) out->arg[i - 1] = v[i];
}
