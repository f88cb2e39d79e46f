/* Robot side of the Convoy serial protocol; see link.h and api-spec/serial-protocol.md. */
#include "link.h"

#include <string.h>

#define PROTOCOL_VERSION 0x01
#define AUTH_PROTOCOL_VERSION 0x02
#define KIND_COMMAND 0x01
#define KIND_HEARTBEAT 0x02
#define KIND_STATUS 0x81
#define STATUS_PAYLOAD_LEN 11
#define TAG_LEN 4
#define MAX_BODY_LEN 25

void link_init(link_t *link)
{
    memset(link, 0, sizeof *link);
    link->tripped = 1;
}

uint16_t link_crc16(const uint8_t *bytes, uint8_t len)
{
    uint16_t crc = 0xFFFF;
    while (len--) {
        crc ^= (uint16_t)(*bytes++) << 8;
        for (uint8_t bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

static uint8_t hex_digit(char c)
{
    if (c >= '0' && c <= '9') return (uint8_t)(c - '0');
    if (c >= 'a' && c <= 'f') return (uint8_t)(c - 'a' + 10);
    if (c >= 'A' && c <= 'F') return (uint8_t)(c - 'A' + 10);
    return 0xFF;
}

uint8_t link_set_key(link_t *link, const char *key_hex, uint32_t ceiling,
                     void (*store_ceiling)(uint32_t ceiling))
{
    for (uint8_t i = 0; i < 16; i++) {
        uint8_t hi = hex_digit(key_hex[2 * i]);
        uint8_t lo = hi == 0xFF ? 0xFF : hex_digit(key_hex[2 * i + 1]);
        if (lo == 0xFF) {
            return 0;
        }
        link->key[i] = (uint8_t)(hi << 4 | lo);
    }
    if (key_hex[32] != 0) {
        return 0;
    }
    link->keyed = 1;
    link->last_counter = ceiling;
    link->ceiling = ceiling;
    link->store_ceiling = store_ceiling;
    return 1;
}

static uint64_t load64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int8_t i = 7; i >= 0; i--) {
        v = (v << 8) | p[i];
    }
    return v;
}

#define ROTL(x, b) (uint64_t)(((x) << (b)) | ((x) >> (64 - (b))))

static void sip_round(uint64_t *v)
{
    v[0] += v[1]; v[1] = ROTL(v[1], 13) ^ v[0]; v[0] = ROTL(v[0], 32);
    v[2] += v[3]; v[3] = ROTL(v[3], 16) ^ v[2];
    v[0] += v[3]; v[3] = ROTL(v[3], 21) ^ v[0];
    v[2] += v[1]; v[1] = ROTL(v[1], 17) ^ v[2]; v[2] = ROTL(v[2], 32);
}

static void sip_compress(uint64_t *v, uint64_t m)
{
    v[3] ^= m;
    sip_round(v);
    sip_round(v);
    v[0] ^= m;
}

uint64_t link_siphash24(const uint8_t *key, const uint8_t *data, uint8_t len)
{
    uint64_t k0 = load64(key), k1 = load64(key + 8);
    uint64_t v[4] = {k0 ^ 0x736f6d6570736575ULL, k1 ^ 0x646f72616e646f6dULL,
                     k0 ^ 0x6c7967656e657261ULL, k1 ^ 0x7465646279746573ULL};
    uint8_t i = 0;
    for (; i + 8 <= len; i += 8) {
        sip_compress(v, load64(data + i));
    }
    uint8_t last[8] = {0};
    for (uint8_t k = 0; i + k < len; k++) {
        last[k] = data[i + k];
    }
    last[7] = len;
    sip_compress(v, load64(last));
    v[2] ^= 0xff;
    for (uint8_t r = 0; r < 4; r++) {
        sip_round(v);
    }
    return v[0] ^ v[1] ^ v[2] ^ v[3];
}

/* Whether the 4-byte tag at tag matches the SipHash-2-4 of covered[0..len). */
static uint8_t tag_ok(const link_t *link, const uint8_t *covered, uint8_t len, const uint8_t *tag)
{
    uint64_t mac = link_siphash24(link->key, covered, len);
    uint8_t diff = 0;
    for (uint8_t i = 0; i < TAG_LEN; i++) {
        diff |= (uint8_t)(mac >> (8 * i)) ^ tag[i];
    }
    return diff == 0;
}

static uint16_t le16(const uint8_t *at)
{
    return (uint16_t)at[0] | ((uint16_t)at[1] << 8);
}

static void put_le16(uint8_t *at, uint16_t value)
{
    at[0] = (uint8_t)value;
    at[1] = (uint8_t)(value >> 8);
}

/* Decodes one COBS block into out (at most MAX_BODY_LEN bytes); returns the length or -1. */
static int8_t cobs_decode(const uint8_t *in, uint8_t len, uint8_t *out)
{
    uint8_t i = 0, n = 0;
    while (i < len) {
        uint8_t code = in[i];
        if (code == 0 || (uint16_t)i + code > len) {
            return -1;
        }
        for (uint8_t k = 1; k < code; k++) {
            if (n == MAX_BODY_LEN) {
                return -1;
            }
            out[n++] = in[i + k];
        }
        i += code;
        if (code < 0xFF && i < len) {
            if (n == MAX_BODY_LEN) {
                return -1;
            }
            out[n++] = 0;
        }
    }
    return (int8_t)n;
}

/* COBS-encodes body (len < 254) between two delimiters into out; returns the frame length. */
static uint8_t cobs_frame(const uint8_t *body, uint8_t len, uint8_t *out)
{
    uint8_t n = 0;
    out[n++] = 0;
    uint8_t code_at = n++;
    uint8_t code = 1;
    for (uint8_t i = 0; i < len; i++) {
        if (body[i] == 0) {
            out[code_at] = code;
            code_at = n++;
            code = 1;
        } else {
            out[n++] = body[i];
            code++;
        }
    }
    out[code_at] = code;
    out[n++] = 0;
    return n;
}

static uint8_t encode_status(link_t *link, uint8_t *out)
{
    uint8_t body[MAX_BODY_LEN];
    uint8_t at = 4;
    uint16_t seq = link->tx_seq++;
    body[0] = link->keyed ? AUTH_PROTOCOL_VERSION : PROTOCOL_VERSION;
    body[1] = KIND_STATUS;
    put_le16(body + 2, seq);
    if (link->keyed) {
        /* The robot's own counter is 16 bits wide: the host does not check robot counters. */
        put_le16(body + 4, 0);
        at = 6;
    }
    /* Authenticated: acknowledge the highest accepted counter (its high half follows the
     * payload), so that a restarted host continues above it. */
    put_le16(body + at, link->keyed ? (uint16_t)link->last_counter : link->ack_seq);
    body[at + 2] = link->tripped;
    put_le16(body + at + 3, (uint16_t)link->setpoint.left_mrad_s);
    put_le16(body + at + 5, (uint16_t)link->setpoint.right_mrad_s);
    put_le16(body + at + 7, link->frames_ok);
    put_le16(body + at + 9, link->frames_malformed);
    at += STATUS_PAYLOAD_LEN;
    if (link->keyed) {
        put_le16(body + at, (uint16_t)(link->last_counter >> 16));
        at += 2;
        uint64_t mac = link_siphash24(link->key, body, at);
        for (uint8_t i = 0; i < TAG_LEN; i++) {
            body[at++] = (uint8_t)(mac >> (8 * i));
        }
    }
    put_le16(body + at, link_crc16(body, at));
    return cobs_frame(body, (uint8_t)(at + 2), out);
}

/* Checks and applies one decoded body; returns the Status length or 0. */
static uint8_t handle_body(link_t *link, const uint8_t *body, int8_t n, uint32_t now_ms,
                           uint8_t *out)
{
    uint8_t header = link->keyed ? 6 : 4;    /* version, kind, seq or counter */
    uint8_t trailer = link->keyed ? 6 : 2;   /* tag and CRC, or CRC */
    if (n < header + trailer || link_crc16(body, (uint8_t)(n - 2)) != le16(body + n - 2)
        || body[0] != (link->keyed ? AUTH_PROTOCOL_VERSION : PROTOCOL_VERSION)
        || (link->keyed && !tag_ok(link, body, (uint8_t)(n - 6), body + n - 6))) {
        link->frames_malformed++;
        return 0;
    }
    uint8_t payload_len = (uint8_t)(n - header - trailer);
    uint8_t is_command = body[1] == KIND_COMMAND && payload_len == 4;
    if (!is_command && !(body[1] == KIND_HEARTBEAT && payload_len == 0)) {
        link->frames_malformed++;
        return 0;
    }
    if (link->keyed) {
        uint32_t counter = (uint32_t)le16(body + 2) | ((uint32_t)le16(body + 4) << 16);
        if (counter <= link->last_counter) {
            /* A replay (or a restarted host): refuse it, and say where to continue. */
            link->frames_malformed++;
            return encode_status(link, out);
        }
        if (counter > link->ceiling) {
            link->ceiling = counter + LINK_COUNTER_RESERVE;
            if (link->ceiling < counter) {
                link->ceiling = 0xFFFFFFFFUL;
            }
            if (link->store_ceiling) {
                link->store_ceiling(link->ceiling);
            }
        }
        link->last_counter = counter;
    }
    if (is_command) {
        link->setpoint.left_mrad_s = (int16_t)le16(body + header);
        link->setpoint.right_mrad_s = (int16_t)le16(body + header + 2);
        link->tripped = 0;
        link->last_command_ms = now_ms;
    }
    link->frames_ok++;
    link->ack_seq = le16(body + 2);
    return encode_status(link, out);
}

uint8_t link_receive(link_t *link, uint8_t byte, uint32_t now_ms, uint8_t *out)
{
    if (byte != 0) {
        if (link->run_len == (link->keyed ? LINK_MAX_AUTH_ENCODED_LEN : LINK_MAX_ENCODED_LEN)) {
            link->overflow = 1;
        } else if (!link->overflow) {
            link->run[link->run_len++] = byte;
        }
        return 0;
    }
    uint8_t reply = 0;
    if (link->overflow) {
        link->frames_malformed++;
    } else if (link->run_len > 0) {
        uint8_t body[MAX_BODY_LEN];
        int8_t n = cobs_decode(link->run, link->run_len, body);
        if (n < 0) {
            link->frames_malformed++;
        } else {
            reply = handle_body(link, body, n, now_ms, out);
        }
    }
    link->run_len = 0;
    link->overflow = 0;
    return reply;
}

uint8_t link_watchdog(link_t *link, uint32_t now_ms, uint32_t timeout_ms)
{
    if (link->tripped || now_ms - link->last_command_ms < timeout_ms) {
        return 0;
    }
    link->tripped = 1;
    link->setpoint.left_mrad_s = 0;
    link->setpoint.right_mrad_s = 0;
    return 1;
}
