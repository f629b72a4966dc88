/*
 * rig_posix.c - the reference virtual rig: sea_rig.c serving the native plant
 * (sea_fmu/fmu/c/model/sea_plant_model.c) on a UDP socket. POSIX (sockets, poll,
 * clock_gettime, clock_nanosleep, /dev/urandom).
 *
 * Started by `sea-fmu rig --native` (sea_fmu/hil/native_rig.py compiles it at first
 * use and passes the checked options); it is also the worked example of a port: every
 * hook of sea_rig.h implemented for a POSIX host, in the order of docs/hil_porting.md.
 *
 *   rig_posix [--host A] [--port P] [--key-file F] [--fast] [--timeout S] [--wait S]
 *             [--reply-delay S] [--reply-delay-every N] [--drop-every N]
 *             [--max-steps N] [--report FILE] [--param NAME=VALUE ...]
 *
 * Exit status: 0 after the session ended, 2 on a bad option (message on stderr).
 */
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "sea_plant_model.h"
#include "sea_rig.h"

#define MAX_MESSAGES (SEA_RIG_MAX_LOG + 1)

typedef struct {
    int sock;
    SeaPlant plant;
    SeaPlantParams params;
    double phi_A0, phi_L0;
    int n_messages;
    char messages[MAX_MESSAGES][512];
} PosixRig;

static PosixRig the_rig;  /* static storage: the plant's delay line is 16 kB */
static SeaRig rig;
static volatile sig_atomic_t interrupted = 0;

static void on_signal(int signum)
{
    interrupted = signum;
}

/* ------------------------------------------------------------------ hooks: the link */
static int posix_send(void *user, const SeaRigPeer *to, const uint8_t *data, size_t n)
{
    PosixRig *r = (PosixRig *)user;
    struct sockaddr_in addr;
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    memcpy(&addr.sin_addr, to->id, 4);
    memcpy(&addr.sin_port, to->id + 4, 2);
    return sendto(r->sock, data, n, 0, (struct sockaddr *)&addr, sizeof addr) == (ssize_t)n ? 0
                                                                                            : -1;
}

static long posix_receive(void *user, uint8_t *buf, size_t size, SeaRigPeer *from, double wait)
{
    PosixRig *r = (PosixRig *)user;
    struct pollfd pfd;
    struct sockaddr_in addr;
    socklen_t len = sizeof addr;
    char ip[INET_ADDRSTRLEN];
    ssize_t n;
    pfd.fd = r->sock;
    pfd.events = POLLIN;
    if (poll(&pfd, 1, (int)(wait * 1000.0 + 0.5)) <= 0) {
        return -1;  /* timeout, or a signal */
    }
    n = recvfrom(r->sock, buf, size, 0, (struct sockaddr *)&addr, &len);
    if (n < 0 || addr.sin_family != AF_INET) {
        return -1;  /* e.g. the ICMP error of an earlier send */
    }
    memcpy(from->id, &addr.sin_addr, 4);
    memcpy(from->id + 4, &addr.sin_port, 2);
    from->size = 6;
    inet_ntop(AF_INET, &addr.sin_addr, ip, sizeof ip);
    snprintf(from->text, sizeof from->text, "('%s', %u)", ip, (unsigned)ntohs(addr.sin_port));
    return (long)n;
}

/* ------------------------------------------------------------------ hooks: time */
static double posix_clock(void *user)
{
    struct timespec ts;
    (void)user;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void posix_sleep_until(void *user, double deadline)
{
    /* slices of at most 0.1 s, so that a signal stops the wait at once */
    while (!interrupted) {
        double now = posix_clock(user), until = deadline;
        struct timespec ts;
        if (now >= deadline) {
            return;
        }
        if (until > now + 0.1) {
            until = now + 0.1;
        }
        ts.tv_sec = (time_t)until;
        ts.tv_nsec = (long)((until - (double)ts.tv_sec) * 1e9);
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
    }
}

static void posix_random(void *user, uint8_t *out, size_t n)
{
    FILE *f = fopen("/dev/urandom", "rb");
    size_t got = f != NULL ? fread(out, 1, n, f) : 0;
    (void)user;
    if (f != NULL) {
        fclose(f);
    }
    if (got != n) {  /* no entropy: refuse to serve with guessable session ids */
        fprintf(stderr, "sea-fmu: cannot read /dev/urandom for a session id\n");
        exit(1);
    }
}

static void posix_log(void *user, const char *message)
{
    PosixRig *r = (PosixRig *)user;
    if (r->n_messages < MAX_MESSAGES) {
        snprintf(r->messages[r->n_messages++], sizeof r->messages[0], "%s", message);
    }
}

/* ------------------------------------------------------------------ hooks: the plant */
static void plant_reset(void *user)
{
    PosixRig *r = (PosixRig *)user;
    char msg[256];
    sea_plant_reset(&r->plant, &r->params, r->phi_A0, r->phi_L0, msg, sizeof msg);
}

static SeaRigStep plant_step(void *user, const SeaHilRequest *q, char *msg, size_t size)
{
    PosixRig *r = (PosixRig *)user;
    return sea_plant_step(&r->plant, q->t, q->h, q->omega_d, q->phi_L_in, q->tau_h, msg, size)
           ? SEA_RIG_STEP_OK : SEA_RIG_STEP_REFUSED;  /* refused: the plant as it was */
}

static void plant_read(void *user, SeaHilValues *v)
{
    const SeaPlant *p = &((PosixRig *)user)->plant;
    v->tau_L_meas = p->tau_L_meas;
    v->phi_A = p->phi_A;
    v->phi_L = p->phi_L;
    v->omega_L = p->omega_L_out;
    v->tau_L = p->tau_L;
    v->omega_A = p->omega_A;
    v->omega_cmd = p->omega_cmd;
}

static void plant_stop(void *user)
{
    (void)user;  /* a simulated servo: the rig's command is 0 from now on, nothing to drive */
}

/* ------------------------------------------------------------------ options */
#define PARAM(name) {#name, offsetof(SeaPlantParams, name)}
static const struct {
    const char *name;
    size_t offset;
} REALS[] = {PARAM(J_A), PARAM(b_f), PARAM(K_s), PARAM(K_pv), PARAM(K_iv), PARAM(omega_max),
             PARAM(r_winch), PARAM(J_L), PARAM(b_L), PARAM(spring_free_length),
             PARAM(spring_max_length), PARAM(spring_pretension), PARAM(stop_stiffness_ratio),
             PARAM(encoder_resolution), PARAM(noise_variance), PARAM(seed), PARAM(max_substep),
             PARAM(T_d)};

typedef struct {
    const char *host, *key_file, *report;
    int port;
    long sessions;  /* exit after this many sessions; 0: serve until stopped */
    SeaRigConfig config;
} Options;

static void usage_error(const char *what, const char *value)
{
    fprintf(stderr, "sea-fmu: rig: %s%s%s\n", what, value ? ": " : "", value ? value : "");
    exit(2);
}

static double number(const char *option, const char *text)
{
    char *end;
    double x = strtod(text, &end);
    if (end == text || *end != '\0') {
        usage_error(option, text);
    }
    return x;
}

static void set_param(PosixRig *r, const char *item)
{
    const char *eq = strchr(item, '=');
    size_t n = eq != NULL ? (size_t)(eq - item) : 0, i;
    double x;
    if (eq == NULL) {
        usage_error("--param expects NAME=VALUE", item);
    }
    x = number("--param", eq + 1);
    for (i = 0; i < sizeof REALS / sizeof REALS[0]; i++) {
        if (strlen(REALS[i].name) == n && strncmp(item, REALS[i].name, n) == 0) {
            *(double *)((char *)&r->params + REALS[i].offset) = x;
            return;
        }
    }
    if (n == 9 && strncmp(item, "load_mode", n) == 0) {
        r->params.load_mode = (int)x;
    } else if (n == 6 && strncmp(item, "phi_A0", n) == 0) {
        r->phi_A0 = x;
    } else if (n == 6 && strncmp(item, "phi_L0", n) == 0) {
        r->phi_L0 = x;
    } else {
        usage_error("--param: not a parameter of SeaPlant", item);
    }
}

static int option(Options *o, PosixRig *r, const char *name, const char *value)
{
    if (strcmp(name, "--host") == 0) {
        o->host = value;
    } else if (strcmp(name, "--port") == 0) {
        o->port = (int)number(name, value);
    } else if (strcmp(name, "--key-file") == 0) {
        o->key_file = value;
    } else if (strcmp(name, "--report") == 0) {
        o->report = value;
    } else if (strcmp(name, "--timeout") == 0) {
        o->config.timeout = number(name, value);
    } else if (strcmp(name, "--wait") == 0) {
        o->config.wait = number(name, value);
    } else if (strcmp(name, "--reply-delay") == 0) {
        o->config.reply_delay = number(name, value);
    } else if (strcmp(name, "--reply-delay-every") == 0) {
        o->config.reply_delay_every = (uint64_t)number(name, value);
    } else if (strcmp(name, "--drop-every") == 0) {
        o->config.drop_every = (uint64_t)number(name, value);
    } else if (strcmp(name, "--sessions") == 0) {
        o->sessions = (long)number(name, value);
    } else if (strcmp(name, "--max-steps") == 0) {
        o->config.max_steps = (uint64_t)number(name, value);
    } else if (strcmp(name, "--param") == 0) {
        set_param(r, value);
    } else {
        return 0;
    }
    return 1;
}

static void parse(int argc, char **argv, Options *o, PosixRig *r)
{
    int i;
    o->host = "127.0.0.1";
    o->port = 50007;
    o->config.timeout = 1.0;
    o->config.realtime = 1;
    o->config.reset_on_hello = 1;
    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--fast") == 0) {
            o->config.realtime = 0;
        } else if (i + 1 >= argc || !option(o, r, argv[i], argv[i + 1])) {
            usage_error("unknown option or missing value", argv[i]);
        } else {
            i++;
        }
    }
}

/* The key: the file's bytes without a trailing "\n" or "\r\n" (protocol.load_key). */
static size_t read_key(const char *path, uint8_t *key, size_t cap)
{
    FILE *f = fopen(path, "rb");
    size_t n;
    if (f == NULL) {
        usage_error("cannot open the key file", path);
    }
    n = fread(key, 1, cap, f);
    fclose(f);
    if (n > 0 && key[n - 1] == '\n') {
        n -= (n > 1 && key[n - 2] == '\r') ? 2 : 1;
    }
    return n;
}

static int open_socket(const Options *o, int keyed)
{
    struct sockaddr_in addr;
    socklen_t len = sizeof addr;
    int s;
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_port = htons((uint16_t)o->port);
    if (o->port < 0 || o->port > 65535 || inet_pton(AF_INET, o->host, &addr.sin_addr) != 1) {
        usage_error("--host must be an IPv4 address and --port in 0..65535", o->host);
    }
    if (!keyed && (ntohl(addr.sin_addr.s_addr) >> 24) != 127) {
        usage_error("not a loopback address: a rig binds other addresses only with a "
                    "pre-shared key (sea-fmu rig --key-file)", o->host);
    }
    s = socket(AF_INET, SOCK_DGRAM, 0);
    if (s < 0 || bind(s, (struct sockaddr *)&addr, sizeof addr) != 0) {
        fprintf(stderr, "sea-fmu: cannot bind udp://%s:%d: %s\n", o->host, o->port,
                strerror(errno));
        exit(2);
    }
    getsockname(s, (struct sockaddr *)&addr, &len);
    return s;
}

/* ------------------------------------------------------------------ the report */
static void json_string(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; s++) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') {
            fprintf(f, "\\%c", c);
        } else if (c < 0x20 || c >= 0x7f) {
            fprintf(f, "\\u%04x", c);
        } else {
            fputc(c, f);
        }
    }
    fputc('"', f);
}

static void write_report(const char *path, const PosixRig *r)
{
    const SeaRigReport *p = &rig.report;
    char tmp[4096];
    FILE *f;
    int i;
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    f = fopen(tmp, "w");
    if (f == NULL) {
        fprintf(stderr, "sea-fmu: cannot write the report %s: %s\n", tmp, strerror(errno));
        return;
    }
    fprintf(f, "{\"steps\": %lu, \"requests\": %lu, \"dropped\": %lu, \"delayed\": %lu, "
            "\"replays\": %lu, \"time_gaps\": %lu, \"overruns\": %lu, \"bad\": %lu, "
            "\"bad_tag\": %lu, \"foreign\": %lu, \"refused_hellos\": %lu, "
            "\"wrong_session\": %lu, \"out_of_window\": %lu, \"bad_input\": %lu, "
            "\"errors\": %lu, \"stopped\": %s, \"command\": %.17g, \"reason\": ",
            (unsigned long)p->steps, (unsigned long)p->requests, (unsigned long)p->dropped,
            (unsigned long)p->delayed, (unsigned long)p->replays, (unsigned long)p->time_gaps,
            (unsigned long)p->overruns, (unsigned long)p->bad, (unsigned long)p->bad_tag,
            (unsigned long)p->foreign, (unsigned long)p->refused_hellos,
            (unsigned long)p->wrong_session, (unsigned long)p->out_of_window,
            (unsigned long)p->bad_input, (unsigned long)p->errors,
            p->stopped ? "true" : "false", rig.command);
    json_string(f, p->reason);
    fprintf(f, ", \"log\": [");
    for (i = 0; i < r->n_messages; i++) {
        fprintf(f, i ? ", " : "");
        json_string(f, r->messages[i]);
    }
    fprintf(f, "]}\n");
    if (fclose(f) != 0 || rename(tmp, path) != 0) {
        fprintf(stderr, "sea-fmu: cannot write the report %s: %s\n", path, strerror(errno));
    }
}

static void dropped_line(const PosixRig *r)
{
    const SeaRigReport *p = &rig.report;
    uint64_t rejected = p->bad + p->bad_tag + p->foreign + p->wrong_session + p->out_of_window
                        + p->errors;
    if (rejected) {
        printf("dropped %lu datagrams: %lu from another peer (%lu HELLO), %lu with a wrong "
               "session id, %lu out of the sequence window, %lu unauthenticated, %lu malformed, "
               "%lu that raised; first: %s\n", (unsigned long)rejected,
               (unsigned long)p->foreign, (unsigned long)p->refused_hellos,
               (unsigned long)p->wrong_session, (unsigned long)p->out_of_window,
               (unsigned long)p->bad_tag, (unsigned long)p->bad, (unsigned long)p->errors,
               r->n_messages ? r->messages[0] : "-");
    }
}

/* The line of sea-fmu rig's _session_line when session `number` ends. */
static void session_line(const PosixRig *r, long number)
{
    const SeaRigReport *p = &rig.report;
    char ip[INET_ADDRSTRLEN];
    uint16_t port;
    inet_ntop(AF_INET, rig.peer.id, ip, sizeof ip);
    memcpy(&port, rig.peer.id + 4, 2);
    printf("session %ld (controller %s:%u) ended: %s; %lu steps, %lu requests, %lu replays, "
           "%lu time gaps, %lu late replies, %lu refused steps\n", number, ip,
           (unsigned)ntohs(port), p->reason[0] ? p->reason : "done", (unsigned long)p->steps,
           (unsigned long)p->requests, (unsigned long)p->replays, (unsigned long)p->time_gaps,
           (unsigned long)p->overruns, (unsigned long)p->bad_input);
    dropped_line(r);
    fflush(stdout);
}

/* ------------------------------------------------------------------ main */
/* The line of sea-fmu rig when it exits (after the last session line). */
static void final_line(const Options *o, const PosixRig *r, long done, uint64_t steps,
                       int open_now)
{
    char why[SEA_RIG_REASON + 32];
    if (interrupted && !rig.report.stopped) {
        char reason[64];
        snprintf(reason, sizeof reason, "interrupted (%s)",
                 interrupted == SIGTERM ? "SIGTERM" : "SIGINT");
        sea_rig_halt(&rig, reason);
    }
    if (!interrupted && o->sessions > 0 && done >= o->sessions) {
        snprintf(why, sizeof why, "--sessions %ld served", o->sessions);
    } else {
        snprintf(why, sizeof why, "%s", rig.report.reason[0] ? rig.report.reason : "done");
    }
    printf("rig stopped: %s; %ld session%s, %lu steps; command held at omega_d = %g rad/s\n",
           why, done, done != 1 ? "s" : "", (unsigned long)steps, rig.command);
    if (open_now || !rig.opened) {
        dropped_line(r);  /* the drops of the session (or wait) that did not end */
    }
}

/* Sessions one after another until --sessions, a signal, or --wait without one. */
static void serve(const Options *o, PosixRig *r)
{
    long done = 0;
    uint64_t steps = 0;
    int open_now = 0;
    for (;;) {
        r->n_messages = 0;
        sea_rig_begin(&rig);
        while (!interrupted && sea_rig_poll(&rig) == SEA_RIG_SERVING) {
        }
        if (interrupted || !rig.opened) {
            open_now = rig.opened;
            break;
        }
        steps += rig.report.steps;
        session_line(r, ++done);
        if (o->sessions > 0 && done >= o->sessions) {
            break;
        }
    }
    final_line(o, r, done, steps, open_now);
}

int main(int argc, char **argv)
{
    static const SeaRigHooks hooks = {posix_send, posix_receive, posix_clock, posix_sleep_until,
                                      posix_random, posix_log, plant_reset, plant_step,
                                      plant_read, plant_stop};
    static uint8_t key[SEA_HIL_KEY_MAX + 3];
    Options o;
    PosixRig *r = &the_rig;
    size_t key_size = 0;
    char msg[1024];
    memset(&o, 0, sizeof o);
    parse(argc, argv, &o, r);
    if (o.key_file != NULL) {
        key_size = read_key(o.key_file, key, sizeof key);
    }
    if (!sea_plant_check(&r->params, msg, sizeof msg)
        || !sea_plant_reset(&r->plant, &r->params, r->phi_A0, r->phi_L0, msg, sizeof msg)) {
        usage_error("bad parameter", msg);
    }
    if (!sea_rig_init(&rig, &hooks, r, &o.config, key, key_size, msg, sizeof msg)) {
        usage_error(msg, NULL);
    }
    r->sock = open_socket(&o, key_size > 0);
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    {
        struct sockaddr_in addr;
        socklen_t len = sizeof addr;
        getsockname(r->sock, (struct sockaddr *)&addr, &len);
        printf("virtual rig listening on udp://%s:%u (native C, %s, %s, safe stop after %g s "
               "without a request); Ctrl-C to stop\n", o.host, (unsigned)ntohs(addr.sin_port),
               o.config.realtime ? "real time" : "as fast as possible",
               key_size ? "HMAC key" : "no key", o.config.timeout);
        fflush(stdout);
    }
    serve(&o, r);
    close(r->sock);
    if (o.report != NULL) {
        write_report(o.report, r);
    }
    return 0;
}
