// The host <-> device protocol, version 2 (docs/serial_protocol.md; the Python codec is
// softfd_arduino_bridge/protocol.py). Wire = 0x00 COBS(body) 0x00, body = version type seq length
// payload crc16_le, CRC-16/CCITT-FALSE over version..payload.
#pragma once
#include <stdint.h>

#define PROTOCOL_VERSION 2
#define FIRMWARE_MAJOR 2
#define FIRMWARE_MINOR 0
#define MAX_PAYLOAD 32
#define MAX_BODY (4 + MAX_PAYLOAD + 2)
#define MAX_CHUNK (MAX_BODY + 1)          // the COBS encoding of the longest body

enum : uint8_t {
  MSG_HELLO = 0x01, MSG_SET_COMMAND = 0x02, MSG_HEARTBEAT = 0x03, MSG_CONFIG = 0x04,
  MSG_ACK = 0x80, MSG_HELLO_ACK = 0x81, MSG_TELEMETRY = 0x82,
};
enum : uint8_t { ACK_OK = 0, ACK_BAD_PAYLOAD = 1, ACK_VERSION = 2, ACK_UNKNOWN_TYPE = 3, ACK_NO_SESSION = 4 };

static inline uint16_t crc16(const uint8_t *data, uint8_t n) {
  uint16_t crc = 0xFFFF;
  for (uint8_t i = 0; i < n; i++) {
    crc ^= (uint16_t)data[i] << 8;
    for (uint8_t b = 0; b < 8; b++) crc = (crc & 0x8000) ? (crc << 1) ^ 0x1021 : crc << 1;
  }
  return crc;
}

// COBS decode in place-free form; returns the decoded length, or -1 if malformed.
static inline int cobs_decode(const uint8_t *in, uint8_t n, uint8_t *out) {
  uint8_t k = 0, o = 0;
  while (k < n) {
    uint8_t code = in[k];
    if (code == 0 || (uint16_t)k + code > n) return -1;
    for (uint8_t j = 1; j < code; j++) {
      if (in[k + j] == 0) return -1;
      out[o++] = in[k + j];
    }
    k += code;
    if (code < 255 && k < n) out[o++] = 0;
  }
  return o;
}

// COBS encode; out must hold n + n / 254 + 1 bytes; returns the encoded length.
static inline uint8_t cobs_encode(const uint8_t *in, uint8_t n, uint8_t *out) {
  uint8_t code_at = 0, o = 1, code = 1;
  for (uint8_t i = 0; i < n; i++) {
    if (in[i] == 0) {
      out[code_at] = code; code_at = o++; code = 1;
    } else {
      out[o++] = in[i];
      if (++code == 255) { out[code_at] = code; code_at = o++; code = 1; }
    }
  }
  out[code_at] = code;
  return o;
}
