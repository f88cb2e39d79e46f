/*
 * Robot side of the Convoy serial protocol (api-spec/serial-protocol.md): the bounded frame
 * receiver, the message decoder, the Status encoder and the wheel watchdog. Plain C with no
 * Arduino dependency; the sketch feeds it received bytes and the time, and writes what it
 * returns to the serial port.
 */
#ifndef CONVOY_LINK_H
#define CONVOY_LINK_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Longest COBS-encoded body accepted between delimiters (protocol MAX_ENCODED_LEN, and
 * MAX_AUTH_ENCODED_LEN on an authenticated link). */
#define LINK_MAX_ENCODED_LEN 18
#define LINK_MAX_AUTH_ENCODED_LEN 26
/* Longest frame this side sends, delimiters included (an authenticated Status). */
#define LINK_MAX_FRAME_LEN 28
/* An authenticated robot persists a counter ceiling this far above the last accepted
 * counter, so that after a reset it refuses every counter it may have accepted before. */
#define LINK_COUNTER_RESERVE 65536UL

/* Wheel speed set-points in milli-radians per second. */
typedef struct {
    int16_t left_mrad_s;
    int16_t right_mrad_s;
} link_speeds_t;

/* Receiver and watchdog state, one per link. */
typedef struct {
    uint8_t run[LINK_MAX_AUTH_ENCODED_LEN]; /* bytes since the last delimiter */
    uint8_t run_len;
    uint8_t overflow;                  /* the current run is too long: skip to a delimiter */
    uint16_t tx_seq;                   /* next Status sequence number */
    uint16_t ack_seq;                  /* seq of the last valid host frame */
    uint16_t frames_ok;
    uint16_t frames_malformed;
    uint8_t tripped;                   /* 1: wheels stopped by the watchdog (or never commanded) */
    link_speeds_t setpoint;            /* applied set-points (zero while tripped) */
    uint32_t last_command_ms;
    /* Authenticated link (protocol version 2). */
    uint8_t keyed;
    uint8_t key[16];
    uint32_t last_counter;             /* highest host counter accepted (or the ceiling) */
    uint32_t ceiling;                  /* persisted bound: last_counter <= ceiling */
    void (*store_ceiling)(uint32_t ceiling);
} link_t;

/* Power-up state: watchdog tripped, zero set-points, zero counters; an open link. */
void link_init(link_t *link);

/*
 * Makes the link authenticated with the 32-hex-digit key_hex (returns 0 if it is not 32 hex
 * digits). ceiling is the counter ceiling persisted before the reset (0 if none); when an
 * accepted counter passes it, store_ceiling (may be NULL) is called with the new ceiling
 * before the frame is acted on.
 */
uint8_t link_set_key(link_t *link, const char *key_hex, uint32_t ceiling,
                     void (*store_ceiling)(uint32_t ceiling));

/* SipHash-2-4 of data under the 16-byte key. */
uint64_t link_siphash24(const uint8_t *key, const uint8_t *data, uint8_t len);

/*
 * Feeds one received byte at time now_ms. When it completes a valid Command or Heartbeat,
 * writes the Status reply (delimiters included) to out and returns its length; otherwise
 * returns 0. out must hold LINK_MAX_FRAME_LEN bytes.
 */
uint8_t link_receive(link_t *link, uint8_t byte, uint32_t now_ms, uint8_t *out);

/*
 * The watchdog, called from the PID loop: stops the wheels when no valid Command arrived for
 * timeout_ms. Returns 1 when it trips on this call.
 */
uint8_t link_watchdog(link_t *link, uint32_t now_ms, uint32_t timeout_ms);

/* CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR). */
uint16_t link_crc16(const uint8_t *bytes, uint8_t len);

#ifdef __cplusplus
}
#endif

#endif
