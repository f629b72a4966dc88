/*
 * sea_rig.c - the rig side of HIL protocol version 2 (see sea_rig.h).
 *
 * The function names follow VirtualRig's methods in sea_fmu/hil/rig.py (dispatch,
 * open_session, step, refuse, watch) so the two can be read side by side.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sea_digits.h"
#include "sea_rig.h"

/* Longest wait of one sea_rig_poll [s] (rig.py: the socket timeout of serve()). */
#define POLL_PERIOD 0.05

void sea_rig_repr(double x, char *out, size_t size)
{
    int digits, exponent;
    const char *e;
    if (size == 0) {
        return;
    }
    if (x != x || x == HUGE_VAL || x == -HUGE_VAL) {
        snprintf(out, size, x != x ? "nan" : x > 0 ? "inf" : "-inf");
        return;
    }
    digits = sea_shortest_digits(x);
    snprintf(out, size, "%.*e", digits - 1, x);
    e = strchr(out, 'e');
    exponent = e != NULL ? (int)strtol(e + 1, NULL, 10) : 0;
    if (exponent < -4 || exponent >= 16) {  /* Python's float_repr_style: 1e-05, 1.5e+16 */
        snprintf(out, size, "%.*e", digits - 1, x);
        return;
    }
    snprintf(out, size, "%.*f", digits - 1 - exponent > 0 ? digits - 1 - exponent : 0, x);
    if (strchr(out, '.') == NULL && strlen(out) + 2 < size) {
        strcat(out, ".0");
    }
}

static void note(SeaRig *rig, const char *fmt, ...)
{
    char line[512];
    va_list ap;
    if (rig->hooks.log == NULL || rig->report.logged > SEA_RIG_MAX_LOG) {
        return;
    }
    if (rig->report.logged == SEA_RIG_MAX_LOG) {
        snprintf(line, sizeof line, "... (further messages not kept)");
    } else {
        va_start(ap, fmt);
        vsnprintf(line, sizeof line, fmt, ap);
        va_end(ap);
    }
    rig->report.logged++;
    rig->hooks.log(rig->user, line);
}

static int check_hooks(const SeaRigHooks *h, char *msg, size_t size)
{
    const char *missing = NULL;
    if (h->send == NULL) {
        missing = "send";
    } else if (h->receive == NULL) {
        missing = "receive";
    } else if (h->clock == NULL) {
        missing = "clock";
    } else if (h->random == NULL) {
        missing = "random";
    } else if (h->reset == NULL || h->step == NULL || h->read == NULL || h->stop == NULL) {
        missing = "reset, step, read and stop (the plant)";
    }
    if (missing != NULL) {
        snprintf(msg, size, "hooks: %s must be given", missing);
        return 0;
    }
    return 1;
}

static int check_config(const SeaRigConfig *c, const SeaRigHooks *h, char *msg, size_t size)
{
    if (!(c->timeout > 0.0 && c->timeout < HUGE_VAL)) {
        snprintf(msg, size, "timeout must be finite and > 0, got %g", c->timeout);
        return 0;
    }
    if (!(c->wait >= 0.0 && c->wait < HUGE_VAL)) {
        snprintf(msg, size, "wait must be finite and >= 0 (0: wait forever), got %g", c->wait);
        return 0;
    }
    if (!(c->reply_delay >= 0.0 && c->reply_delay < HUGE_VAL)) {
        snprintf(msg, size, "reply_delay must be finite and >= 0, got %g", c->reply_delay);
        return 0;
    }
    if ((c->realtime || (c->reply_delay_every && c->reply_delay > 0.0))
        && h->sleep_until == NULL) {
        snprintf(msg, size, "realtime and reply_delay need the sleep_until hook");
        return 0;
    }
    return 1;
}

int sea_rig_init(SeaRig *rig, const SeaRigHooks *hooks, void *user, const SeaRigConfig *config,
                 const void *key, size_t key_size, char *msg, size_t size)
{
    if (!check_hooks(hooks, msg, size) || !check_config(config, hooks, msg, size)) {
        return 0;
    }
    memset(rig, 0, sizeof *rig);
    if (!sea_hil_key(&rig->key, key, key_size)) {
        snprintf(msg, size, "the key has %lu bytes; it needs %u to %u", (unsigned long)key_size,
                 SEA_HIL_KEY_MIN, SEA_HIL_KEY_MAX);
        return 0;
    }
    rig->hooks = *hooks;
    rig->user = user;
    rig->config = *config;
    return 1;
}

static void new_session_state(SeaRig *rig)
{
    rig->open = 0;
    rig->session = 0;
    rig->nonce = 0;
    rig->hello_size = 0;
    rig->seq = 0;
    rig->has_last = 0;
    rig->has_t_rig = 0;
    rig->has_wall0 = 0;
    rig->armed = 0;
}

void sea_rig_begin(SeaRig *rig)
{
    new_session_state(rig);
    memset(&rig->report, 0, sizeof rig->report);
    rig->replies = 0;
    rig->command = 0.0;
    rig->ended = 0;
    rig->opened = 0;
    rig->started = rig->hooks.clock(rig->user);
}

/* Copy the text src into dst[0..size), cut if longer (size > 0). */
static void copy_text(char *dst, size_t size, const char *src)
{
    size_t n = strlen(src);
    if (n >= size) {
        n = size - 1;
    }
    memcpy(dst, src, n);
    dst[n] = '\0';
}

static void safe_stop(SeaRig *rig, const char *reason)
{
    rig->command = 0.0;
    if (!rig->report.stopped) {
        rig->report.stopped = 1;
        copy_text(rig->report.reason, sizeof rig->report.reason, reason);
        rig->hooks.stop(rig->user);
    }
}

static void accepted(SeaRig *rig)
{
    double now = rig->hooks.clock(rig->user);
    rig->last_rx = now;
    rig->deadline = now + rig->config.timeout;
    rig->armed = 1;
    rig->report.requests++;
}

static void send_to(SeaRig *rig, const uint8_t *data, size_t n, const SeaRigPeer *peer)
{
    if (rig->hooks.send(rig->user, peer, data, n) != 0) {
        note(rig, "send to %s failed", peer->text);
    }
}

static size_t outputs_reply(SeaRig *rig, uint32_t seq, uint32_t status, uint64_t nonce,
                            uint8_t *out)
{
    SeaHilReply rep;
    rep.seq = seq;
    rep.session = rig->session;
    rep.nonce = nonce;
    rep.t = rig->plant_time;
    rep.status = status;
    rig->hooks.read(rig->user, &rep.v);
    return sea_hil_encode_reply(&rep, &rig->key, out);
}

static void reply_step(SeaRig *rig, uint32_t seq, uint32_t status, const SeaRigPeer *peer)
{
    rig->last_size = outputs_reply(rig, seq, status, 0, rig->last_reply);
    rig->last_seq = seq;
    rig->has_last = 1;
    send_to(rig, rig->last_reply, rig->last_size, peer);
}

static int same_peer(const SeaRigPeer *a, const SeaRigPeer *b)
{
    return a->size == b->size && memcmp(a->id, b->id, a->size) == 0;
}

static uint64_t random_session(SeaRig *rig)
{
    uint8_t b[8];
    uint64_t id = 0;
    int i;
    rig->hooks.random(rig->user, b, sizeof b);
    for (i = 0; i < 8; i++) {
        id = (id << 8) | b[i];
    }
    return id != 0 ? id : 1;
}

static void open_session(SeaRig *rig, const SeaHilRequest *req, const SeaRigPeer *peer)
{
    int restart = rig->open;
    uint32_t status = SEA_HIL_STATUS_OK;
    new_session_state(rig);
    rig->open = 1;
    rig->opened = 1;
    rig->peer = *peer;
    rig->nonce = req->session;
    rig->session = random_session(rig);
    accepted(rig);
    if (rig->report.stopped) {
        status = SEA_HIL_STATUS_STOPPED;
    } else if (rig->config.reset_on_hello) {
        rig->hooks.reset(rig->user);
        rig->plant_time = 0.0;
    }
    if (restart) {
        note(rig, "session restarted by a new HELLO from %s", peer->text);
    }
    rig->hello_size = outputs_reply(rig, 0, status, req->session, rig->hello_reply);
    send_to(rig, rig->hello_reply, rig->hello_size, peer);
}

static void refuse(SeaRig *rig, const SeaHilRequest *req, uint32_t status,
                   const SeaRigPeer *peer, const char *why)
{
    char t[32];
    sea_rig_repr(req->t, t, sizeof t);
    rig->report.bad_input++;
    note(rig, "seq %lu at t = %s s refused: %s", (unsigned long)req->seq, t, why);
    reply_step(rig, req->seq, status | SEA_HIL_STATUS_BAD_INPUT | SEA_HIL_STATUS_NOT_STEPPED,
               peer);
}

/* Real time: wait for the reply's instant wall0 + t + h (rig.py's pacing). */
static void pace(SeaRig *rig, const SeaHilRequest *req, uint32_t status)
{
    double now = rig->hooks.clock(rig->user), due, ahead;
    if (!rig->has_wall0 || (status & SEA_HIL_STATUS_TIME_GAP)) {
        rig->wall0 = now - req->t;
        rig->has_wall0 = 1;
    }
    due = rig->wall0 + req->t + req->h;
    ahead = due - now;
    if (ahead > 0.0) {  /* pacing (at most h <= H_MAX) is not "busy" for the watchdog */
        rig->deadline = due + rig->config.timeout;
        rig->hooks.sleep_until(rig->user, due);
    } else if (ahead < -1e-3) {
        rig->report.overruns++;
    }
}

/* The test modes, then the reply; then max_steps. */
static void deliver(SeaRig *rig, const SeaRigPeer *peer)
{
    uint64_t n = ++rig->replies;
    char text[64];
    if (rig->config.drop_every && n % rig->config.drop_every == 0) {
        rig->report.dropped++;
    } else if (rig->config.reply_delay_every && n % rig->config.reply_delay_every == 0) {
        rig->report.delayed++;
        if (rig->hooks.sleep_until != NULL) {  /* the next request waits in the buffer */
            double now = rig->hooks.clock(rig->user);
            rig->hooks.sleep_until(rig->user, now + rig->config.reply_delay);
        }
        send_to(rig, rig->last_reply, rig->last_size, peer);
    } else {
        send_to(rig, rig->last_reply, rig->last_size, peer);
    }
    if (rig->config.max_steps && rig->report.steps >= rig->config.max_steps) {
        snprintf(text, sizeof text, "max_steps = %lu reached",
                 (unsigned long)rig->config.max_steps);
        safe_stop(rig, text);
    }
}

/* After a plant step: the watchdog fired if the step took longer than the timeout. */
static uint32_t busy_check(SeaRig *rig, double busy)
{
    double now = rig->hooks.clock(rig->user);
    char reason[SEA_RIG_REASON];
    if (rig->armed && now > rig->deadline) {
        snprintf(reason, sizeof reason, "rig busy for %.3f s with one request (watchdog, timeout "
                 "%g s)", now - busy, rig->config.timeout);
        safe_stop(rig, reason);
        rig->ended = 1;
    }
    return rig->report.stopped ? SEA_HIL_STATUS_STOPPED : 0u;
}

static void step(SeaRig *rig, const SeaHilRequest *req, const SeaRigPeer *peer)
{
    char why[SEA_RIG_REASON], h[32], t[32];
    uint32_t status = SEA_HIL_STATUS_OK;
    double busy;
    SeaRigStep res;
    if (!(req->t - req->t == 0.0)) {  /* not finite */
        sea_rig_repr(req->t, t, sizeof t);
        snprintf(why, sizeof why, "t = %s s is not finite", t);
        refuse(rig, req, status, peer, why);
        return;
    }
    if (!(req->h > 0.0 && req->h <= SEA_HIL_H_MAX)) {
        sea_rig_repr(req->h, h, sizeof h);
        snprintf(why, sizeof why, "h = %s s is outside (0, %g] s (H_MAX)", h, SEA_HIL_H_MAX);
        refuse(rig, req, status, peer, why);
        return;
    }
    if (rig->has_t_rig && fabs(req->t - rig->t_rig) > 1e-9 * fmax(1.0, fabs(req->t))) {
        status |= SEA_HIL_STATUS_TIME_GAP;
        rig->report.time_gaps++;
    }
    busy = rig->hooks.clock(rig->user);
    why[0] = '\0';
    res = rig->hooks.step(rig->user, req, why, sizeof why);
    if (res == SEA_RIG_STEP_REFUSED) {
        refuse(rig, req, status, peer, why);
        return;
    }
    if (res != SEA_RIG_STEP_OK) {
        char reason[SEA_RIG_REASON + 64];
        sea_rig_repr(req->t, t, sizeof t);
        snprintf(reason, sizeof reason, "plant step at t = %s s failed: %s", t, why);
        rig->report.errors++;
        safe_stop(rig, reason);
        reply_step(rig, req->seq, SEA_HIL_STATUS_STOPPED | SEA_HIL_STATUS_BAD_INPUT
                   | SEA_HIL_STATUS_NOT_STEPPED, peer);
        return;
    }
    rig->plant_time = req->t + req->h;
    status |= busy_check(rig, busy);
    if (!rig->report.stopped) {
        SeaHilValues v;
        rig->hooks.read(rig->user, &v);
        rig->command = v.omega_cmd;
    }
    rig->report.steps++;
    rig->t_rig = req->t + req->h;
    rig->has_t_rig = 1;
    rig->last_size = outputs_reply(rig, req->seq, status, 0, rig->last_reply);
    rig->last_seq = req->seq;
    rig->has_last = 1;
    if (rig->config.realtime) {
        pace(rig, req, status);
    }
    deliver(rig, peer);
}

/* A well-formed datagram from another peer than the session's (rule 2). */
static void foreign(SeaRig *rig, const SeaHilRequest *req, const SeaRigPeer *peer)
{
    rig->report.foreign++;
    if (req->flags == SEA_HIL_FLAG_HELLO) {
        rig->report.refused_hellos++;
        note(rig, "HELLO from %s refused: a session with %s is open", peer->text, rig->peer.text);
    } else if (rig->open) {
        note(rig, "datagram from %s dropped: the session is with %s", peer->text, rig->peer.text);
    } else {
        note(rig, "datagram from %s dropped: no session is open (a session starts with HELLO)",
             peer->text);
    }
}

/* A datagram of the session's peer that is not a HELLO (rules 2, 3, 5). */
static void session_datagram(SeaRig *rig, const SeaHilRequest *req, const SeaRigPeer *peer)
{
    uint32_t d;
    char t[32], reason[96];
    if (req->session != rig->session) {
        rig->report.wrong_session++;
        note(rig, "seq %lu from %s dropped: wrong session id", (unsigned long)req->seq, peer->text);
        return;
    }
    d = (uint32_t)(req->seq - rig->seq);
    if (d == 0 && rig->has_last && rig->last_seq == req->seq) {
        rig->report.replays++;  /* answered, but does not re-arm the watchdog */
        send_to(rig, rig->last_reply, rig->last_size, peer);
        return;
    }
    if (!(d >= 1 && d <= SEA_HIL_SEQ_WINDOW)) {
        rig->report.out_of_window++;
        note(rig, "seq %lu from %s dropped: outside the window %lu..%lu (mod 2**32)",
             (unsigned long)req->seq, peer->text, (unsigned long)rig->seq + 1,
             (unsigned long)rig->seq + SEA_HIL_SEQ_WINDOW);
        return;
    }
    rig->seq = req->seq;
    accepted(rig);
    if (req->flags == SEA_HIL_FLAG_STOP) {
        sea_rig_repr(req->t, t, sizeof t);
        snprintf(reason, sizeof reason, "controller sent STOP at t = %s s", t);
        safe_stop(rig, reason);
        rig->ended = 1;
    } else if (rig->report.stopped) {
        reply_step(rig, req->seq, SEA_HIL_STATUS_STOPPED | SEA_HIL_STATUS_NOT_STEPPED, peer);
    } else {
        step(rig, req, peer);
    }
}

void sea_rig_handle(SeaRig *rig, const uint8_t *data, size_t n, const SeaRigPeer *from)
{
    SeaHilRequest req;
    char msg[256];
    SeaHilResult res;
    if (rig->ended) {
        return;
    }
    res = sea_hil_decode_request(data, n, &rig->key, &req, msg, sizeof msg);
    if (res != SEA_HIL_OK) {
        if (res == SEA_HIL_BAD_TAG) {
            rig->report.bad_tag++;
        } else {
            rig->report.bad++;
        }
        note(rig, "from %s: %s", from->text, msg);
        return;
    }
    if (!rig->open || !same_peer(from, &rig->peer)) {
        if (req.flags == SEA_HIL_FLAG_HELLO && !rig->open) {
            open_session(rig, &req, from);
        } else {
            foreign(rig, &req, from);
        }
        return;
    }
    if (req.flags != SEA_HIL_FLAG_HELLO) {
        session_datagram(rig, &req, from);
    } else if (req.session == rig->nonce && rig->hello_size > 0) {
        rig->report.replays++;  /* a retransmitted HELLO: same answer, no reset */
        send_to(rig, rig->hello_reply, rig->hello_size, from);
    } else {
        open_session(rig, &req, from);
    }
}

SeaRigState sea_rig_watchdog(SeaRig *rig)
{
    double now;
    char reason[SEA_RIG_REASON];
    if (rig->ended) {
        return SEA_RIG_ENDED;
    }
    now = rig->hooks.clock(rig->user);
    if (!rig->open && rig->config.wait > 0.0 && now - rig->started > rig->config.wait) {
        snprintf(rig->report.reason, sizeof rig->report.reason, "no controller within %g s",
                 rig->config.wait);
        rig->ended = 1;
    } else if (rig->armed && now > rig->deadline) {
        snprintf(reason, sizeof reason, "controller silent for %.3f s (timeout %g s)",
                 now - rig->last_rx, rig->config.timeout);
        safe_stop(rig, reason);
        rig->ended = 1;
    }
    if (rig->ended) {
        rig->command = 0.0;
    }
    return rig->ended ? SEA_RIG_ENDED : SEA_RIG_SERVING;
}

SeaRigState sea_rig_poll(SeaRig *rig)
{
    SeaRigPeer from;
    long n;
    double wait = rig->config.timeout / 4.0;
    if (rig->ended) {
        return SEA_RIG_ENDED;
    }
    if (wait > POLL_PERIOD) {
        wait = POLL_PERIOD;
    }
    memset(&from, 0, sizeof from);
    n = rig->hooks.receive(rig->user, rig->buffer, sizeof rig->buffer, &from, wait);
    if (n >= 0) {
        sea_rig_handle(rig, rig->buffer, (size_t)n > sizeof rig->buffer ? sizeof rig->buffer
                       : (size_t)n, &from);
    }
    if (rig->ended) {
        rig->command = 0.0;
        return SEA_RIG_ENDED;
    }
    return sea_rig_watchdog(rig);
}

void sea_rig_halt(SeaRig *rig, const char *reason)
{
    safe_stop(rig, reason);
    rig->ended = 1;
}
