/* VBS hardware-in-the-loop harness: runs the compiled Uno firmware in libsimavr (1.6) with a
 * pty as its UART0, throttled to wall time, and exposes the board's pins on stdin/stdout.
 *
 *   vbs_harness --elf build/vbs_firmware.elf [--speed 1.0] [--report-ms 100] [--paused]
 *               [--seed N]
 *
 * stdout (one line per event; first line is "ready ..."):
 *   ready pty=<path> mcu=atmega328p f_cpu=<Hz> speed=<x> paused=<0|1>
 *   state t_ms=<sim ms> pwm_ocr=<OCR0B> pwm_connected=<0|1> pump_duty=<0..1> pump_dir=<0|1>
 *         fill=<0|1> drain=<0|1> led=<0|1> adc0_mv=<mV> flow_hz=<Hz> pulses_sent=<n>
 *         resets=<n> rx_dropped=<n> tx_lost=<n> pump_high_us=<us> fill_high_us=<us>
 *         drain_high_us=<us> adc_conversions=<n> drop=<0|1> pump_on_us=<us>
 *         pump_run_duty=<0..1> pump_run_dir=<0|1>
 *   ok <command>   |   err <message>
 * The *_high_us are the simulated microseconds each pin has been HIGH since the start (the
 * pump pin's counts its PWM high phases): a pulse's length is the difference across it.
 * pump_on_us is the simulated time the pump has been driven since the start (from a rising
 * edge on D5 while Timer0 drives it or it stays HIGH; seen at every D5 edge and 1 ms tick): a
 * run's length is its difference, whatever the duty. pump_run_duty / pump_run_dir are the
 * duty, (OCR0B + 1) / 256 or 1 for a static HIGH, and the D7 level of the pump's latest run
 * (kept after it ends; 0 before the first): a timed pulse that starts and ends between two
 * state lines has them as its mean voltage and direction.
 * stdin (one command per line):
 *   adc0 <volts>        A0 voltage (clipped to 0..5 V)
 *   adc0_noise <volts>  white noise (1 sigma) added to A0 at every conversion start, so an
 *                       oversampled reading dithers as on hardware (0 = off, the default)
 *   seed <n>            seed of that noise
 *   flow_hz <hz>        hall-sensor square wave on D2 (0 = stop, line held high)
 *   report              print a state line now
 *   report_ms <ms>      periodic state interval in simulated ms (0 = only on change)
 *   speed <x>           1 = wall time, 2 = twice as fast, 0 = as fast as possible
 *   run                 start the CPU (after --paused)
 *   step <ms>           lockstep: run exactly <ms> of simulated time as fast as possible,
 *                       then hold the CPU; answered (a state line, then "ok step") when done
 *   reset               external reset (like the DTR pulse of a real Uno on port open)
 *   quit                exit 0
 * See docs/protocol.md ("Emulator harness"). */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pty.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_time.h"

#include "protocol_gen.h"

#define F_CPU_HZ 16000000UL
#define TICK_US 1000              /* housekeeping (I/O, throttle) every simulated ms */
#define RX_RING 4096              /* host->Uno bytes waiting for the simulated UART */
#define PWM_STALE_US 20000        /* no edge for this long: the pump pin is static */
#define DUTY_CHANGE (0.5 / 256)   /* report a duty change of half a PWM step (edge jitter ~1e-4) */

static avr_t *avr;
static FILE *out;                 /* the report stream (the real stdout) */
static int pty_master = -1, pty_slave = -1;
static char pty_name[256];

static double speed = 1.0;
static int paused = 0;
static uint32_t report_ms = 100;
static uint32_t adc0_mv = 0;
static double adc0_v = 0.0;             /* A0 input before the per-conversion noise */
static double adc0_noise_v = 0.0;
static uint64_t rng_state = 0x9E3779B97F4A7C15ULL;
static uint64_t adc_conversions = 0;
static int stepping = 0;                /* a `step` runs until step_until, then pauses */
static avr_cycle_count_t step_until = 0;
static double flow_hz = 0.0;
static uint64_t pulses_sent = 0;
static int flow_level = 1;
static avr_cycle_count_t flow_next = 0;   /* cycle of the pending D2 toggle */
static uint32_t resets = 0;
static uint64_t rx_dropped = 0;   /* host->Uno bytes lost (ring full) */
static uint64_t tx_lost = 0;      /* Uno->host bytes lost (pty full, nobody reading) */

static uint8_t rx_ring[RX_RING];
static size_t rx_head = 0, rx_tail = 0;
static int uart_xon = 0;
static avr_irq_t *uart_in_irq, *flow_irq;

/* pin levels seen on the output IRQs */
static int pump_level = 0, dir_level = 0, fill_level = 0, drain_level = 0, led_level = 0;
static int drop_level = 0;              /* D4: the drop-weight release output */
static avr_cycle_count_t pump_rise = 0, pump_prev_rise = 0, pump_fall = 0, pump_edge = 0;
/* high-time accumulators [cycles] and the cycle of the last rising edge of each pin */
static avr_cycle_count_t pump_high = 0, fill_high = 0, drain_high = 0;
static avr_cycle_count_t fill_rise = 0, drain_rise = 0;
static double pump_duty_edges = -1.0;   /* from the last full PWM period, -1 = none yet */
static double pump_run_duty = 0.0;      /* duty of the latest pump run (kept after it), 0 = none */
static int pump_run_dir = 0;            /* D7 at the latest run's rising edges */
static avr_cycle_count_t pump_on_acc = 0, pump_on_since = 0;   /* [cycles] driven time */
static int pump_driven = 0;

static struct timespec wall_ref;
static avr_cycle_count_t cycle_ref = 0;

static double now_s(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

static void rebase_clock(void) {
  clock_gettime(CLOCK_MONOTONIC, &wall_ref);
  cycle_ref = avr->cycle;
}

/* The CPU sleeps (idle) between interrupts: skip the cycles, the throttle keeps wall time.
 * (simavr's default sleep callback would usleep on top of our throttle.) */
static void sleep_skip(avr_t *a, avr_cycle_count_t how_long) { (void)a; (void)how_long; }

static void logger(avr_t *a, const int level, const char *fmt, va_list ap) {
  (void)a;
  if (level <= LOG_WARNING) vfprintf(stderr, fmt, ap);
}

/* --- pins ---------------------------------------------------------------------------- */
static uint8_t pwm_ocr(void) { return avr->data[0x48]; /* OCR0B (data space address) */ }
static int pwm_connected(void) { return (avr->data[0x44] >> 5) & 1; /* TCCR0A.COM0B1 */ }

/* Is the pump driven? From a rising edge on D5 while Timer0 stays on it (its low phases
 * included) or D5 stays HIGH; accumulates the driven time (a run ending in a low phase is
 * seen at the next 1 ms tick). */
static void track_pump_driven(void) {
  int on = pump_level || (pump_driven && pwm_connected());
  if (on && !pump_driven) pump_on_since = avr->cycle;
  if (!on && pump_driven) pump_on_acc += avr->cycle - pump_on_since;
  pump_driven = on;
}

static double pump_on_us(void) {
  track_pump_driven();
  avr_cycle_count_t acc = pump_on_acc + (pump_driven ? avr->cycle - pump_on_since : 0);
  return acc * 1e6 / avr->frequency;
}

static double pump_duty(void) {
  /* Edge-timed duty of the last full period while Timer0 drives the pin and it toggles;
   * else the static pin level (analogWrite 0/255 disconnect the timer: digitalWrite). */
  uint64_t stale = avr_usec_to_cycles(avr, PWM_STALE_US);
  if (!pwm_connected()) {
    pump_duty_edges = -1.0;
    pump_rise = pump_prev_rise = 0;
  } else if (pump_duty_edges >= 0.0 && avr->cycle - pump_edge < stale) {
    return pump_duty_edges;
  }
  return pump_level ? 1.0 : 0.0;
}

static double high_us(avr_cycle_count_t acc, int level, avr_cycle_count_t rise) {
  if (level) acc += avr->cycle - rise;
  return acc * 1e6 / avr->frequency;
}

static void print_state(void) {
  fprintf(out,
          "state t_ms=%.3f pwm_ocr=%u pwm_connected=%d pump_duty=%.5f pump_dir=%d fill=%d "
          "drain=%d led=%d adc0_mv=%u flow_hz=%.3f pulses_sent=%llu resets=%u rx_dropped=%llu "
          "tx_lost=%llu pump_high_us=%.2f fill_high_us=%.2f drain_high_us=%.2f "
          "adc_conversions=%llu drop=%d pump_on_us=%.2f pump_run_duty=%.5f pump_run_dir=%d\n",
          avr->cycle * 1000.0 / avr->frequency, pwm_ocr(), pwm_connected(), pump_duty(),
          dir_level, fill_level, drain_level, led_level, adc0_mv, flow_hz,
          (unsigned long long)pulses_sent, resets, (unsigned long long)rx_dropped,
          (unsigned long long)tx_lost, high_us(pump_high, pump_level, pump_rise),
          high_us(fill_high, fill_level, fill_rise), high_us(drain_high, drain_level, drain_rise),
          (unsigned long long)adc_conversions, drop_level, pump_on_us(), pump_run_duty,
          pump_run_dir);
  fflush(out);
}

static int state_changed = 0;

static void pump_pin_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  int level = value & 1;
  if (level == pump_level) return;
  pump_level = level;
  pump_edge = avr->cycle;
  track_pump_driven();
  if (!level) pump_high += avr->cycle - pump_rise;
  if (level) {
    pump_prev_rise = pump_rise;
    pump_rise = avr->cycle;
    pump_run_dir = dir_level;
    pump_run_duty = pwm_connected() ? (pwm_ocr() + 1) / 256.0 : 1.0;   /* fast PWM; 255: HIGH */
    if (pump_prev_rise && pump_fall > pump_prev_rise && pump_rise > pump_fall) {
      double d = (double)(pump_fall - pump_prev_rise) / (double)(pump_rise - pump_prev_rise);
      if (fabs(d - pump_duty_edges) > DUTY_CHANGE) state_changed = 1;
      pump_duty_edges = d;
    }
  } else {
    pump_fall = avr->cycle;
  }
}

static void level_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  int *level = (int *)param;
  int now = value & 1;
  if (*level != now) {
    state_changed = 1;
    avr_cycle_count_t *acc = level == &fill_level ? &fill_high
                             : level == &drain_level ? &drain_high : NULL;
    avr_cycle_count_t *rise = level == &fill_level ? &fill_rise
                              : level == &drain_level ? &drain_rise : NULL;
    if (acc && now) *rise = avr->cycle;
    if (acc && !now) *acc += avr->cycle - *rise;
  }
  *level = now;
}

static avr_irq_t *pin_irq(char port, int bit) {
  return avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
}

/* --- flow sensor: square wave on D2 (falling edge = one pulse) ------------------------- */
static avr_cycle_count_t flow_toggle(avr_t *a, avr_cycle_count_t when, void *param) {
  (void)param;
  if (flow_hz <= 0.0) {
    flow_level = 1;
    avr_raise_irq(flow_irq, 1);
    return 0;
  }
  flow_level = !flow_level;
  if (!flow_level) pulses_sent++;
  avr_raise_irq(flow_irq, flow_level);
  avr_cycle_count_t half = (avr_cycle_count_t)(a->frequency / (2.0 * flow_hz) + 0.5);
  flow_next = when + (half ? half : 1);
  return flow_next;
}

/* A new rate keeps the wave's phase: the part of the half period still to run is scaled to
 * the new rate, so a plant bridge that updates the rate every frame loses no pulses. */
static void set_flow(double hz) {
  double old_hz = flow_hz;
  flow_hz = hz < 0 ? 0 : hz;
  avr_cycle_timer_cancel(avr, flow_toggle, NULL);
  if (flow_hz > 0) {
    avr_cycle_count_t half = (avr_cycle_count_t)(avr->frequency / (2.0 * flow_hz) + 0.5);
    avr_cycle_count_t wait = half;
    if (old_hz > 0 && flow_next >= avr->cycle)
      wait = (avr_cycle_count_t)((flow_next - avr->cycle) * (old_hz / flow_hz) + 0.5);
    if (!wait) wait = 1;
    flow_next = avr->cycle + wait;
    avr_cycle_timer_register(avr, wait, flow_toggle, NULL);
  } else {
    flow_level = 1;
    avr_raise_irq(flow_irq, 1);
  }
}

/* Reset detector: the CPU is at the reset vector (address 0) only right after a reset (an
 * external `reset` or the AVR watchdog; the firmware never jumps there). The power-on start
 * is not counted. A reset loses the inputs simavr holds: they are put back. */
static int at_reset_vector = 1;

static void set_flow(double hz);
static void set_adc0(double volts);

static void check_reset(void) {
  if (avr->pc != 0) {
    at_reset_vector = 0;
    return;
  }
  if (at_reset_vector) return;
  at_reset_vector = 1;
  resets++;
  set_flow(flow_hz);
  set_adc0(adc0_v);
  state_changed = 1;
}

static double clip_adc_v(double volts) {
  if (volts < 0) return 0;
  if (volts > VBS_ADC_REFERENCE_MV / 1000.0) return VBS_ADC_REFERENCE_MV / 1000.0;
  return volts;
}

static void raise_adc0_mv(uint32_t mv) {
  avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + VBS_PRESSURE_ADC_CHANNEL),
                mv);
}

static void set_adc0(double volts) {
  adc0_v = clip_adc_v(volts);
  adc0_mv = (uint32_t)lround(adc0_v * 1000.0);
  raise_adc0_mv(adc0_mv);
}

/* --- per-conversion noise: xorshift64* uniform, Box-Muller normal ------------------------ */
static double uniform01(void) {
  rng_state ^= rng_state >> 12;
  rng_state ^= rng_state << 25;
  rng_state ^= rng_state >> 27;
  return ((rng_state * 0x2545F4914F6CDD1DULL) >> 11) * (1.0 / 9007199254740992.0);
}

static double gaussian(void) {
  double u1 = uniform01(), u2 = uniform01();
  if (u1 < 1e-300) u1 = 1e-300;
  return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

/* A conversion starts (ADSC written): the input it will convert gets a fresh noise sample
 * (simavr reads the channel value when the firmware reads ADCL, after the conversion). */
static void adc_trigger_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)value; (void)param;
  adc_conversions++;
  if (adc0_noise_v <= 0.0) return;
  double v = clip_adc_v(adc0_v + adc0_noise_v * gaussian());
  raise_adc0_mv((uint32_t)lround(v * 1000.0));
}

/* --- UART <-> pty ---------------------------------------------------------------------- */
static void uart_out_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)param;
  uint8_t b = (uint8_t)value;
  if (write(pty_master, &b, 1) != 1) tx_lost++;   /* nobody reading and the pty is full */
}

static void uart_flush_in(void) {
  while (uart_xon && rx_head != rx_tail) {
    uint8_t b = rx_ring[rx_tail];
    rx_tail = (rx_tail + 1) % RX_RING;
    avr_raise_irq(uart_in_irq, b);
  }
}

static void uart_xon_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)value; (void)param;
  uart_xon = 1;
  uart_flush_in();
}

static void uart_xoff_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq; (void)value; (void)param;
  uart_xon = 0;
}

static void read_pty(void) {
  uint8_t buf[256];
  ssize_t n = read(pty_master, buf, sizeof buf);
  for (ssize_t i = 0; i < n; ++i) {
    size_t next = (rx_head + 1) % RX_RING;
    if (next == rx_tail) { rx_dropped++; continue; }
    rx_ring[rx_head] = buf[i];
    rx_head = next;
  }
}

static int open_pty(void) {
  if (openpty(&pty_master, &pty_slave, pty_name, NULL, NULL) != 0) return -1;
  struct termios t;
  tcgetattr(pty_slave, &t);
  cfmakeraw(&t);
  tcsetattr(pty_slave, TCSANOW, &t);
  fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
  return 0;
}

/* --- control on stdin ------------------------------------------------------------------ */
static char cmd_buf[256];
static size_t cmd_len = 0;

static int handle_command(char *line) {
  char name[32];
  double x;
  int n = sscanf(line, "%31s %lf", name, &x);
  if (n < 1) return 0;
  if (!strcmp(name, "quit")) { fprintf(out, "ok quit\n"); fflush(out); return 1; }
  if (!strcmp(name, "adc0") && n == 2) { set_adc0(x); state_changed = 1; }
  else if (!strcmp(name, "adc0_noise") && n == 2 && x >= 0) adc0_noise_v = x;
  else if (!strcmp(name, "seed") && n == 2) rng_state = (uint64_t)x * 2654435761ULL + 1;
  else if (!strcmp(name, "step") && n == 2 && x > 0) {
    read_pty();                     /* what the host wrote before the step goes in first */
    uart_flush_in();
    stepping = 1;
    step_until = avr->cycle + avr_usec_to_cycles(avr, (uint32_t)lround(x * 1000.0));
    paused = 0;
    return 0;                       /* answered when the step is done */
  }
  else if (!strcmp(name, "flow_hz") && n == 2 && x >= 0) { set_flow(x); state_changed = 1; }
  else if (!strcmp(name, "report")) print_state();
  else if (!strcmp(name, "report_ms") && n == 2 && x >= 0) report_ms = (uint32_t)x;
  else if (!strcmp(name, "speed") && n == 2 && x >= 0) { speed = x; rebase_clock(); }
  else if (!strcmp(name, "run")) { paused = 0; rebase_clock(); }
  else if (!strcmp(name, "reset")) {
    avr_reset(avr);
    check_reset();              /* counted, inputs restored */
  } else {
    fprintf(out, "err unknown or malformed command: %s\n", line);
    fflush(out);
    return 0;
  }
  fprintf(out, "ok %s\n", name);
  fflush(out);
  return 0;
}

static int read_stdin(void) {
  char buf[256];
  ssize_t n = read(STDIN_FILENO, buf, sizeof buf);
  if (n <= 0) return 1;   /* EOF: the controlling process is gone */
  for (ssize_t i = 0; i < n; ++i) {
    if (buf[i] == '\n') {
      cmd_buf[cmd_len] = 0;
      cmd_len = 0;
      if (handle_command(cmd_buf)) return 1;
    } else if (cmd_len < sizeof cmd_buf - 1) {
      cmd_buf[cmd_len++] = buf[i];
    }
  }
  return 0;
}

/* Poll stdin and the pty; wait up to timeout_us. Returns 1 to quit. */
static int poll_io(long timeout_us) {
  fd_set rd;
  FD_ZERO(&rd);
  FD_SET(STDIN_FILENO, &rd);
  FD_SET(pty_master, &rd);
  struct timeval tv = {timeout_us / 1000000, timeout_us % 1000000};
  int maxfd = pty_master > STDIN_FILENO ? pty_master : STDIN_FILENO;
  if (select(maxfd + 1, &rd, NULL, NULL, &tv) <= 0) return 0;
  if (FD_ISSET(pty_master, &rd)) read_pty();
  if (FD_ISSET(STDIN_FILENO, &rd) && read_stdin()) return 1;
  return 0;
}

static void throttle(void) {
  if (speed <= 0) return;
  double sim_s = (avr->cycle - cycle_ref) / (double)avr->frequency;
  double wall_s = now_s() - (wall_ref.tv_sec + wall_ref.tv_nsec * 1e-9);
  double ahead = sim_s / speed - wall_s;
  if (ahead > 0.0005) {
    struct timespec ts = {(time_t)ahead, (long)((ahead - (time_t)ahead) * 1e9)};
    nanosleep(&ts, NULL);
  } else if (ahead < -0.25) {
    rebase_clock();   /* host too slow to keep up: do not burst to catch up */
  }
}

static void usage(const char *argv0) {
  fprintf(stderr, "usage: %s --elf FILE [--speed X] [--report-ms N] [--paused] [--seed N]\n",
          argv0);
  exit(2);
}

int main(int argc, char **argv) {
  const char *elf = NULL;
  for (int i = 1; i < argc; ++i) {
    if (!strcmp(argv[i], "--elf") && i + 1 < argc) elf = argv[++i];
    else if (!strcmp(argv[i], "--speed") && i + 1 < argc) speed = atof(argv[++i]);
    else if (!strcmp(argv[i], "--report-ms") && i + 1 < argc) report_ms = atoi(argv[++i]);
    else if (!strcmp(argv[i], "--paused")) paused = 1;
    else if (!strcmp(argv[i], "--seed") && i + 1 < argc)
      rng_state = (uint64_t)atoll(argv[++i]) * 2654435761ULL + 1;
    else usage(argv[0]);
  }
  if (!elf) usage(argv[0]);

  /* simavr prints to stdout in places: keep our report stream separate */
  int report_fd = dup(STDOUT_FILENO);
  dup2(STDERR_FILENO, STDOUT_FILENO);
  out = fdopen(report_fd, "w");
  setvbuf(out, NULL, _IOLBF, 0);
  avr_global_logger_set(logger);

  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf, &fw) != 0) {
    fprintf(stderr, "vbs_harness: cannot read firmware %s\n", elf);
    return 1;
  }
  avr = avr_make_mcu_by_name("atmega328p");
  if (!avr) return 1;
  avr_init(avr);
  avr->log = LOG_WARNING;
  fw.frequency = F_CPU_HZ;
  avr_load_firmware(avr, &fw);
  avr->frequency = F_CPU_HZ;
  avr->vcc = avr->avcc = avr->aref = VBS_ADC_REFERENCE_MV;
  avr->sleep = sleep_skip;

  if (open_pty() != 0) {
    fprintf(stderr, "vbs_harness: openpty failed: %s\n", strerror(errno));
    return 1;
  }
  uint32_t flags = 0;
  avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
  flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          uart_out_hook, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                          uart_xon_hook, NULL);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                          uart_xoff_hook, NULL);
  uart_in_irq = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);

  avr_irq_register_notify(pin_irq(VBS_PIN_PUMP_PWM_PORT, VBS_PIN_PUMP_PWM_BIT), pump_pin_hook,
                          NULL);
  avr_irq_register_notify(pin_irq(VBS_PIN_PUMP_DIR_PORT, VBS_PIN_PUMP_DIR_BIT), level_hook,
                          &dir_level);
  avr_irq_register_notify(pin_irq(VBS_PIN_FILL_VALVE_PORT, VBS_PIN_FILL_VALVE_BIT), level_hook,
                          &fill_level);
  avr_irq_register_notify(pin_irq(VBS_PIN_DRAIN_VALVE_PORT, VBS_PIN_DRAIN_VALVE_BIT),
                          level_hook, &drain_level);
  avr_irq_register_notify(pin_irq(VBS_PIN_STATUS_LED_PORT, VBS_PIN_STATUS_LED_BIT), level_hook,
                          &led_level);
  avr_irq_register_notify(pin_irq(VBS_PIN_DROP_WEIGHT_PORT, VBS_PIN_DROP_WEIGHT_BIT), level_hook,
                          &drop_level);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER),
                          adc_trigger_hook, NULL);
  flow_irq = pin_irq(VBS_PIN_FLOW_PORT, VBS_PIN_FLOW_BIT);
  avr_raise_irq(flow_irq, 1);
  set_adc0(0.0);

  fprintf(out, "ready pty=%s mcu=atmega328p f_cpu=%lu speed=%g paused=%d\n", pty_name,
          (unsigned long)avr->frequency, speed, paused);
  fflush(out);

  const avr_cycle_count_t tick = avr_usec_to_cycles(avr, TICK_US);
  avr_cycle_count_t next_tick = avr->cycle + tick;
  avr_cycle_count_t next_report = avr->cycle + avr_usec_to_cycles(avr, report_ms * 1000);
  rebase_clock();
  for (;;) {
    if (paused) {
      if (poll_io(100000)) break;
      next_tick = avr->cycle + tick;
      continue;
    }
    check_reset();
    int state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) {
      fprintf(out, "err cpu stopped (state %d)\n", state);
      fflush(out);
      return 3;
    }
    if (stepping && avr->cycle >= step_until) {
      stepping = 0;
      paused = 1;
      print_state();
      fprintf(out, "ok step\n");
      fflush(out);
      continue;
    }
    if (avr->cycle < next_tick) continue;
    next_tick += tick;
    track_pump_driven();
    if (poll_io(0)) break;
    uart_flush_in();
    if (state_changed || (report_ms && avr->cycle >= next_report)) {
      if (avr->cycle >= next_report)
        next_report = avr->cycle + avr_usec_to_cycles(avr, report_ms ? report_ms * 1000 : 1000000);
      state_changed = 0;
      print_state();
    }
    if (!stepping) throttle();
  }
  close(pty_master);
  close(pty_slave);
  return 0;
}
