/*
 * hil_driver.c - the test driver of sea_fmu/hil/c (tests/hil/test_rig_c.py).
 *
 * Reads one command a line from stdin and prints one answer line. Byte strings are
 * hex ("-" for empty), doubles are the hex of their 64 bits, integers decimal.
 *   sha HEX | sharep BYTEHEX COUNT | hmac KEYHEX MSGHEX     -> digest hex
 *   ereq KEYHEX seq flags session t h omega_d phi_L_in tau_h  -> datagram hex
 *   erep KEYHEX seq session nonce t v1..v7 status            -> datagram hex
 *   dreq KEYHEX DATAHEX | drep KEYHEX DATAHEX                -> "ok fields" or "err CODE MSG"
 *   repr BITS                                                -> sea_rig_repr's text
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hil_protocol.h"
#include "sea_rig.h"
#include "sha256.h"

#define LINE (1 << 22)

static char line[LINE];
static uint8_t bytes[LINE / 2], key[LINE / 2];

static size_t unhex(const char *s, uint8_t *out)
{
    size_t n = 0;
    unsigned v;
    if (strcmp(s, "-") == 0) {
        return 0;
    }
    while (s[0] && s[1] && sscanf(s, "%2x", &v) == 1) {
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

static void hex(const uint8_t *p, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        printf("%02x", p[i]);
    }
    printf(n ? "\n" : "-\n");
}

static double dbl(const char *s)
{
    unsigned long long bits = strtoull(s, NULL, 16);
    uint64_t b = (uint64_t)bits;
    double x;
    memcpy(&x, &b, sizeof x);
    return x;
}

static void pdbl(double x)
{
    uint64_t b;
    memcpy(&b, &x, sizeof b);
    printf(" %016llx", (unsigned long long)b);
}

static char *next(void)
{
    return strtok(NULL, " \n");
}

static void digest(const char *cmd)
{
    uint8_t out[SEA_SHA256_SIZE];
    if (strcmp(cmd, "sha") == 0) {
        size_t n = unhex(next(), bytes);
        sea_sha256(bytes, n, out);
    } else if (strcmp(cmd, "sharep") == 0) {
        uint8_t b;
        long count, i;
        SeaSha256 c;
        unhex(next(), &b);
        count = strtol(next(), NULL, 10);
        sea_sha256_init(&c);
        for (i = 0; i < count; i++) {
            sea_sha256_update(&c, &b, 1);
        }
        sea_sha256_final(&c, out);
    } else {
        SeaHmacKey k;
        size_t nk = unhex(next(), key), n;
        n = unhex(next(), bytes);
        sea_hmac_key(&k, key, nk);
        sea_hmac(&k, bytes, n, out, sizeof out);
    }
    hex(out, sizeof out);
}

static void encode(const char *cmd, const SeaHilKey *k)
{
    uint8_t out[SEA_HIL_MAX_DATAGRAM];
    size_t n;
    if (strcmp(cmd, "ereq") == 0) {
        SeaHilRequest r;
        r.seq = (uint32_t)strtoul(next(), NULL, 10);
        r.flags = (uint16_t)strtoul(next(), NULL, 10);
        r.session = (uint64_t)strtoull(next(), NULL, 10);
        r.t = dbl(next());
        r.h = dbl(next());
        r.omega_d = dbl(next());
        r.phi_L_in = dbl(next());
        r.tau_h = dbl(next());
        n = sea_hil_encode_request(&r, k, out);
    } else {
        SeaHilReply r;
        r.seq = (uint32_t)strtoul(next(), NULL, 10);
        r.session = (uint64_t)strtoull(next(), NULL, 10);
        r.nonce = (uint64_t)strtoull(next(), NULL, 10);
        r.t = dbl(next());
        r.v.tau_L_meas = dbl(next());
        r.v.phi_A = dbl(next());
        r.v.phi_L = dbl(next());
        r.v.omega_L = dbl(next());
        r.v.tau_L = dbl(next());
        r.v.omega_A = dbl(next());
        r.v.omega_cmd = dbl(next());
        r.status = (uint32_t)strtoul(next(), NULL, 10);
        n = sea_hil_encode_reply(&r, k, out);
    }
    hex(out, n);
}

static void decode(const char *cmd, const SeaHilKey *k)
{
    char msg[256];
    size_t n = unhex(next(), bytes);
    SeaHilResult res;
    if (strcmp(cmd, "dreq") == 0) {
        SeaHilRequest r;
        res = sea_hil_decode_request(bytes, n, k, &r, msg, sizeof msg);
        if (res == SEA_HIL_OK) {
            printf("ok %lu %u %llu", (unsigned long)r.seq, (unsigned)r.flags,
                   (unsigned long long)r.session);
            pdbl(r.t), pdbl(r.h), pdbl(r.omega_d), pdbl(r.phi_L_in), pdbl(r.tau_h);
        }
    } else {
        SeaHilReply r;
        res = sea_hil_decode_reply(bytes, n, k, &r, msg, sizeof msg);
        if (res == SEA_HIL_OK) {
            printf("ok %lu %llu %llu", (unsigned long)r.seq, (unsigned long long)r.session,
                   (unsigned long long)r.nonce);
            pdbl(r.t), pdbl(r.v.tau_L_meas), pdbl(r.v.phi_A), pdbl(r.v.phi_L);
            pdbl(r.v.omega_L), pdbl(r.v.tau_L), pdbl(r.v.omega_A), pdbl(r.v.omega_cmd);
            printf(" %lu", (unsigned long)r.status);
        }
    }
    if (res != SEA_HIL_OK) {
        printf("err %d %s", (int)res, msg);
    }
    printf("\n");
}

int main(void)
{
    while (fgets(line, sizeof line, stdin) != NULL) {
        char *cmd = strtok(line, " \n");
        SeaHilKey k;
        if (cmd == NULL) {
            continue;
        }
        if (strcmp(cmd, "repr") == 0) {
            char text[64];
            sea_rig_repr(dbl(next()), text, sizeof text);
            printf("%s\n", text);
            fflush(stdout);
            continue;
        }
        if (strcmp(cmd, "sha") == 0 || strcmp(cmd, "sharep") == 0 || strcmp(cmd, "hmac") == 0) {
            digest(cmd);
        } else {
            size_t nk = unhex(next(), key);
            if (!sea_hil_key(&k, key, nk)) {
                printf("badkey\n");
            } else if (cmd[0] == 'e') {
                encode(cmd, &k);
            } else {
                decode(cmd, &k);
            }
        }
        fflush(stdout);
    }
    return 0;
}
