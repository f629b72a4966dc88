/*
 * pace.c - real-time pacing of the compiled loop (included by cloop.c).
 *
 * Step n (0-based) of a paced run is released at T0 + n h and has its deadline at
 * T0 + (n + 1) h, T0 being the wall time (CLOCK_MONOTONIC) at which the first paced
 * call of the loop begins (pace_origin; what the caller does after cloop_pacer_start
 * does not count against the first step).
 * After the step's work the loop waits for the deadline with
 * clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) - absolute deadlines, so the
 * error of one wait does not carry into the next - and the next step starts when
 * the wait ends. The step's *lateness* is how late after its deadline the next
 * step could start: the wake-up latency of the wait (>= 0, the kernel's), or, when
 * the deadline had already passed as the wait began, how far past it the work
 * ended: that step is an *overrun* (it missed its deadline).
 *
 * Everything is kept in fixed memory, allocated by cloop_pacer_new:
 *   - the lateness histogram: 1 us bins up to 10 ms, 100 us bins up to 1 s, one
 *     overflow bin (percentiles: the upper edge of the bin holding the rank, never
 *     above the exact maximum; 160 kB);
 *   - the overrun budget, a rate over a window: at most `budget` overruns in any
 *     `window` consecutive steps (the steps of the last `budget` overruns, in a ring).
 *
 * A call of the loop lasts about one slice (cfg.slice, 0.1 s): the first step whose
 * deadline falls past the end of the slice returns right after its work, with its wait
 * pending (cloop_pacer_pending), and the next call begins with that wait; so what
 * Python does between two calls (hand the rows over, progress, its signal handlers)
 * happens within that step's slack, and Python's handlers run about every 0.1 s. A
 * wait longer than the slice (a long step) returns at the end of the slice when at
 * least PACE_MARGIN_NS (2 ms) are left, and at once when clock_nanosleep is
 * interrupted by a signal (EINTR) or the signal socket (cfg.signal_fd, Python's
 * wakeup fd) is readable. The wait of a chunk's last step is left pending likewise.
 *
 * With cfg.rt_priority > 0, cloop_pacer_start asks for SCHED_FIFO at that priority
 * for the calling thread and locks the process's memory (mlockall), and says which
 * it got; cloop_pacer_stop restores the thread's previous policy and unlocks. The
 * calling thread's timer slack is set to 1 ns while paced (Linux; the default
 * 50 us would be added to every wake-up of a SCHED_OTHER thread).
 */
#include <errno.h>
#include <poll.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>
#ifdef __linux__
#include <sys/prctl.h>
#endif

#define PACE_FINE_NS 1000LL         /* 1 us bins ... */
#define PACE_FINE_BINS 10000        /* ... up to 10 ms */
#define PACE_COARSE_NS 100000LL     /* 100 us bins ... */
#define PACE_COARSE_BINS 9900       /* ... from 10 ms up to 1 s */
#define PACE_BINS (PACE_FINE_BINS + PACE_COARSE_BINS + 1) /* + overflow */
#define PACE_NS 1000000000LL
/* A call ends in the middle of a wait only this long before the deadline, or more. */
#define PACE_MARGIN_NS 2000000LL

typedef struct {
    double step;       /* h [s] */
    long long budget;  /* overruns allowed in any `window` consecutive steps */
    long long window;  /* steps, >= 1 */
    int rt_priority;   /* 0: leave the scheduling as it is; 1..99: SCHED_FIFO */
    int signal_fd;     /* readable when a signal arrived (-1: none) */
    double slice;      /* longest wait of one call [s] */
} cl_pace_config;

typedef struct {
    long long steps;       /* lateness samples (one per paced step) */
    long long overruns;
    double p50, p99, p999, max; /* lateness [s]; NaN without samples */
    long long max_step;    /* the step of the maximum */
    int exceeded;          /* the budget was exceeded at failed_step */
    long long failed_step; /* 0-based */
    double failed_late;    /* its lateness [s] */
    long long failed_span; /* steps spanned by the budget + 1 overruns that ended it */
} cl_pace_stats;

typedef struct cl_pacer {
    cl_pace_config cfg;
    long long h_ns;
    struct timespec t0;
    long long n;            /* steps accounted for */
    int pending;            /* the wait for step n's deadline is still to be done */
    long long hist[PACE_BINS];
    long long overruns, max_ns, max_step;
    long long *ring;        /* steps of the last `budget` overruns */
    long long ring_used, ring_head;
    cl_pace_stats failure;
    int started, timing, fifo, locked, slack_set;
    int old_policy;
    struct sched_param old_param;
#ifdef __linux__
    int old_slack;
#endif
} cl_pacer;

cl_pacer *cloop_pacer_new(const cl_pace_config *cfg);
int cloop_pacer_start(cl_pacer *p, char *report, size_t size);
int cloop_pacer_record(cl_pacer *p, long long late_ns, int overrun);
int cloop_pacer_pending(const cl_pacer *p);
void cloop_pacer_stats(const cl_pacer *p, cl_pace_stats *out);
void cloop_pacer_stop(cl_pacer *p);
void cloop_pacer_free(cl_pacer *p);

static long long pace_ns(const struct timespec *t)
{
    return (long long)t->tv_sec * PACE_NS + t->tv_nsec;
}

static long long pace_now(const cl_pacer *p)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return pace_ns(&t) - pace_ns(&p->t0);
}

cl_pacer *cloop_pacer_new(const cl_pace_config *cfg)
{
    cl_pacer *p;
    if (cfg == NULL || !(cfg->step > 0.0) || cfg->step > 1e6 || cfg->budget < 0
        || cfg->window < 1 || cfg->budget > cfg->window || !(cfg->slice > 0.0)) {
        return NULL;
    }
    p = (cl_pacer *)calloc(1, sizeof *p);
    if (p == NULL) {
        return NULL;
    }
    p->cfg = *cfg;
    p->h_ns = (long long)llround(cfg->step * 1e9);
    p->ring = (long long *)calloc((size_t)cfg->budget + 1, sizeof *p->ring);
    if (p->ring == NULL || p->h_ns < 1) {
        free(p->ring);
        free(p);
        return NULL;
    }
    p->max_ns = -1;
    return p;
}

/* SCHED_FIFO at cfg.rt_priority and mlockall; what it got into report. */
static void pace_realtime_scheduling(cl_pacer *p, char *report, size_t size)
{
    struct sched_param param;
    int prio = p->cfg.rt_priority;
    p->old_policy = sched_getscheduler(0);
    sched_getparam(0, &p->old_param);
    memset(&param, 0, sizeof param);
    param.sched_priority = prio;
    if (sched_setscheduler(0, SCHED_FIFO, &param) != 0) {
        int e = errno;
        snprintf(report, size, "SCHED_OTHER: not permitted (%s)",
                 e == EPERM ? "EPERM" : e == EINVAL ? "EINVAL" : strerror(e));
        return;
    }
    p->fifo = 1;
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
        p->locked = 1;
        snprintf(report, size, "SCHED_FIFO %d, memory locked", prio);
    } else {
        int e = errno;
        snprintf(report, size, "SCHED_FIFO %d, memory not locked (%s)", prio,
                 e == ENOMEM ? "ENOMEM" : e == EPERM ? "EPERM" : strerror(e));
    }
}

/* The origin of the deadlines is now; the scheduling asked for, the timer slack. */
int cloop_pacer_start(cl_pacer *p, char *report, size_t size)
{
    if (p == NULL || p->started) {
        return -1;
    }
    if (p->cfg.rt_priority > 0) {
        pace_realtime_scheduling(p, report, size);
    } else {
        snprintf(report, size, "SCHED_OTHER (no real-time priority asked for)");
    }
#ifdef __linux__
    p->old_slack = prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0);
    p->slack_set = p->old_slack >= 0 && prctl(PR_SET_TIMERSLACK, 1UL, 0, 0, 0) == 0;
#endif
    p->started = 1;
    return p->fifo;
}

/* The first paced call: the origin of the deadlines is now. */
static void pace_origin(cl_pacer *p)
{
    if (!p->timing) {
        clock_gettime(CLOCK_MONOTONIC, &p->t0);
        p->timing = 1;
    }
}

/* The histogram bin of a lateness [ns]. */
static int pace_bin(long long late_ns)
{
    long long b;
    if (late_ns <= PACE_FINE_BINS * PACE_FINE_NS) {
        b = (late_ns + PACE_FINE_NS - 1) / PACE_FINE_NS - 1;
        return b < 0 ? 0 : (int)b;
    }
    b = (late_ns - PACE_FINE_BINS * PACE_FINE_NS + PACE_COARSE_NS - 1) / PACE_COARSE_NS - 1;
    return b >= PACE_COARSE_BINS ? PACE_BINS - 1 : PACE_FINE_BINS + (int)b;
}

/* Upper edge of bin b [ns] (the overflow bin: none, -1). */
static long long pace_edge(int b)
{
    if (b < PACE_FINE_BINS) {
        return (b + 1) * PACE_FINE_NS;
    }
    if (b < PACE_BINS - 1) {
        return PACE_FINE_BINS * PACE_FINE_NS + (b - PACE_FINE_BINS + 1) * PACE_COARSE_NS;
    }
    return -1;
}

/* Apply the budget to an overrun at step n: 1 when it is the budget + 1-th in a window. */
static int pace_budget_exceeded(cl_pacer *p, long long n, long long *span)
{
    long long budget = p->cfg.budget;
    if (budget == 0) {
        *span = 1;
        return 1;
    }
    if (p->ring_used == budget) {
        long long oldest = p->ring[p->ring_head];
        if (n - oldest < p->cfg.window) {
            *span = n - oldest + 1;
            return 1;
        }
    } else {
        p->ring_used++;
    }
    p->ring[p->ring_head] = n;
    p->ring_head = (p->ring_head + 1) % budget;
    return 0;
}

/* Account for the next step: its lateness [ns] and whether it overran. Returns 1 when
 * the overrun budget is exceeded (the failure is kept for cloop_pacer_stats). */
int cloop_pacer_record(cl_pacer *p, long long late_ns, int overrun)
{
    long long n = p->n++, span = 0;
    p->hist[pace_bin(late_ns)]++;
    if (late_ns > p->max_ns) {
        p->max_ns = late_ns;
        p->max_step = n;
    }
    if (!overrun) {
        return 0;
    }
    p->overruns++;
    if (p->failure.exceeded || !pace_budget_exceeded(p, n, &span)) {
        return 0;
    }
    p->failure.exceeded = 1;
    p->failure.failed_step = n;
    p->failure.failed_late = (double)late_ns * 1e-9;
    p->failure.failed_span = span;
    return 1;
}

int cloop_pacer_pending(const cl_pacer *p)
{
    return p != NULL && p->pending;
}

static double pace_percentile(const cl_pacer *p, double q)
{
    long long rank = (long long)ceil(q / 100.0 * (double)p->n), seen = 0, edge;
    int b;
    if (rank < 1) {
        rank = 1;
    }
    for (b = 0; b < PACE_BINS; b++) {
        seen += p->hist[b];
        if (seen >= rank) {
            break;
        }
    }
    edge = pace_edge(b < PACE_BINS ? b : PACE_BINS - 1);
    if (edge < 0 || edge > p->max_ns) {
        edge = p->max_ns;
    }
    return (double)edge * 1e-9;
}

void cloop_pacer_stats(const cl_pacer *p, cl_pace_stats *out)
{
    *out = p->failure;
    out->steps = p->n;
    out->overruns = p->overruns;
    out->max_step = p->max_step;
    if (p->n == 0) {
        out->p50 = out->p99 = out->p999 = out->max = NAN;
        return;
    }
    out->p50 = pace_percentile(p, 50.0);
    out->p99 = pace_percentile(p, 99.0);
    out->p999 = pace_percentile(p, 99.9);
    out->max = (double)p->max_ns * 1e-9;
}

/* A signal arrived: clock_nanosleep was interrupted, or the signal socket is readable. */
static int pace_signalled(const cl_pacer *p)
{
    struct pollfd fd;
    if (p->cfg.signal_fd < 0) {
        return 0;
    }
    fd.fd = p->cfg.signal_fd;
    fd.events = POLLIN;
    fd.revents = 0;
    return poll(&fd, 1, 0) > 0;
}

static void pace_sleep_until(const cl_pacer *p, long long at_ns, int *interrupted)
{
    struct timespec t;
    long long abs_ns = pace_ns(&p->t0) + at_ns;
    t.tv_sec = (time_t)(abs_ns / PACE_NS);
    t.tv_nsec = (long)(abs_ns % PACE_NS);
    if (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL) == EINTR) {
        *interrupted = 1;
    }
}

/* Wait for the deadline of step n (pending). Returns 0 when the wait is over (the step
 * accounted for; *exceeded set when that broke the budget), 1 when a signal arrived or
 * the slice (slice_end_ns) is over - but only with at least PACE_MARGIN_NS left before
 * the deadline, for what the caller does before it calls again: a deadline less than
 * that after the end of the slice is waited for in this call. */
static int pace_wait(cl_pacer *p, long long slice_end_ns, int *exceeded)
{
    long long deadline = (p->n + 1) * p->h_ns, now = pace_now(p), at;
    int interrupted = 0;
    if (!p->pending) {
        return 0;
    }
    if (now > deadline) { /* the work ended past the deadline: an overrun */
        p->pending = 0;
        *exceeded = cloop_pacer_record(p, now - deadline, 1);
        return 0;
    }
    while (now < deadline) {
        int early = deadline - slice_end_ns > PACE_MARGIN_NS;
        if (interrupted || (early && now >= slice_end_ns) || pace_signalled(p)) {
            return 1;
        }
        at = early ? slice_end_ns : deadline;
        pace_sleep_until(p, at, &interrupted);
        now = pace_now(p);
    }
    p->pending = 0;
    *exceeded = cloop_pacer_record(p, now - deadline, 0);
    return 0;
}

void cloop_pacer_stop(cl_pacer *p)
{
    if (p == NULL || !p->started) {
        return;
    }
    if (p->locked) {
        munlockall();
        p->locked = 0;
    }
    if (p->fifo) {
        sched_setscheduler(0, p->old_policy, &p->old_param);
        p->fifo = 0;
    }
#ifdef __linux__
    if (p->slack_set) {
        prctl(PR_SET_TIMERSLACK, (unsigned long)p->old_slack, 0, 0, 0);
        p->slack_set = 0;
    }
#endif
    p->started = 0;
}

void cloop_pacer_free(cl_pacer *p)
{
    if (p == NULL) {
        return;
    }
    cloop_pacer_stop(p);
    free(p->ring);
    free(p);
}
