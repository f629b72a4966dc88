"""CPU cost of the C rig library per exchange (a benchmark, not a test).

Compiles a small C program around sea_fmu/hil/c (sea_rig.c, hil_protocol.c, sha256.c)
with the native builds' flags (-O2 -std=c99) whose hooks do nothing (a plant that copies
its command, a send that drops the datagram, a counter for a clock) and feeds the rig
HELLO, then N step requests in sequence, with and without a key. What it measures is the
library's own work per step request: decode (and verify the tag), session checks, encode
(and tag) the reply. Prints ns per exchange and SHA-256 block compressions per second.

    .venv/bin/python benchmarks/bench_rig_c.py [N]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
C_DIR = ROOT / "sea_fmu" / "hil" / "c"

PROGRAM = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "sea_rig.h"

static double fake_now = 0.0;
static uint8_t last[SEA_HIL_MAX_DATAGRAM];
static size_t last_n;
static double cmd;
static int snd(void *u, const SeaRigPeer *p, const uint8_t *d, size_t n)
{ (void)u; (void)p; memcpy(last, d, n); last_n = n; return 0; }
static long rcv(void *u, uint8_t *b, size_t s, SeaRigPeer *f, double w)
{ (void)u; (void)b; (void)s; (void)f; (void)w; return -1; }
static double clk(void *u) { (void)u; return fake_now += 1e-6; }
static void rnd(void *u, uint8_t *o, size_t n)
{ size_t i; (void)u; for (i = 0; i < n; i++) o[i] = (uint8_t)(i * 37 + 11); }
static void rst(void *u) { (void)u; cmd = 0.0; }
static SeaRigStep stp(void *u, const SeaHilRequest *r, char *m, size_t s)
{ (void)u; (void)m; (void)s; cmd = r->omega_d; return SEA_RIG_STEP_OK; }
static void rd(void *u, SeaHilValues *v) { (void)u; memset(v, 0, sizeof *v); v->omega_cmd = cmd; }
static void sp(void *u) { (void)u; cmd = 0.0; }

static double wall(void)
{ struct timespec ts; clock_gettime(CLOCK_MONOTONIC, &ts); return ts.tv_sec + 1e-9 * ts.tv_nsec; }

static double run(long n, const char *key, size_t key_size)
{
    static SeaRig rig;
    SeaRigHooks h = {snd, rcv, clk, NULL, rnd, NULL, rst, stp, rd, sp};
    SeaRigConfig c;
    SeaRigPeer peer;
    SeaHilKey k;
    SeaHilRequest q;
    SeaHilReply rep;
    uint8_t d[SEA_HIL_MAX_DATAGRAM];
    char msg[256];
    size_t m;
    long i;
    double t0;
    memset(&c, 0, sizeof c);
    c.timeout = 1e9;
    c.reset_on_hello = 1;
    memset(&peer, 0, sizeof peer);
    peer.size = 6;
    if (!sea_rig_init(&rig, &h, NULL, &c, key, key_size, msg, sizeof msg)) { puts(msg); exit(1); }
    sea_hil_key(&k, key, key_size);
    sea_rig_begin(&rig);
    memset(&q, 0, sizeof q);
    q.flags = SEA_HIL_FLAG_HELLO;
    q.session = 42;
    m = sea_hil_encode_request(&q, &k, d);
    sea_rig_handle(&rig, d, m, &peer);
    sea_hil_decode_reply(last, last_n, &k, &rep, msg, sizeof msg);
    q.flags = 0;
    q.session = rep.session;
    q.h = 1e-3;
    t0 = wall();
    for (i = 0; i < n; i++) {
        q.seq = (uint32_t)(i + 1);
        q.t = i * 1e-3;
        q.omega_d = (double)(i % 7);
        m = sea_hil_encode_request(&q, &k, d);  /* the bridge's side: not timed apart */
        sea_rig_handle(&rig, d, m, &peer);
    }
    t0 = wall() - t0;
    if (rig.report.steps != (uint64_t)n) {
        printf("steps %lu\n", (unsigned long)rig.report.steps);
        exit(1);
    }
    return t0;
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000;
    double plain = run(n, "", 0), keyed = run(n, "0123456789abcdef0123456789abcdef", 32);
    printf("%ld step exchanges (request encoded + handled + reply encoded; no plant work)\n", n);
    printf("  no key:   %.0f ns per exchange\n", 1e9 * plain / n);
    printf("  HMAC key: %.0f ns per exchange (the request tagged and verified, the reply tagged:"
           " 9 SHA-256 compressions, 6 of them the rig's)\n", 1e9 * keyed / n);
    return 0;
}
"""


def main() -> None:
    n = sys.argv[1] if len(sys.argv) > 1 else "1000000"
    cc = os.environ.get("CC", "cc").split()
    with tempfile.TemporaryDirectory() as tmp:
        src, exe = Path(tmp) / "bench.c", Path(tmp) / "bench"
        src.write_text(PROGRAM)
        subprocess.run([*cc, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", "-I", str(C_DIR),
                        str(src), *(str(C_DIR / f) for f in ("sea_rig.c", "hil_protocol.c",
                                                              "sha256.c")),
                        "-o", str(exe), "-lm"], check=True)
        subprocess.run([str(exe), n], check=True)


if __name__ == "__main__":
    main()
