// softfd_bridge: the Arduino side of the softfd pump/valve bridge (protocol v2, docs/serial_protocol.md).
//
// Commands (signed duty per segment, per mille) drive the pumps and valves of pins.h. Safety, all
// in the firmware so that it holds whatever the host does:
//  - sessions: pumps run only inside a session, opened by a HELLO of this protocol version and ended
//    by the watchdog; outside one every command is refused (NO_SESSION), so a host that never
//    handshook cannot drive the pumps, and frames queued before a stall cannot either;
//  - watchdog: no accepted SET_COMMAND or HEARTBEAT for timeout_ms (default 250 ms) -> every pump off,
//    every valve closed, the session over until the next HELLO;
//  - duty limit: |duty| <= max_duty (per mille, default 1000);
//  - a segment inflating continuously for max_inflate_ms (default 5000 ms) has its inflate pump
//    stopped and its valve closed until its command is <= 0 again;
//  - a corrupted, truncated or oversized chunk is counted and dropped; a frame of another version,
//    an unknown type, a payload of the wrong size or out of range, or a command outside a session is
//    refused with an ACK saying why and counted; none is ever acted on.
// Telemetry every 50 ms: applied duties, valves, the safe state, counters, uptime, firmware version.
#include "pins.h"
#include "protocol.h"

static const uint16_t DEFAULT_TIMEOUT_MS = 250, DEFAULT_MAX_DUTY = 1000, DEFAULT_MAX_INFLATE_MS = 5000;

static int16_t commanded[3] = {0, 0, 0};
static int16_t applied[3] = {0, 0, 0};
static uint16_t timeout_ms = DEFAULT_TIMEOUT_MS, max_duty = DEFAULT_MAX_DUTY, max_inflate_ms = DEFAULT_MAX_INFLATE_MS;
static bool session = false;                  // pumps are driven only inside a session
static unsigned long last_valid = 0, last_telemetry = 0;
static unsigned long inflating_since[3] = {0, 0, 0};
static bool inflate_blocked[3] = {false, false, false};
static uint16_t watchdog_trips = 0, crc_errors = 0, framing_errors = 0, refused = 0, inflate_trips = 0;
static uint8_t tx_seq = 0;

static uint8_t rx[MAX_CHUNK];
static uint8_t rx_len = 0;
static bool rx_overflow = false;

static void send(uint8_t version, uint8_t type, const uint8_t *payload, uint8_t n) {
  uint8_t body[MAX_BODY], wire[MAX_CHUNK + 2];
  body[0] = version; body[1] = type; body[2] = tx_seq++; body[3] = n;
  memcpy(body + 4, payload, n);
  uint16_t crc = crc16(body, 4 + n);
  body[4 + n] = crc & 0xFF; body[5 + n] = crc >> 8;
  wire[0] = 0;                                // a leading delimiter: noise before it stays apart
  uint8_t len = 1 + cobs_encode(body, 6 + n, wire + 1);
  wire[len++] = 0;
  Serial.write(wire, len);
}

// The answer to an accepted or refused frame, in the version the frame spoke (so that a host of another
// version can read a VERSION refusal), with this device's protocol version.
static void ack(uint8_t version, uint8_t seq, uint8_t status) {
  uint8_t p[3] = {seq, status, PROTOCOL_VERSION};
  if (status != ACK_OK) refused++;
  send(version, MSG_ACK, p, 3);
}

static int16_t get_i16(const uint8_t *p) { return (int16_t)(p[0] | (p[1] << 8)); }
static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static void put_u16(uint8_t *p, uint16_t v) { p[0] = v & 0xFF; p[1] = v >> 8; }

static void all_safe() {
  for (uint8_t i = 0; i < 3; i++) {
    commanded[i] = 0;
    analogWrite(PIN_INFLATE[i], 0);
    analogWrite(PIN_DEFLATE[i], 0);
    digitalWrite(PIN_VALVE[i], VALVE_SAFE);
    applied[i] = 0;
    inflating_since[i] = 0;
    inflate_blocked[i] = false;
  }
}

static void open_session(unsigned long now) {
  all_safe();
  timeout_ms = DEFAULT_TIMEOUT_MS; max_duty = DEFAULT_MAX_DUTY; max_inflate_ms = DEFAULT_MAX_INFLATE_MS;
  session = true;
  last_valid = now;
}

static void apply_outputs(unsigned long now) {
  for (uint8_t i = 0; i < 3; i++) {
    int16_t d = session ? commanded[i] : 0;
    if (d > (int16_t)max_duty) d = max_duty;
    if (d < -(int16_t)max_duty) d = -(int16_t)max_duty;
    if (d > 0) {
      if (inflating_since[i] == 0) inflating_since[i] = now ? now : 1;
      if (!inflate_blocked[i] && now - inflating_since[i] >= max_inflate_ms) {
        inflate_blocked[i] = true;
        inflate_trips++;
      }
      if (inflate_blocked[i]) d = 0;
    } else {
      inflating_since[i] = 0;
      inflate_blocked[i] = false;
    }
    if (d == applied[i]) continue;
    applied[i] = d;
    uint8_t pwm = (uint8_t)(((int32_t)(d > 0 ? d : -d) * 255 + 500) / 1000);
    analogWrite(PIN_INFLATE[i], d > 0 ? pwm : 0);
    analogWrite(PIN_DEFLATE[i], d < 0 ? pwm : 0);
    digitalWrite(PIN_VALVE[i], d != 0 ? VALVE_OPEN : VALVE_SAFE);
  }
}

// Payload size of each host frame type, -1 for a type the device does not accept.
static int8_t payload_size(uint8_t type) {
  switch (type) {
    case MSG_HELLO: case MSG_HEARTBEAT: return 0;
    case MSG_SET_COMMAND: case MSG_CONFIG: return 6;
    default: return -1;
  }
}

static bool in_range(uint8_t type, const uint8_t *p) {
  if (type == MSG_SET_COMMAND) {
    for (uint8_t i = 0; i < 3; i++) {
      int16_t d = get_i16(p + 2 * i);
      if (d < -1000 || d > 1000) return false;
    }
  } else if (type == MSG_CONFIG) {
    uint16_t t = get_u16(p), m = get_u16(p + 2), inflate = get_u16(p + 4);
    if (t < 20 || t > 5000 || m < 1 || m > 1000 || inflate < 100 || inflate > 60000) return false;
  }
  return true;
}

// A frame whose framing and CRC checked: the checks of docs/serial_protocol.md section 1, steps 3-6, in order.
static void handle(const uint8_t *body, unsigned long now) {
  uint8_t version = body[0], type = body[1], seq = body[2], len = body[3];
  const uint8_t *p = body + 4;
  if (version != PROTOCOL_VERSION) { ack(version, seq, ACK_VERSION); return; }
  int8_t size = payload_size(type);
  if (size < 0) { ack(version, seq, ACK_UNKNOWN_TYPE); return; }
  if (len != size || !in_range(type, p)) { ack(version, seq, ACK_BAD_PAYLOAD); return; }
  if (type != MSG_HELLO && !session) { ack(version, seq, ACK_NO_SESSION); return; }
  switch (type) {
    case MSG_HELLO: {
      open_session(now);
      uint8_t hello[4] = {seq, PROTOCOL_VERSION, FIRMWARE_MAJOR, FIRMWARE_MINOR};
      send(PROTOCOL_VERSION, MSG_HELLO_ACK, hello, 4);
      return;
    }
    case MSG_SET_COMMAND:
      for (uint8_t i = 0; i < 3; i++) commanded[i] = get_i16(p + 2 * i);
      last_valid = now;
      break;
    case MSG_HEARTBEAT:
      last_valid = now;
      break;
    case MSG_CONFIG:
      timeout_ms = get_u16(p); max_duty = get_u16(p + 2); max_inflate_ms = get_u16(p + 4);
      break;
  }
  ack(version, seq, ACK_OK);
}

static void frame_end(unsigned long now) {
  if (rx_overflow) { framing_errors++; return; }
  if (rx_len == 0) return;                    // an idle delimiter
  uint8_t body[MAX_BODY];
  int n = cobs_decode(rx, rx_len, body);
  if (n < 6 || body[3] > MAX_PAYLOAD || n != 6 + body[3]) { framing_errors++; return; }
  uint16_t crc = body[n - 2] | (body[n - 1] << 8);
  if (crc16(body, n - 2) != crc) { crc_errors++; return; }
  handle(body, now);
}

static void telemetry(unsigned long now) {
  uint8_t p[24];
  for (uint8_t i = 0; i < 3; i++) put_u16(p + 2 * i, (uint16_t)applied[i]);
  uint8_t valves = 0;
  for (uint8_t i = 0; i < 3; i++) if (applied[i] != 0) valves |= 1 << i;
  p[6] = valves; p[7] = session ? 0 : 1;
  put_u16(p + 8, watchdog_trips); put_u16(p + 10, crc_errors); put_u16(p + 12, framing_errors);
  put_u16(p + 14, refused); put_u16(p + 16, inflate_trips);
  p[18] = now & 0xFF; p[19] = (now >> 8) & 0xFF; p[20] = (now >> 16) & 0xFF; p[21] = (now >> 24) & 0xFF;
  p[22] = FIRMWARE_MAJOR; p[23] = FIRMWARE_MINOR;
  send(PROTOCOL_VERSION, MSG_TELEMETRY, p, 24);
}

void setup() {
  for (uint8_t i = 0; i < 3; i++) {
    pinMode(PIN_INFLATE[i], OUTPUT);
    pinMode(PIN_DEFLATE[i], OUTPUT);
    pinMode(PIN_VALVE[i], OUTPUT);
  }
  all_safe();
  Serial.begin(115200);
}

void loop() {
  while (Serial.available() > 0) {
    uint8_t b = Serial.read();
    if (b == 0) {
      frame_end(millis());                     // stamped when complete: the watchdog counts from acceptance
      rx_len = 0;
      rx_overflow = false;
    } else if (rx_len < sizeof(rx)) {
      rx[rx_len++] = b;
    } else {
      rx_overflow = true;
    }
  }
  unsigned long now = millis();                // after the frames: never before a stamp just taken
  if (session && now - last_valid > timeout_ms) {
    session = false;
    watchdog_trips++;
    all_safe();
  }
  apply_outputs(now);
  if (now - last_telemetry >= 50) {
    last_telemetry = now;
    telemetry(now);
  }
}
