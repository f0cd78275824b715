/* Generated from src/vbs_uno/vbs_uno/c_header.py -- do not edit.
 * Regenerate: python3 src/vbs_uno/vbs_uno/c_header.py */
#ifndef VBS_PROTOCOL_GEN_H
#define VBS_PROTOCOL_GEN_H

#define VBS_PROTOCOL_VERSION 3
#define VBS_FIRMWARE_VERSION "0.3.0"
#define VBS_TALKER "VBS"
#define VBS_BAUD_RATE 115200UL
#define VBS_COMMAND_LINE_MAX 40
#define VBS_REPORT_LINE_MAX 96
#define VBS_CRC8_POLY 0x07

#define VBS_PIN_FLOW 2      /* hall flow sensor, INT0, falling edge, internal pull-up */
#define VBS_PIN_FLOW_PORT 'D'
#define VBS_PIN_FLOW_BIT 2
#define VBS_PIN_PUMP_PWM 5      /* pump MOSFET driver gate, Timer0 OC0B fast PWM ~977 Hz */
#define VBS_PIN_PUMP_PWM_PORT 'D'
#define VBS_PIN_PUMP_PWM_BIT 5
#define VBS_PIN_PUMP_DIR 7      /* pump routing/direction relay: HIGH = fill, LOW = drain */
#define VBS_PIN_PUMP_DIR_PORT 'D'
#define VBS_PIN_PUMP_DIR_BIT 7
#define VBS_PIN_FILL_VALVE 8      /* fill (sea inlet) solenoid driver: HIGH = energised = open */
#define VBS_PIN_FILL_VALVE_PORT 'B'
#define VBS_PIN_FILL_VALVE_BIT 0
#define VBS_PIN_DRAIN_VALVE 9      /* drain (outlet) solenoid driver: HIGH = energised = open */
#define VBS_PIN_DRAIN_VALVE_PORT 'B'
#define VBS_PIN_DRAIN_VALVE_BIT 1
#define VBS_PIN_STATUS_LED 13      /* on-board LED: on while the failsafe holds */
#define VBS_PIN_STATUS_LED_PORT 'B'
#define VBS_PIN_STATUS_LED_BIT 5
#define VBS_PIN_DROP_WEIGHT 4      /* drop-weight release driver (burn wire / latch solenoid MOSFET): HIGH = release; latched HIGH once released */
#define VBS_PIN_DROP_WEIGHT_PORT 'D'
#define VBS_PIN_DROP_WEIGHT_BIT 4
#define VBS_PIN_PRESSURE 14      /* A0: pressure transducer output (analogRead, eq. 8) */
#define VBS_PIN_PRESSURE_PORT 'C'
#define VBS_PIN_PRESSURE_BIT 0
#define VBS_PRESSURE_ADC_CHANNEL 0

#define VBS_ADC_MAX_COUNT 1023
#define VBS_ADC_REFERENCE_MV 5000
#define VBS_OVERSAMPLE 16
#define VBS_PUMP_SUPPLY_MV 14800UL
#define VBS_PUMP_MV_MIN 9000
#define VBS_PUMP_MV_MAX 14000
#define VBS_PWM_TOP 255
#define VBS_HW_WATCHDOG_MS 500

#define VBS_SEQ_MAX 65535UL
#define VBS_SEQ_UNKNOWN (-1)
#define VBS_TELEMETRY_PERIOD_MS_DEFAULT 100
#define VBS_TELEMETRY_PERIOD_MS_MIN 20
#define VBS_TELEMETRY_PERIOD_MS_MAX 10000
#define VBS_WATCHDOG_MS_DEFAULT 2000
#define VBS_WATCHDOG_MS_MIN 200
#define VBS_WATCHDOG_MS_MAX 60000
#define VBS_SAMPLE_COUNT_MIN 1
#define VBS_SAMPLE_COUNT_MAX 64
#define VBS_PULSE_MS_MIN 1
#define VBS_PULSE_MS_MAX 5000
#define VBS_VALVE_SETTLE_MS 50
#define VBS_GUARD_SAMPLE_MS 100

#define VBS_REASON_BAD_CHECKSUM 1
#define VBS_REASON_UNKNOWN_TYPE 2
#define VBS_REASON_BAD_FIELD_COUNT 3
#define VBS_REASON_OUT_OF_RANGE 4
#define VBS_REASON_TOO_LONG 5
#define VBS_REASON_BAD_VERSION 6
#define VBS_REASON_BAD_FRAMING 7
#define VBS_REASON_BAD_NUMBER 8
#define VBS_REASON_REFUSED 9

#define VBS_AUTONOMY_HOST 0
#define VBS_AUTONOMY_LINK_LOSS_DRAIN 1
#define VBS_AUTONOMY_GUARD_DRAIN 2
#define VBS_AUTONOMY_SAFE_HOLD 3
#define VBS_GUARD_OK 0
#define VBS_GUARD_WARNING 1
#define VBS_GUARD_CRITICAL 2
#define VBS_PULSE_NONE 0
#define VBS_PULSE_VALVE 1
#define VBS_PULSE_PUMP 2
#define VBS_DROP_ATTACHED 0
#define VBS_DROP_HOST 1
#define VBS_DROP_DEPTH 2
#define VBS_DROP_GUARD_DRAIN 3

#define VBS_TYPE_PUMP 'P'
#define VBS_TYPE_VALVES 'V'
#define VBS_TYPE_TELEMETRY_PERIOD 'R'
#define VBS_TYPE_WATCHDOG 'W'
#define VBS_TYPE_HEARTBEAT 'H'
#define VBS_TYPE_SAMPLE 'S'
#define VBS_TYPE_VALVE_PULSE 'O'
#define VBS_TYPE_PUMP_PULSE 'U'
#define VBS_TYPE_GUARD_CONFIG 'G'
#define VBS_TYPE_DROP_WEIGHT 'D'
#define VBS_TYPE_BANNER 'B'
#define VBS_TYPE_TELEMETRY 'T'
#define VBS_TYPE_ACK 'A'
#define VBS_TYPE_NAK 'N'

#endif /* VBS_PROTOCOL_GEN_H */
