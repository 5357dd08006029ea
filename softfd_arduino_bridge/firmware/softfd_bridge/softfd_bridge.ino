// softfd_bridge: the Arduino side of the softfd pump/valve bridge (protocol v1, docs/serial_protocol.md).
//
// Commands (signed duty per segment, per mille) drive the pumps and valves of pins.h. Safety, all
// in the firmware so that it holds whatever the host does:
//  - watchdog: no valid SET_COMMAND or HEARTBEAT for timeout_ms (default 250 ms) -> every pump off,
//    every valve closed, until the next valid SET_COMMAND;
//  - duty limit: |duty| <= max_duty (per mille, default 1000);
//  - a segment inflating continuously for max_inflate_ms (default 5000 ms) has its inflate pump
//    stopped until its command is <= 0 again;
//  - a corrupted, truncated, oversized or unknown frame is counted and dropped, never acted on;
//    a frame of another protocol version is refused (ACK_VERSION) and counted.
// Telemetry every 50 ms: applied duties, valves, watchdog state, error counters, uptime, firmware version
// (the protocol version is in every frame's header).
#include "pins.h"
#include "protocol.h"

static int16_t commanded[3] = {0, 0, 0};
static int16_t applied[3] = {0, 0, 0};
static uint16_t timeout_ms = 250, max_duty = 1000, max_inflate_ms = 5000;
static bool tripped = true;                   // safe until the first command
static unsigned long last_valid = 0, last_telemetry = 0;
static unsigned long inflating_since[3] = {0, 0, 0};
static bool inflate_blocked[3] = {false, false, false};
static uint16_t watchdog_trips = 0, crc_errors = 0, framing_errors = 0, unknown_frames = 0, inflate_trips = 0;
static uint8_t tx_seq = 0;

static uint8_t rx[2 * MAX_BODY + 2];
static uint8_t rx_len = 0;
static bool rx_overflow = false;

static void send(uint8_t type, const uint8_t *payload, uint8_t n) {
  uint8_t body[MAX_BODY], wire[MAX_BODY + 2];
  body[0] = PROTOCOL_VERSION; body[1] = type; body[2] = tx_seq++; body[3] = n;
  memcpy(body + 4, payload, n);
  uint16_t crc = crc16(body, 4 + n);
  body[4 + n] = crc & 0xFF; body[5 + n] = crc >> 8;
  uint8_t len = cobs_encode(body, 6 + n, wire);
  wire[len++] = 0;
  Serial.write(wire, len);
}

static void ack(uint8_t seq, uint8_t status) {
  uint8_t p[2] = {seq, status};
  send(MSG_ACK, p, 2);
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
  }
}

static void apply_outputs(unsigned long now) {
  for (uint8_t i = 0; i < 3; i++) {
    int16_t d = tripped ? 0 : commanded[i];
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

static void handle(const uint8_t *body, uint8_t n, unsigned long now) {
  uint8_t type = body[1], seq = body[2], len = body[3];
  const uint8_t *p = body + 4;
  if (body[0] != PROTOCOL_VERSION) { unknown_frames++; ack(seq, ACK_VERSION); return; }
  switch (type) {
    case MSG_HELLO: {
      tripped = true;
      all_safe();
      uint8_t hello[3] = {FIRMWARE_MAJOR, FIRMWARE_MINOR, PROTOCOL_VERSION};
      send(MSG_HELLO_ACK, hello, 3);
      return;
    }
    case MSG_SET_COMMAND:
      if (len != 6) { framing_errors++; ack(seq, ACK_BAD_PAYLOAD); return; }
      for (uint8_t i = 0; i < 3; i++) {
        int16_t d = get_i16(p + 2 * i);
        commanded[i] = d > 1000 ? 1000 : (d < -1000 ? -1000 : d);
      }
      tripped = false;
      last_valid = now;
      ack(seq, ACK_OK);
      return;
    case MSG_HEARTBEAT:
      if (len != 0) { framing_errors++; ack(seq, ACK_BAD_PAYLOAD); return; }
      last_valid = now;
      ack(seq, ACK_OK);
      return;
    case MSG_CONFIG: {
      if (len != 6) { framing_errors++; ack(seq, ACK_BAD_PAYLOAD); return; }
      uint16_t t = get_u16(p), m = get_u16(p + 2), inflate = get_u16(p + 4);
      if (t < 20 || t > 5000 || m > 1000 || inflate < 100 || inflate > 60000) { ack(seq, ACK_BAD_PAYLOAD); return; }
      timeout_ms = t; max_duty = m; max_inflate_ms = inflate;
      ack(seq, ACK_OK);
      return;
    }
    default:
      unknown_frames++;
      ack(seq, ACK_UNKNOWN_TYPE);
  }
}

static void frame_end(unsigned long now) {
  if (rx_overflow) { framing_errors++; return; }
  if (rx_len == 0) return;
  uint8_t body[2 * MAX_BODY + 2];
  int n = cobs_decode(rx, rx_len, body);
  if (n < 6 || n != 6 + body[3] || body[3] > MAX_PAYLOAD) { framing_errors++; return; }
  uint16_t crc = body[n - 2] | (body[n - 1] << 8);
  if (crc16(body, n - 2) != crc) { crc_errors++; return; }
  handle(body, n, now);
}

static void telemetry(unsigned long now) {
  uint8_t p[24];
  for (uint8_t i = 0; i < 3; i++) put_u16(p + 2 * i, (uint16_t)applied[i]);
  uint8_t valves = 0;
  for (uint8_t i = 0; i < 3; i++) if (applied[i] != 0) valves |= 1 << i;
  p[6] = valves; p[7] = tripped ? 1 : 0;
  put_u16(p + 8, watchdog_trips); put_u16(p + 10, crc_errors); put_u16(p + 12, framing_errors);
  put_u16(p + 14, unknown_frames); put_u16(p + 16, inflate_trips);
  p[18] = now & 0xFF; p[19] = (now >> 8) & 0xFF; p[20] = (now >> 16) & 0xFF; p[21] = (now >> 24) & 0xFF;
  p[22] = FIRMWARE_MAJOR; p[23] = FIRMWARE_MINOR;
  send(MSG_TELEMETRY, p, 24);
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
  unsigned long now = millis();
  while (Serial.available() > 0) {
    uint8_t b = Serial.read();
    if (b == 0) {
      frame_end(now);
      rx_len = 0;
      rx_overflow = false;
    } else if (rx_len < sizeof(rx)) {
      rx[rx_len++] = b;
    } else {
      rx_overflow = true;
    }
  }
  if (!tripped && now - last_valid > timeout_ms) {
    tripped = true;
    watchdog_trips++;
  }
  apply_outputs(now);
  if (now - last_telemetry >= 50) {
    last_telemetry = now;
    telemetry(now);
  }
}
