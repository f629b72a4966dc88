/*
 * hil_protocol.c - HIL protocol version 2 datagrams (see hil_protocol.h).
 */
#include <float.h>
#include <stdio.h>
#include <string.h>

#include "hil_protocol.h"

/* binary64 doubles of 8 bytes: the datagram carries their bits unchanged */
typedef char sea_hil_double_is_binary64[(sizeof(double) == 8 && DBL_MANT_DIG == 53) ? 1 : -1];

static void put_u(uint8_t *p, uint64_t x, int bytes)
{
    int i;
    for (i = 0; i < bytes; i++) {
        p[i] = (uint8_t)(x >> (8 * i));
    }
}

static uint64_t get_u(const uint8_t *p, int bytes)
{
    uint64_t x = 0;
    int i;
    for (i = bytes - 1; i >= 0; i--) {
        x = (x << 8) | p[i];
    }
    return x;
}

static void put_f(uint8_t *p, double x)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    put_u(p, bits, 8);
}

static double get_f(const uint8_t *p)
{
    uint64_t bits = get_u(p, 8);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

int sea_hil_key(SeaHilKey *k, const void *key, size_t n)
{
    memset(k, 0, sizeof *k);
    if (n == 0) {
        return 1;
    }
    if (n < SEA_HIL_KEY_MIN || n > SEA_HIL_KEY_MAX) {
        return 0;
    }
    sea_hmac_key(&k->hmac, key, n);
    k->set = 1;
    return 1;
}

static size_t seal(uint8_t *out, size_t n, const SeaHilKey *k)
{
    if (k == NULL || !k->set) {
        return n;
    }
    sea_hmac(&k->hmac, out, n, out + n, SEA_HIL_TAG_SIZE);
    return n + SEA_HIL_TAG_SIZE;
}

size_t sea_hil_encode_request(const SeaHilRequest *r, const SeaHilKey *k, uint8_t *out)
{
    put_u(out, r->seq, 4);
    put_u(out + 4, SEA_HIL_VERSION, 2);
    put_u(out + 6, r->flags, 2);
    put_u(out + 8, r->session, 8);
    put_f(out + 16, r->t);
    put_f(out + 24, r->h);
    put_f(out + 32, r->omega_d);
    put_f(out + 40, r->phi_L_in);
    put_f(out + 48, r->tau_h);
    return seal(out, SEA_HIL_REQUEST_SIZE, k);
}

size_t sea_hil_encode_reply(const SeaHilReply *r, const SeaHilKey *k, uint8_t *out)
{
    const double v[7] = {r->v.tau_L_meas, r->v.phi_A, r->v.phi_L, r->v.omega_L, r->v.tau_L,
                         r->v.omega_A, r->v.omega_cmd};
    int i;
    put_u(out, r->seq, 4);
    put_u(out + 4, SEA_HIL_VERSION, 2);
    put_u(out + 6, 0, 2);
    put_u(out + 8, r->session, 8);
    put_u(out + 16, r->nonce, 8);
    put_f(out + 24, r->t);
    for (i = 0; i < 7; i++) {
        put_f(out + 32 + 8 * i, v[i]);
    }
    put_u(out + 88, r->status, 4);
    return seal(out, SEA_HIL_REPLY_SIZE, k);
}

/* The size, version and tag checks of protocol._open; what names the datagram. */
static SeaHilResult check_size(size_t n, size_t body, int keyed, const char *what, char *msg,
                               size_t size)
{
    if (keyed && n == body) {
        snprintf(msg, size, "%s without an authentication tag (this end has a key; does the "
                 "other?)", what);
        return SEA_HIL_BAD_TAG;
    }
    if (keyed && n != body + SEA_HIL_TAG_SIZE) {
        snprintf(msg, size, "%s of %lu bytes, expected %lu + %d", what, (unsigned long)n,
                 (unsigned long)body, SEA_HIL_TAG_SIZE);
        return SEA_HIL_MALFORMED;
    }
    if (!keyed && n == body + SEA_HIL_TAG_SIZE) {
        snprintf(msg, size, "%s with an authentication tag, but this end has no key", what);
        return SEA_HIL_MALFORMED;
    }
    if (!keyed && n != body) {
        snprintf(msg, size, "%s of %lu bytes, expected %lu", what, (unsigned long)n,
                 (unsigned long)body);
        return SEA_HIL_MALFORMED;
    }
    return SEA_HIL_OK;
}

static SeaHilResult open_datagram(const uint8_t *data, size_t n, size_t body, const SeaHilKey *k,
                                  const char *what, char *msg, size_t size)
{
    int keyed = k != NULL && k->set;
    unsigned version;
    uint8_t tag[SEA_HIL_TAG_SIZE];
    SeaHilResult res;
    if (n < 8) {
        snprintf(msg, size, "%s of %lu bytes, expected %lu%s", what, (unsigned long)n,
                 (unsigned long)body, keyed ? " + 16" : "");
        return SEA_HIL_MALFORMED;
    }
    version = (unsigned)get_u(data + 4, 2);
    if (version != SEA_HIL_VERSION) {
        snprintf(msg, size, "%s of protocol version %u, expected %d%s", what, version,
                 SEA_HIL_VERSION, version == 1 ? " (version 1 is no longer served: rebuild "
                 "the SeaPlantBridge FMU with this sea-fmu)" : "");
        return SEA_HIL_MALFORMED;
    }
    res = check_size(n, body, keyed, what, msg, size);
    if (res != SEA_HIL_OK || !keyed) {
        return res;
    }
    sea_hmac(&k->hmac, data, body, tag, sizeof tag);
    if (!sea_equal_ct(tag, data + body, sizeof tag)) {
        snprintf(msg, size, "%s with a wrong authentication tag (another key, or altered)", what);
        return SEA_HIL_BAD_TAG;
    }
    return SEA_HIL_OK;
}

SeaHilResult sea_hil_decode_request(const uint8_t *data, size_t n, const SeaHilKey *k,
                                    SeaHilRequest *r, char *msg, size_t size)
{
    unsigned flags;
    SeaHilResult res = open_datagram(data, n, SEA_HIL_REQUEST_SIZE, k, "request", msg, size);
    if (res != SEA_HIL_OK) {
        return res;
    }
    flags = (unsigned)get_u(data + 6, 2);
    if (flags != 0 && flags != SEA_HIL_FLAG_HELLO && flags != SEA_HIL_FLAG_STOP) {
        snprintf(msg, size, "request with flags %#x: expected 0, HELLO (1) or STOP (2)", flags);
        return SEA_HIL_MALFORMED;
    }
    r->seq = (uint32_t)get_u(data, 4);
    r->flags = (uint16_t)flags;
    r->session = get_u(data + 8, 8);
    r->t = get_f(data + 16);
    r->h = get_f(data + 24);
    r->omega_d = get_f(data + 32);
    r->phi_L_in = get_f(data + 40);
    r->tau_h = get_f(data + 48);
    return SEA_HIL_OK;
}

SeaHilResult sea_hil_decode_reply(const uint8_t *data, size_t n, const SeaHilKey *k,
                                  SeaHilReply *r, char *msg, size_t size)
{
    SeaHilResult res = open_datagram(data, n, SEA_HIL_REPLY_SIZE, k, "reply", msg, size);
    if (res != SEA_HIL_OK) {
        return res;
    }
    r->seq = (uint32_t)get_u(data, 4);
    r->session = get_u(data + 8, 8);
    r->nonce = get_u(data + 16, 8);
    r->t = get_f(data + 24);
    r->v.tau_L_meas = get_f(data + 32);
    r->v.phi_A = get_f(data + 40);
    r->v.phi_L = get_f(data + 48);
    r->v.omega_L = get_f(data + 56);
    r->v.tau_L = get_f(data + 64);
    r->v.omega_A = get_f(data + 72);
    r->v.omega_cmd = get_f(data + 80);
    r->status = (uint32_t)get_u(data + 88, 4);
    return SEA_HIL_OK;
}

void sea_hil_status_text(uint32_t status, char *out, size_t size)
{
    static const char *const names[5] = {"stopped", "replay", "time gap", "bad input",
                                         "not stepped"};
    size_t used = 0;
    int i;
    if (size == 0) {
        return;
    }
    out[0] = '\0';
    for (i = 0; i < 5; i++) {
        if (status & (1u << i) && used < size) {
            used += (size_t)snprintf(out + used, size - used, "%s%s", used ? ", " : "", names[i]);
        }
    }
    if (status >> 5 && used < size) {
        used += (size_t)snprintf(out + used, size - used, "%sunknown bits %#lx", used ? ", " : "",
                                 (unsigned long)(status & ~31u));
    }
    if (used == 0) {
        snprintf(out, size, "ok");
    }
}
