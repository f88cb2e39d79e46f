/* Robot side of the Convoy serial protocol; see link.h and api-spec/serial-protocol.md. */
#include "link.h"

#include <string.h>

#define PROTOCOL_VERSION 0x01
#define KIND_COMMAND 0x01
#define KIND_HEARTBEAT 0x02
#define KIND_STATUS 0x81
#define STATUS_PAYLOAD_LEN 11
#define MAX_BODY_LEN 17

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
    body[0] = PROTOCOL_VERSION;
    body[1] = KIND_STATUS;
    put_le16(body + 2, link->tx_seq++);
    put_le16(body + 4, link->ack_seq);
    body[6] = link->tripped;
    put_le16(body + 7, (uint16_t)link->setpoint.left_mrad_s);
    put_le16(body + 9, (uint16_t)link->setpoint.right_mrad_s);
    put_le16(body + 11, link->frames_ok);
    put_le16(body + 13, link->frames_malformed);
    put_le16(body + 15, link_crc16(body, 15));
    return cobs_frame(body, MAX_BODY_LEN, out);
}

/* Checks and applies one decoded body; returns the Status length or 0. */
static uint8_t handle_body(link_t *link, const uint8_t *body, int8_t n, uint32_t now_ms,
                           uint8_t *out)
{
    if (n < 6 || link_crc16(body, (uint8_t)(n - 2)) != le16(body + n - 2)
        || body[0] != PROTOCOL_VERSION) {
        link->frames_malformed++;
        return 0;
    }
    if (body[1] == KIND_COMMAND && n == 10) {
        link->setpoint.left_mrad_s = (int16_t)le16(body + 4);
        link->setpoint.right_mrad_s = (int16_t)le16(body + 6);
        link->tripped = 0;
        link->last_command_ms = now_ms;
    } else if (!(body[1] == KIND_HEARTBEAT && n == 6)) {
        link->frames_malformed++;
        return 0;
    }
    link->frames_ok++;
    link->ack_seq = le16(body + 2);
    return encode_status(link, out);
}

uint8_t link_receive(link_t *link, uint8_t byte, uint32_t now_ms, uint8_t *out)
{
    if (byte != 0) {
        if (link->run_len == LINK_MAX_ENCODED_LEN) {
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
