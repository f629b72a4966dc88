/*
 * sha256.c - SHA-256 (FIPS 180-4 section 6.2) and HMAC-SHA256 (RFC 2104).
 */
#include <string.h>

#include "sha256.h"

static const uint32_t K[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u,
    0x923f82a4u, 0xab1c5ed5u, 0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u,
    0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u, 0xe49b69c1u, 0xefbe4786u,
    0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u,
    0x06ca6351u, 0x14292967u, 0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u,
    0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u, 0xa2bfe8a1u, 0xa81a664bu,
    0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au,
    0x5b9cca4fu, 0x682e6ff3u, 0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u,
    0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u};

static uint32_t rotr(uint32_t x, int n)
{
    return (x >> n) | (x << (32 - n));
}

static uint32_t load_be32(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3];
}

static void store_be32(uint8_t *p, uint32_t x)
{
    p[0] = (uint8_t)(x >> 24);
    p[1] = (uint8_t)(x >> 16);
    p[2] = (uint8_t)(x >> 8);
    p[3] = (uint8_t)x;
}

/* The message schedule W[0..63] of one block (FIPS 180-4 6.2.2 step 1). */
static void schedule(const uint8_t *block, uint32_t w[64])
{
    int t;
    for (t = 0; t < 16; t++) {
        w[t] = load_be32(block + 4 * t);
    }
    for (t = 16; t < 64; t++) {
        uint32_t s0 = rotr(w[t - 15], 7) ^ rotr(w[t - 15], 18) ^ (w[t - 15] >> 3);
        uint32_t s1 = rotr(w[t - 2], 17) ^ rotr(w[t - 2], 19) ^ (w[t - 2] >> 10);
        w[t] = w[t - 16] + s0 + w[t - 7] + s1;
    }
}

/* One block into the chaining state (FIPS 180-4 6.2.2 steps 2-4), the eight working
 * variables a..h in locals. */
static void compress(uint32_t h[8], const uint8_t *block)
{
    uint32_t w[64];
    uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4], f = h[5], g = h[6], k = h[7];
    int t;
    schedule(block, w);
    for (t = 0; t < 64; t++) {
        uint32_t t1 = k + (rotr(e, 6) ^ rotr(e, 11) ^ rotr(e, 25)) + ((e & f) ^ (~e & g))
                      + K[t] + w[t];
        uint32_t t2 = (rotr(a, 2) ^ rotr(a, 13) ^ rotr(a, 22)) + ((a & b) ^ (a & c) ^ (b & c));
        k = g;
        g = f;
        f = e;
        e = d + t1;
        d = c;
        c = b;
        b = a;
        a = t1 + t2;
    }
    h[0] += a;
    h[1] += b;
    h[2] += c;
    h[3] += d;
    h[4] += e;
    h[5] += f;
    h[6] += g;
    h[7] += k;
}

void sea_sha256_init(SeaSha256 *c)
{
    static const uint32_t h0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    memcpy(c->h, h0, sizeof h0);
    c->length = 0;
    c->fill = 0;
}

void sea_sha256_update(SeaSha256 *c, const void *data, size_t n)
{
    const uint8_t *p = (const uint8_t *)data;
    c->length += n;
    while (n > 0) {
        size_t take = SEA_SHA256_BLOCK - c->fill;
        if (take > n) {
            take = n;
        }
        memcpy(c->block + c->fill, p, take);
        c->fill += take;
        p += take;
        n -= take;
        if (c->fill == SEA_SHA256_BLOCK) {
            compress(c->h, c->block);
            c->fill = 0;
        }
    }
}

void sea_sha256_final(SeaSha256 *c, uint8_t out[SEA_SHA256_SIZE])
{
    uint64_t bits = c->length * 8u;
    int i;
    c->block[c->fill++] = 0x80;
    if (c->fill > SEA_SHA256_BLOCK - 8) {
        memset(c->block + c->fill, 0, SEA_SHA256_BLOCK - c->fill);
        compress(c->h, c->block);
        c->fill = 0;
    }
    memset(c->block + c->fill, 0, SEA_SHA256_BLOCK - 8 - c->fill);
    for (i = 0; i < 8; i++) {
        c->block[SEA_SHA256_BLOCK - 1 - i] = (uint8_t)(bits >> (8 * i));
    }
    compress(c->h, c->block);
    for (i = 0; i < 8; i++) {
        store_be32(out + 4 * i, c->h[i]);
    }
}

void sea_sha256(const void *data, size_t n, uint8_t out[SEA_SHA256_SIZE])
{
    SeaSha256 c;
    sea_sha256_init(&c);
    sea_sha256_update(&c, data, n);
    sea_sha256_final(&c, out);
}

void sea_hmac_key(SeaHmacKey *k, const void *key, size_t n)
{
    uint8_t block[SEA_SHA256_BLOCK], pad[SEA_SHA256_BLOCK];
    size_t i;
    memset(block, 0, sizeof block);
    if (n > SEA_SHA256_BLOCK) {
        sea_sha256(key, n, block);
    } else if (n > 0) {
        memcpy(block, key, n);
    }
    for (i = 0; i < SEA_SHA256_BLOCK; i++) {
        pad[i] = (uint8_t)(block[i] ^ 0x36);
    }
    sea_sha256_init(&k->inner);
    sea_sha256_update(&k->inner, pad, sizeof pad);
    for (i = 0; i < SEA_SHA256_BLOCK; i++) {
        pad[i] = (uint8_t)(block[i] ^ 0x5c);
    }
    sea_sha256_init(&k->outer);
    sea_sha256_update(&k->outer, pad, sizeof pad);
    memset(block, 0, sizeof block);
    memset(pad, 0, sizeof pad);
}

void sea_hmac(const SeaHmacKey *k, const void *data, size_t n, uint8_t *out, size_t size)
{
    SeaSha256 c = k->inner;
    uint8_t digest[SEA_SHA256_SIZE];
    sea_sha256_update(&c, data, n);
    sea_sha256_final(&c, digest);
    c = k->outer;
    sea_sha256_update(&c, digest, sizeof digest);
    sea_sha256_final(&c, digest);
    memcpy(out, digest, size < SEA_SHA256_SIZE ? size : SEA_SHA256_SIZE);
}

int sea_equal_ct(const uint8_t *a, const uint8_t *b, size_t n)
{
    uint8_t diff = 0;
    size_t i;
    for (i = 0; i < n; i++) {
        diff = (uint8_t)(diff | (a[i] ^ b[i]));
    }
    return diff == 0;
}
