/*
 * hil_protocol.h - HIL protocol version 2: the request and reply datagrams.
 *
 * Byte for byte the datagrams of sea_fmu/hil/protocol.py (its module text is the
 * specification: layout, flags, status bits, session rules). Portable C99: no
 * allocation, no OS calls; the only library functions used are memcpy, memset and
 * snprintf (for the messages, which may be skipped by passing msg = NULL).
 *
 * All fields little-endian, no padding, whatever the host's byte order. Floats are
 * IEEE 754 binary64 (the host's double must be binary64, which C99 Annex F hosts and
 * every FPU in practice provide; hil_protocol.c refuses to compile otherwise).
 *
 *   request (56 bytes, + 16 tag): seq u32, version u16, flags u16, session u64,
 *                                 t, h, omega_d, phi_L_in, tau_h f64
 *   reply   (92 bytes, + 16 tag): seq u32, version u16, reserved u16, session u64,
 *                                 nonce u64, t, tau_L_meas, phi_A, phi_L, omega_L,
 *                                 tau_L, omega_A, omega_cmd f64, status u32
 *   tag: the first 16 bytes of HMAC-SHA256(key, all bytes before it), keyed links only.
 */
#ifndef SEA_HIL_PROTOCOL_H
#define SEA_HIL_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "sha256.h"

#define SEA_HIL_VERSION 2
#define SEA_HIL_REQUEST_SIZE 56
#define SEA_HIL_REPLY_SIZE 92
#define SEA_HIL_TAG_SIZE 16
/* The largest datagram of the protocol (a tagged reply) [bytes]. */
#define SEA_HIL_MAX_DATAGRAM (SEA_HIL_REPLY_SIZE + SEA_HIL_TAG_SIZE)

#define SEA_HIL_FLAG_HELLO 1u
#define SEA_HIL_FLAG_STOP 2u

#define SEA_HIL_STATUS_OK 0u
#define SEA_HIL_STATUS_STOPPED 1u      /* the rig stopped safely, omega_d = 0 held */
#define SEA_HIL_STATUS_REPLAY 2u       /* the stored reply of a repeated seq */
#define SEA_HIL_STATUS_TIME_GAP 4u     /* t was not the rig's time (a request was lost) */
#define SEA_HIL_STATUS_BAD_INPUT 8u    /* the request was refused */
#define SEA_HIL_STATUS_NOT_STEPPED 16u /* the rig did not execute this step request */

/* Largest communication step a rig executes [s] (protocol.H_MAX). */
#define SEA_HIL_H_MAX 1.0
/* Largest forward jump of seq accepted (protocol.SEQ_WINDOW). */
#define SEA_HIL_SEQ_WINDOW 16u
/* Key size bounds [bytes] (protocol.KEY_MIN_BYTES, KEY_MAX_BYTES). */
#define SEA_HIL_KEY_MIN 16u
#define SEA_HIL_KEY_MAX 4096u

typedef struct {
    uint32_t seq;      /* HELLO: 0; then +1 per datagram of the session (mod 2^32) */
    uint16_t flags;    /* 0 step, SEA_HIL_FLAG_HELLO, SEA_HIL_FLAG_STOP */
    uint64_t session;  /* HELLO: the bridge's nonce; else the rig's session id */
    double t;          /* communication point [s] */
    double h;          /* step size [s] (0 with HELLO/STOP) */
    double omega_d;    /* velocity command [rad/s] */
    double phi_L_in;   /* prescribed load angle (load_mode 1) [rad] */
    double tau_h;      /* human torque (load_mode 2) [N.m] */
} SeaHilRequest;

/* The plant values of a reply, in datagram order (protocol.REPLY_VALUES). */
typedef struct {
    double tau_L_meas;  /* measured spring torque [N.m] */
    double phi_A;       /* winch angle [rad] */
    double phi_L;       /* load angle [rad] */
    double omega_L;     /* load speed [rad/s] */
    double tau_L;       /* true spring torque (a real rig sends tau_L_meas) [N.m] */
    double omega_A;     /* winch speed [rad/s] */
    double omega_cmd;   /* command after the rig's saturation [rad/s] */
} SeaHilValues;

typedef struct {
    uint32_t seq;        /* seq of the request answered */
    uint64_t session;    /* the session id */
    uint64_t nonce;      /* HELLO reply: the HELLO's nonce; else 0 */
    double t;            /* time of the measurement [s] */
    SeaHilValues v;
    uint32_t status;     /* SEA_HIL_STATUS_* bits */
} SeaHilReply;

/* A link's key: none (set = 0), or a prepared HMAC-SHA256 key. */
typedef struct {
    int set;
    SeaHmacKey hmac;
} SeaHilKey;

/* What decoding found. */
typedef enum {
    SEA_HIL_OK = 0,        /* decoded */
    SEA_HIL_MALFORMED = 1, /* size, version or flags wrong (protocol.ProtocolError) */
    SEA_HIL_BAD_TAG = 2    /* tag missing or wrong (protocol.AuthenticationError) */
} SeaHilResult;

/* Prepare the key key[0..n): n = 0 is "no key"; returns 0 if 0 < n < SEA_HIL_KEY_MIN
 * or n > SEA_HIL_KEY_MAX (protocol.check_key), 1 otherwise. */
int sea_hil_key(SeaHilKey *k, const void *key, size_t n);

/* Encode into out (SEA_HIL_MAX_DATAGRAM bytes suffice); returns the datagram's size
 * (56 or 72, resp. 92 or 108). k may be NULL (no key). */
size_t sea_hil_encode_request(const SeaHilRequest *r, const SeaHilKey *k, uint8_t *out);
size_t sea_hil_encode_reply(const SeaHilReply *r, const SeaHilKey *k, uint8_t *out);

/* Decode data[0..n), checking size, version, tag (if k is set, before any field is
 * read) and, for a request, the flags. On failure *r is untouched and msg gets the
 * reason, in the words of protocol.py ("request of 5 bytes, expected 56"); msg may be
 * NULL. */
SeaHilResult sea_hil_decode_request(const uint8_t *data, size_t n, const SeaHilKey *k,
                                    SeaHilRequest *r, char *msg, size_t size);
SeaHilResult sea_hil_decode_reply(const uint8_t *data, size_t n, const SeaHilKey *k,
                                  SeaHilReply *r, char *msg, size_t size);

/* "ok", or the names of the bits of status, e.g. "stopped, not stepped". */
void sea_hil_status_text(uint32_t status, char *out, size_t size);

#endif /* SEA_HIL_PROTOCOL_H */
