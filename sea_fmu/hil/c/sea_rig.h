/*
 * sea_rig.h - the rig side of HIL protocol version 2, for the firmware of an actuator.
 *
 * Serves the SeaPlantBridge FMU (or any protocol v2 client) exactly as the Python
 * VirtualRig (sea_fmu/hil/rig.py) does: one session at a time, bound to the peer that
 * opened it and to a random 64-bit session id; a sequence window; replays answered from
 * the stored reply; HMAC-SHA256 tags with a pre-shared key; a watchdog that stops the
 * plant safely (omega_d = 0) when no new request of the session came for `timeout`
 * seconds; the same replies, refusals and counters. The session rules are in the text of
 * sea_fmu/hil/protocol.py; docs/hil_porting.md is the porting guide.
 *
 * Portable C99. No allocation (a SeaRig is one struct, put where you like: static
 * storage is fine; about 2.8 kB plus the key's 0.2 kB), no OS calls of its own, no
 * global state (several rigs may run side by side). Everything outside the protocol is
 * a hook of SeaRigHooks: the link (send, receive), the time (clock, sleep_until), the
 * random session ids, the messages, and the plant (reset, step, read, stop). Library
 * functions used: memcpy, memset, snprintf, strtod (the last two for the messages).
 *
 * Use:
 *     static SeaRig rig;
 *     if (!sea_rig_init(&rig, &hooks, &my_state, &config, key, key_size, msg, sizeof msg))
 *         ...  // msg says which setting is wrong
 *     sea_rig_begin(&rig);
 *     for (;;) {                     // sessions one after another, each from rest
 *         sea_rig_begin(&rig);
 *         while (sea_rig_poll(&rig) == SEA_RIG_SERVING) {}   // ends with a safe stop
 *         if (!rig.opened) break;    // config.wait passed without a HELLO
 *     }
 * or, interrupt driven: sea_rig_handle() for each datagram and sea_rig_watchdog() from a
 * periodic timer (in the same context, or with the datagram handler masked).
 */
#ifndef SEA_RIG_H
#define SEA_RIG_H

#include <stddef.h>
#include <stdint.h>

#include "hil_protocol.h"

/* Bytes of a peer's identity (e.g. IPv4 address and UDP port: 6) and of its text. */
#define SEA_RIG_PEER_MAX 32
#define SEA_RIG_PEER_TEXT 64
/* Receive buffer [bytes]: a longer datagram is cut to this (and then malformed). */
#define SEA_RIG_BUFFER 2048
/* Messages passed to the log hook per rig (protocol.MAX_LOG), then one "not kept". */
#define SEA_RIG_MAX_LOG 100
#define SEA_RIG_REASON 256

/* Who sent a datagram: the session is bound to id[0..size) (compared byte for byte);
 * text names it in messages (optional: "" is fine). */
typedef struct {
    uint8_t id[SEA_RIG_PEER_MAX];
    size_t size;
    char text[SEA_RIG_PEER_TEXT];
} SeaRigPeer;

/* What the plant did with a step. */
typedef enum {
    SEA_RIG_STEP_OK = 0,      /* stepped: the outputs are those at t + h */
    SEA_RIG_STEP_REFUSED = 1, /* refused before any change (reply: bad input, not stepped) */
    SEA_RIG_STEP_FAILED = 2   /* state unknown: the rig stops safely */
} SeaRigStep;

typedef struct {
    /* ---- the link (required) */
    /* Send data[0..n) to peer; 0 if sent, else non-zero (noted, the rig goes on). */
    int (*send)(void *user, const SeaRigPeer *to, const uint8_t *data, size_t n);
    /* Wait at most `wait` seconds for one datagram; store at most `size` bytes in buf
     * (cutting a longer one) and its sender in *from. Returns the bytes stored, or -1
     * if none came (a timeout, an interrupted wait, an error of an earlier send). */
    long (*receive)(void *user, uint8_t *buf, size_t size, SeaRigPeer *from, double wait);
    /* ---- time (clock required) */
    /* A monotonic clock [s] (any origin; never goes back). */
    double (*clock)(void *user);
    /* Return at clock() >= deadline [s], or earlier when the rig is being stopped.
     * NULL: never wait (no real-time pacing, no test-mode reply delay). */
    void (*sleep_until)(void *user, double deadline);
    /* ---- session ids (required): fill out[0..n) with unpredictable bytes (a hardware
     * RNG, or a CSPRNG seeded from one). */
    void (*random)(void *user, uint8_t *out, size_t n);
    /* ---- messages (optional): one line about a dropped or refused datagram. */
    void (*log)(void *user, const char *message);
    /* ---- the plant (all required) */
    /* Put the plant at rest at its initial angles (a session starts; config.reset_on_hello). */
    void (*reset)(void *user);
    /* Execute the step request r: the command r->omega_d (and r->phi_L_in, r->tau_h) over
     * [r->t, r->t + r->h]. Return OK when the outputs are those at t + h; REFUSED (msg
     * written) if the plant refused the request without any change; FAILED (msg written)
     * if its state is unknown. A real rig applies the command and returns when its
     * sensors have been sampled at t + h. */
    SeaRigStep (*step)(void *user, const SeaHilRequest *r, char *msg, size_t size);
    /* The plant's current outputs (after the last step or reset). */
    void (*read)(void *user, SeaHilValues *out);
    /* Safe stop: command omega_d = 0 to the servo and hold it. Called once per stop. */
    void (*stop)(void *user);
} SeaRigHooks;

typedef struct {
    double timeout;        /* watchdog [s] > 0 (protocol rule 6) */
    double wait;           /* give up after this long without a first HELLO [s]; 0: never */
    int realtime;          /* send each step reply at its wall-clock instant t + h (needs
                            * sleep_until); 0: as soon as computed */
    int reset_on_hello;    /* reset the plant when a session starts */
    uint64_t max_steps;    /* stop safely after this many plant steps; 0: no limit */
    /* test modes (rig.py's drop_every, reply_delay_every, reply_delay); 0: off */
    uint64_t drop_every;
    uint64_t reply_delay_every;
    double reply_delay;    /* [s], needs sleep_until */
} SeaRigConfig;

/* The counters of rig.py's RigReport, same names and meanings. */
typedef struct {
    uint64_t steps, requests, dropped, delayed, replays, time_gaps, overruns;
    uint64_t bad, bad_tag, foreign, refused_hellos, wrong_session, out_of_window;
    uint64_t bad_input, errors;
    int stopped;                  /* the rig stopped safely (omega_d = 0 held) */
    char reason[SEA_RIG_REASON];  /* why the session ended */
    uint64_t logged;              /* messages passed to the log hook */
} SeaRigReport;

typedef enum { SEA_RIG_SERVING = 0, SEA_RIG_ENDED = 1 } SeaRigState;

typedef struct {
    SeaRigHooks hooks;
    void *user;
    SeaRigConfig config;
    SeaHilKey key;
    SeaRigReport report;
    double command;     /* command held by the servo [rad/s] */
    double plant_time;  /* the plant's time [s]: 0 after reset, t + h after a step */
    /* the session */
    int open, ended;
    int opened;        /* a session was opened since sea_rig_begin */
    SeaRigPeer peer;
    uint64_t session, nonce;
    uint32_t seq;                          /* last accepted seq */
    int has_last;                          /* a stored step reply */
    uint32_t last_seq;
    size_t last_size, hello_size;
    uint8_t last_reply[SEA_HIL_MAX_DATAGRAM], hello_reply[SEA_HIL_MAX_DATAGRAM];
    int has_t_rig, has_wall0, armed;
    double t_rig;      /* rig time after the last step [s] */
    double wall0;      /* real time: clock of t = 0 [s] */
    double deadline;   /* watchdog: clock of the safe stop [s] (armed) */
    double last_rx;    /* clock of the last accepted request [s] */
    double started;    /* clock at sea_rig_begin [s] */
    uint64_t replies;  /* step replies computed (test modes count them) */
    uint8_t buffer[SEA_RIG_BUFFER];
} SeaRig;

/* Check config and the key (key_size 0: no key; else SEA_HIL_KEY_MIN..SEA_HIL_KEY_MAX
 * bytes) and the required hooks; set the rig up. Returns 0 with msg naming the culprit. */
int sea_rig_init(SeaRig *rig, const SeaRigHooks *hooks, void *user, const SeaRigConfig *config,
                 const void *key, size_t key_size, char *msg, size_t size);
/* Start serving the next session (protocol rule 8): a fresh report, command 0, no session
 * open; the wait for its HELLO (config.wait) starts now. Call it again after
 * SEA_RIG_ENDED to serve another session, from rest. */
void sea_rig_begin(SeaRig *rig);
/* Receive one datagram (waiting at most min(0.05 s, timeout / 4)), handle it and check the
 * watchdog. Returns SEA_RIG_ENDED when the session has ended (STOP, watchdog, no first
 * HELLO within config.wait, sea_rig_halt): the command is then 0. */
SeaRigState sea_rig_poll(SeaRig *rig);
/* Handle one datagram received from `from` (inside sea_rig_poll, or called directly). */
void sea_rig_handle(SeaRig *rig, const uint8_t *data, size_t n, const SeaRigPeer *from);
/* Check the watchdog (and the first-HELLO wait) now; returns SEA_RIG_ENDED if the
 * session has ended. */
SeaRigState sea_rig_watchdog(SeaRig *rig);
/* The operator stops the rig: safe stop with `reason`, the session ends. */
void sea_rig_halt(SeaRig *rig, const char *reason);

/* Python's repr of a double ("0.1", "1.0", "1e-05", "inf", "nan") into out. */
void sea_rig_repr(double x, char *out, size_t size);

#endif /* SEA_RIG_H */
