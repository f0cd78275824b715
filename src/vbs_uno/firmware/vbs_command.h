/* Host->Uno command line parser of the VBS serial protocol (docs/protocol.md).
 * Plain C, no Arduino dependency: the same rules as parse_command() in
 * src/vbs_uno/vbs_uno/codec.py, checked in the same order. */
#ifndef VBS_COMMAND_H
#define VBS_COMMAND_H

#include <stddef.h>
#include <stdint.h>

#include "protocol_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

#define VBS_REASON_OK 0

typedef struct {
  char type;       /* VBS_TYPE_* of a command, valid when reason == VBS_REASON_OK */
  int32_t seq;     /* host sequence number, VBS_SEQ_UNKNOWN if it could not be trusted */
  int32_t arg[3];  /* the command's fields after seq, in wire order */
  uint8_t reason;  /* VBS_REASON_OK or VBS_REASON_* for the NAK */
} vbs_command_t;

/* CRC-8/SMBus (poly VBS_CRC8_POLY, init 0) over n bytes. */
uint8_t vbs_crc8(const char *data, size_t n);

/* Parse one line (without '\n' and without a trailing '\r'). */
void vbs_parse_command(const char *line, size_t len, vbs_command_t *out);

#ifdef __cplusplus
}
#endif

#endif /* VBS_COMMAND_H */
