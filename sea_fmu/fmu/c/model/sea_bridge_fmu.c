/*
 * sea_bridge_fmu.c - SeaPlantBridge glue: the client of sea_fmu/hil/bridge.py
 * (BridgeClient) and the FMU of fmu_src/seafmu_bridge.py, in C, over fmu_core.h.
 *
 * Leaving initialisation mode reads the key file (if any), checks port, timeout and
 * max_missed (bridge.check_settings' rules), opens the socket and sends a HELLO: the
 * outputs at the start time are the rig's. Each doStep(t, h) sends the inputs held
 * over [t, t + h] and waits for the rig's measurement at t + h, in slices of at most
 * 0.1 s (a signal the host records ends the wait: STOP sent, the step fails). A reply
 * missed is tolerated below max_missed in a row (outputs held, a warning logged); at
 * max_missed, or a reply with the stopped, time gap, bad input or not-stepped bit, or
 * the wrong time, the bridge sends a STOP and the step fails. Terminate, reset and
 * freeInstance send a STOP if the session is still open. Messages are the pythonfmu
 * bridge's, word for word.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"

#define V(name) (s->value[VR_##name])
#define STATUS_FAILS_STEP (SEA_HIL_STATUS_STOPPED | SEA_HIL_STATUS_TIME_GAP \
                           | SEA_HIL_STATUS_BAD_INPUT | SEA_HIL_STATUS_NOT_STEPPED)
/* protocol.REPLY_TIME_HFRAC, REPLY_TIME_RTOL */
#define REPLY_TIME_HFRAC 1e-6
#define REPLY_TIME_RTOL 1e-9
#define MSG 1024

typedef enum { GOT_REPLY, MISSED, INTERRUPTED } Wait;

/* Python's repr of a float: the shortest text that reads back, with ".0" if integral. */
static const char *repr(char buf[40], double x)
{
    sea_format_double(buf, 40, x);
    if (strpbrk(buf, ".eni") == NULL) {
        strcat(buf, ".0");
    }
    return buf;
}

static void counts(const SeaBridgeStats *st, char *out, size_t size)
{
    snprintf(out, size, "%d missed (%d lost, %d late) of %d steps, %d duplicate, %d rejected "
             "(%d bad tag)", st->missed, st->missed - st->late, st->late, st->sent,
             st->duplicates, st->rejected, st->bad_tag);
}

/* ------------------------------------------------------------------ the missed seqs */

static int missed_index(const SeaBridge *b, uint32_t seq)
{
    int i;
    for (i = 0; i < b->n_missed; i++) {
        if (b->missed[i] == seq) {
            return i;
        }
    }
    return -1;
}

static void missed_remove(SeaBridge *b, int i)
{
    memmove(&b->missed[i], &b->missed[i + 1], (size_t)(b->n_missed - i - 1) * sizeof b->missed[0]);
    b->n_missed--;
}

static void missed_append(SeaBridge *b, uint32_t seq)
{
    if (b->n_missed == SEA_BRIDGE_MISSED_KEPT) {
        missed_remove(b, 0);  /* deque(maxlen=MISSED_KEPT) */
    }
    b->missed[b->n_missed++] = seq;
}

/* ------------------------------------------------------------------ the link */

static void send_request(SeaBridge *b, const SeaHilRequest *r)
{
    uint8_t out[SEA_HIL_MAX_DATAGRAM];
    size_t n = sea_hil_encode_request(r, &b->key, out);
    sea_link_send(&b->link, out, n);
}

/* A STOP datagram: omega_d = 0, end of the session (no reply awaited). */
static void send_stop(SeaBridge *b, double t)
{
    SeaHilRequest r;
    if (!b->has_session) {
        return;
    }
    memset(&r, 0, sizeof r);
    b->seq += 1u;
    r.seq = b->seq;
    r.flags = SEA_HIL_FLAG_STOP;
    r.session = b->session;
    r.t = t;
    send_request(b, &r);
    b->stopped = 1;
}

/* A decoded reply while waiting for seq (nonce != 0: the HELLO's): 1 if it is the one. */
static int sort_reply(SeaBridge *b, const SeaHilReply *rep, uint32_t seq, uint64_t nonce)
{
    SeaBridgeStats *st = &b->stats;
    uint32_t back = seq - rep->seq;  /* mod 2^32 */
    int i;
    if (nonce != 0) {
        if (rep->seq == 0 && rep->nonce == nonce && rep->session != 0) {
            return 1;
        }
        st->rejected++;
    } else if (rep->session != b->session) {
        st->rejected++;
    } else if (rep->seq == seq) {
        return 1;
    } else if (back > 0 && back <= seq) {  /* an older one of this session */
        i = missed_index(b, rep->seq);
        if (i >= 0) {
            missed_remove(b, i);
            st->late++;
        } else {
            st->duplicates++;
        }
    } else {
        st->rejected++;
    }
    return 0;
}

/* Read the waiting datagram: 1 if it is the reply awaited (in *rep). */
static int take_datagram(SeaBridge *b, uint32_t seq, uint64_t nonce, SeaHilReply *rep,
                         double left)
{
    uint8_t buf[2048];
    long n = sea_link_recv(&b->link, buf, sizeof buf);
    SeaHilResult r;
    if (n < 0) {  /* ICMP port unreachable on loopback: no rig yet */
        sea_link_sleep(left < 0.005 ? left : 0.005);
        return 0;
    }
    r = sea_hil_decode_reply(buf, (size_t)n, &b->key, rep, NULL, 0);
    if (r != SEA_HIL_OK) {
        b->stats.rejected++;
        b->stats.bad_tag += r == SEA_HIL_BAD_TAG;
        return 0;
    }
    return sort_reply(b, rep, seq, nonce);
}

/* The reply of seq (or of the HELLO with nonce) within the timeout, in slices. */
static Wait receive(SeaBridge *b, uint32_t seq, uint64_t nonce, SeaHilReply *rep, int *signum)
{
    double deadline = sea_link_now() + b->timeout;
    for (;;) {
        double left = deadline - sea_link_now();
        SeaLinkEvent ev = sea_link_wait(&b->link, left < SEA_LINK_SLICE ? left : SEA_LINK_SLICE,
                                        signum);
        if (ev == SEA_LINK_SIGNAL) {
            return INTERRUPTED;
        }
        if (left <= 0.0) {
            return MISSED;
        }
        if (ev == SEA_LINK_FAILED) {
            (void)take_datagram(b, seq, nonce, rep, left);  /* clears the error, sleeps */
        } else if (ev == SEA_LINK_DATA && take_datagram(b, seq, nonce, rep, left)) {
            return GOT_REPLY;
        }
    }
}

/* ------------------------------------------------------------------ publishing */

static void publish_stats(InstanceState *s)
{
    const SeaBridgeStats *st = &s->model.stats;
    V(replies_missed) = st->missed;
    V(replies_late) = st->late;
    V(replies_rejected) = st->rejected;
    V(link_requests) = st->sent;
    V(replies_lost) = st->missed - st->late;
    V(replies_duplicate) = st->duplicates;
    V(rtt_last) = st->rtt_last;
}

static void publish(InstanceState *s, const SeaHilReply *rep)
{
    V(tau_L_meas) = rep->v.tau_L_meas;
    V(phi_A) = rep->v.phi_A;
    V(phi_L) = rep->v.phi_L;
    V(omega_L) = rep->v.omega_L;
    V(tau_L) = rep->v.tau_L;
    V(omega_A) = rep->v.omega_A;
    V(omega_cmd) = rep->v.omega_cmd;
    V(rig_status) = (double)rep->status;
    publish_stats(s);
}

/* "the rig at host:port reports it stopped safely ..." after sending a STOP. */
static void stopped_text(SeaBridge *b, const SeaHilReply *rep, double t, char *msg, size_t size)
{
    char bits[96], c[256], tt[40];
    send_stop(b, t);
    sea_hil_status_text(rep->status, bits, sizeof bits);
    counts(&b->stats, c, sizeof c);
    snprintf(msg, size, "the rig at %s:%d reports it stopped safely (status %u: %s) at t = %s s; "
             "sent omega_d = 0 (%s)", b->host, b->port, (unsigned)rep->status, bits,
             repr(tt, t), c);
}

/* ------------------------------------------------------------------ the session */

/* max(1, min(max_missed, int(MAX_HELLO_WAIT / timeout + 1e-9))), in doubles: a tiny
 * timeout's quotient does not fit an int. */
static int hello_tries(const SeaBridge *b)
{
    double fit = floor(SEA_BRIDGE_MAX_HELLO_WAIT / b->timeout + 1e-9);
    int n = (double)b->max_missed < fit ? b->max_missed : (int)fit;
    return n > 1 ? n : 1;
}

static uint64_t fresh_nonce(void)
{
    uint8_t r[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    uint64_t x = 0;
    int i;
    if (!sea_link_random(r, sizeof r)) {  /* no OS randomness: the clock's nanoseconds */
        memset(r, 0, sizeof r);
        x = (uint64_t)(sea_link_now() * 1e9);
    }
    for (i = 0; i < 8; i++) {
        x = (x << 8) | r[i];
    }
    return x != 0 ? x : 1u;
}

/* The HELLO handshake; 0 with the reason in msg. The reply in *rep. */
static int hello(SeaBridge *b, SeaHilReply *rep, char *msg, size_t size)
{
    SeaHilRequest req;
    int k, tries = hello_tries(b), signum = 0;
    b->seq = 0;
    b->n_missed = 0;
    b->has_session = 0;
    memset(&req, 0, sizeof req);
    req.flags = SEA_HIL_FLAG_HELLO;
    req.session = fresh_nonce();
    for (k = 0; k < tries; k++) {
        Wait w;
        send_request(b, &req);
        w = receive(b, 0, req.session, rep, &signum);
        if (w == INTERRUPTED) {
            snprintf(msg, size, "the wait for the rig's reply was interrupted (signal %d "
                     "pending in the host)", signum);
            return 0;
        }
        if (w == GOT_REPLY) {
            b->session = rep->session;
            b->has_session = 1;
            b->last_status = rep->status;
            if (rep->status & SEA_HIL_STATUS_STOPPED) {
                stopped_text(b, rep, 0.0, msg, size);
                return 0;
            }
            return 1;
        }
    }
    snprintf(msg, size, "no answer from the rig at %s:%d to %d HELLO request%s (timeout %g s "
             "each); is the rig running, free (not serving another controller), speaking "
             "protocol version 2 and using the same key?", b->host, b->port, tries,
             tries > 1 ? "s" : "", b->timeout);
    return 0;
}

/* ------------------------------------------------------------------ the settings */

/* load_key, check_settings and the BridgeClient's checks, in their order. */
static int settings_ok(InstanceState *s, char *msg, size_t size)
{
    SeaBridge *b = &s->model;
    uint8_t key[SEA_HIL_KEY_MAX];
    long n = 0;
    char tt[40];
    if (b->key_file[0] != '\0'
        && (n = sea_link_read_key(b->key_file, key, sizeof key, msg, size)) < 0) {
        return 0;
    }
    sea_hil_key(&b->key, key, (size_t)n);
    memset(key, 0, sizeof key);
    b->port = (int)V(port);
    b->timeout = V(timeout);
    b->max_missed = (int)V(max_missed);
    if (b->port < 1 || b->port > 65535) {
        snprintf(msg, size, "port must be an integer in 1..65535, got %d", b->port);
    } else if (!(isfinite(b->timeout) && b->timeout > 0.0
                 && b->timeout <= SEA_BRIDGE_MAX_TIMEOUT)) {
        snprintf(msg, size, "timeout: must be finite, > 0 and at most MAX_TIMEOUT = %g s (the "
                 "longest a step may wait for its reply), got %s", SEA_BRIDGE_MAX_TIMEOUT,
                 repr(tt, b->timeout));
    } else if (b->max_missed < 1 || b->max_missed > SEA_BRIDGE_MAX_MISSED) {
        snprintf(msg, size, "max_missed: must be an integer in 1..%d (MAX_MISSED: steps in a "
                 "row with held outputs), got %d", SEA_BRIDGE_MAX_MISSED, b->max_missed);
    } else if (!b->key.set && !sea_link_is_loopback(b->host)) {
        snprintf(msg, size, "the rig host '%s' is not a loopback address: a rig elsewhere "
                 "needs a pre-shared key (key_file), so that every datagram is "
                 "authenticated", b->host);
    } else {
        return sea_link_open(&b->link, b->host, b->port, msg, size);
    }
    return 0;
}

/* ------------------------------------------------------------------ hooks */

int model_open(ModelInstance *comp)
{
    SeaBridge *b = &comp->s.model;
    memset(b, 0, sizeof *b);
    strcpy(b->host, MODEL_VARIABLES[VR_host].string_start);
    strcpy(b->key_file, MODEL_VARIABLES[VR_key_file].string_start);
    sea_link_init(&b->link);
    return 1;
}

void model_close(ModelInstance *comp)
{
    SeaBridge *b = &comp->s.model;
    if (b->has_session && !b->stopped) {
        send_stop(b, instance_time(comp));
    }
    b->has_session = 0;
    sea_link_close(&b->link);
    memset(&b->key, 0, sizeof b->key);
}

const char *model_get_string(const ModelInstance *comp, unsigned int vr)
{
    if (vr == VR_host) {
        return comp->s.model.host;
    }
    if (vr == VR_key_file) {
        return comp->s.model.key_file;
    }
    return MODEL_VARIABLES[vr].string_start;
}

FmuStatus model_set_string(ModelInstance *comp, const char *fn, unsigned int vr,
                           const char *value)
{
    SeaBridge *b = &comp->s.model;
    char *field = vr == VR_host ? b->host : b->key_file;
    size_t cap = vr == VR_host ? sizeof b->host : sizeof b->key_file;
    if (value == NULL) {
        return fmu_refuse(comp, fn, "%s: the value is NULL", MODEL_VARIABLES[vr].name);
    }
    if (strlen(value) >= cap) {
        return fmu_refuse(comp, fn, "%s: a value of %lu bytes is too long (at most %lu)",
                          MODEL_VARIABLES[vr].name, (unsigned long)strlen(value),
                          (unsigned long)(cap - 1));
    }
    strcpy(field, value);
    return FMU_OK;
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    SeaBridge *b = &s->model;
    SeaHilReply rep;
    char msg[MSG];
    memset(&b->stats, 0, sizeof b->stats);
    if (!settings_ok(s, msg, sizeof msg)) {
        model_close(comp);
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    if (!hello(b, &rep, msg, sizeof msg)) {
        V(rig_status) = (double)b->last_status;
        publish_stats(s);
        model_close(comp);
        fmu_log(comp, FMU_ERROR, "cannot start the HIL session: %s", msg);
        return FMU_ERROR;
    }
    publish(s, &rep);
    return FMU_OK;
}

double model_sample_time(const InstanceState *s)
{
    (void)s;
    return 0.0;
}

/* A missed step: tolerated below max_missed in a row; 0 with msg when it is not. */
static int missed_step(SeaBridge *b, double t, char *msg, size_t size)
{
    SeaBridgeStats *st = &b->stats;
    char c[256], tt[40];
    st->rtt_last = 0.0;
    missed_append(b, b->seq);
    st->missed++;
    st->in_a_row++;
    st->max_in_a_row = st->in_a_row > st->max_in_a_row ? st->in_a_row : st->max_in_a_row;
    if (st->in_a_row < b->max_missed) {
        return 1;
    }
    send_stop(b, t);
    counts(st, c, sizeof c);
    snprintf(msg, size, "no reply from the rig at %s:%d for %d steps in a row (max_missed = %d, "
             "timeout %g s) at t = %s s; sent omega_d = 0 (%s)", b->host, b->port, st->in_a_row,
             b->max_missed, b->timeout, repr(tt, t), c);
    return 0;
}

/* The reply of the step at t: 0 with msg (after a STOP) if it fails the step. */
static int reply_ok(SeaBridge *b, const SeaHilReply *rep, double t, double h, char *msg,
                    size_t size)
{
    char bits[96], c[256], a[40], d[40], e[40];
    double end = t + h;
    if (rep->status & SEA_HIL_STATUS_STOPPED) {
        stopped_text(b, rep, t, msg, size);
        return 0;
    }
    if (!(rep->status & STATUS_FAILS_STEP)
        && fabs(rep->t - end) <= REPLY_TIME_HFRAC * h + REPLY_TIME_RTOL * fabs(end)) {
        return 1;
    }
    send_stop(b, t);
    counts(&b->stats, c, sizeof c);
    if (rep->status & STATUS_FAILS_STEP) {
        sea_hil_status_text(rep->status, bits, sizeof bits);
        snprintf(msg, size, "the rig at %s:%d answered the step at t = %s s (h = %s s) with "
                 "status %u (%s); sent omega_d = 0 (%s)", b->host, b->port, repr(a, t),
                 repr(d, h), (unsigned)rep->status, bits, c);
    } else {
        snprintf(msg, size, "the rig at %s:%d answered the step at t = %s s with a measurement "
                 "at t = %s s instead of t + h = %s s; the clocks disagree; sent omega_d = 0 "
                 "(%s)", b->host, b->port, repr(a, t), repr(d, rep->t), repr(e, end), c);
    }
    return 0;
}

/* One exchange: GOT_REPLY (in *rep), MISSED (tolerated) or a failure text in msg. */
static int exchange(InstanceState *s, double t, double h, SeaHilReply *rep, char *msg,
                    size_t size)
{
    SeaBridge *b = &s->model;
    SeaHilRequest req;
    double sent_at;
    int signum = 0;
    char tt[40];
    Wait w;
    memset(&req, 0, sizeof req);
    b->seq += 1u;
    req.seq = b->seq;
    req.session = b->session;
    req.t = t;
    req.h = h;
    req.omega_d = V(omega_d);
    req.phi_L_in = V(phi_L_in);
    req.tau_h = V(tau_h);
    sent_at = sea_link_now();
    send_request(b, &req);
    b->stats.sent++;
    w = receive(b, b->seq, 0, rep, &signum);
    if (w == INTERRUPTED) {
        send_stop(b, t);
        snprintf(msg, size, "the wait for the rig's reply was interrupted (signal %d pending in "
                 "the host) at t = %s s; sent omega_d = 0", signum, repr(tt, t));
        return -1;
    }
    if (w == MISSED) {
        return missed_step(b, t, msg, size) ? MISSED : -1;
    }
    b->stats.rtt_last = sea_link_now() - sent_at;
    b->stats.received++;
    b->stats.in_a_row = 0;
    b->last_status = rep->status;
    return reply_ok(b, rep, t, h, msg, size) ? GOT_REPLY : -1;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    InstanceState *s = &comp->s;
    SeaBridge *b = &s->model;
    SeaHilReply rep;
    char msg[MSG], a[40], d[40];
    int r;
    if (!(h > 0.0 && h <= SEA_HIL_H_MAX)) {
        fmu_log(comp, FMU_ERROR, "doStep at t = %s s rejected: h = %s s at t = %s s is outside "
                "(0, %g] s, the largest step a rig executes (H_MAX); nothing was sent",
                repr(a, t), repr(d, h), repr(a, t), SEA_HIL_H_MAX);
        return FMU_ERROR;
    }
    r = exchange(s, t, h, &rep, msg, sizeof msg);
    if (r == GOT_REPLY) {
        publish(s, &rep);
        return FMU_OK;
    }
    publish_stats(s);
    if (r == MISSED) {
        fmu_log(comp, FMU_WARNING, "no reply from the rig for the step at t = %s s (%d in a "
                "row, max_missed = %d); outputs held", repr(a, t), b->stats.in_a_row,
                b->max_missed);
        return FMU_OK;
    }
    V(rig_status) = (double)b->last_status;
    fmu_log(comp, FMU_ERROR, "doStep at t = %s s: %s", repr(a, t), msg);
    return FMU_ERROR;
}

void model_refresh(ModelInstance *comp)
{
    (void)comp;  /* no direct feedthrough */
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    (void)s;
    snprintf(msg, size, "%s", MODEL_NO_FMU_STATE);
    return 0;
}
