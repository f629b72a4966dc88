/*
 * sha256.h - SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104) in portable C99.
 *
 * No allocation, no OS calls, no global state: every context lives where the
 * caller puts it. Checked against FIPS 180-4's examples ("abc", the 448-bit
 * message, one million 'a') and RFC 4231's test cases 1-7 (tests/hil/test_rig_c.py).
 */
#ifndef SEA_SHA256_H
#define SEA_SHA256_H

#include <stddef.h>
#include <stdint.h>

#define SEA_SHA256_SIZE 32   /* digest [bytes] */
#define SEA_SHA256_BLOCK 64  /* block [bytes] */

typedef struct {
    uint32_t h[8];                    /* chaining state */
    uint64_t length;                  /* bytes hashed so far */
    uint8_t block[SEA_SHA256_BLOCK];  /* pending bytes */
    size_t fill;                      /* of block */
} SeaSha256;

void sea_sha256_init(SeaSha256 *c);
void sea_sha256_update(SeaSha256 *c, const void *data, size_t n);
void sea_sha256_final(SeaSha256 *c, uint8_t out[SEA_SHA256_SIZE]);
/* One call: out = SHA-256(data[0..n)). */
void sea_sha256(const void *data, size_t n, uint8_t out[SEA_SHA256_SIZE]);

/* An HMAC-SHA256 key, prepared once: the hash states after the inner and the outer
 * padded key block. A tag then costs two hashes of the message's blocks plus two
 * blocks, and the key bytes need not be kept. */
typedef struct {
    SeaSha256 inner, outer;
} SeaHmacKey;

/* Prepare key[0..n) (any length; longer than a block: its SHA-256 is the key). */
void sea_hmac_key(SeaHmacKey *k, const void *key, size_t n);
/* out[0..size) = the first size bytes (size <= 32) of HMAC-SHA256(key, data[0..n)). */
void sea_hmac(const SeaHmacKey *k, const void *data, size_t n, uint8_t *out, size_t size);
/* 1 if a[0..n) == b[0..n), in a time that does not depend on where they differ. */
int sea_equal_ct(const uint8_t *a, const uint8_t *b, size_t n);

#endif /* SEA_SHA256_H */
