/*
 * sea_synthesis.c - the controller design in C (see sea_synthesis.h).
 *
 * Each function names the Python function it mirrors; the order of the floating
 * point operations follows the Python code where it matters (scaling before
 * subtracting, the same divisions), so the two agree to rounding.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sea_linalg.h"
#include "sea_synthesis.h"

#define SS_PI 3.141592653589793
/* synthesis.AXIS_TOL: relative distance of a root to the imaginary axis below which it
 * is "on" it. */
#define SS_AXIS_TOL 1e-9

static int refuse(char *msg, size_t size, const char *text)
{
    snprintf(msg, size, "%s", text);
    return 0;
}

/* Python's format(z, ".6g") of a complex number. */
static void format_complex(char *buf, size_t size, SpComplex z)
{
    snprintf(buf, size, "%.6g%+.6gj", z.re, z.im);
}

static int too_long(char *msg, size_t size)
{
    return refuse(msg, size, "a polynomial of the design exceeds the degree the native "
                  "controller supports (SP_MAX_COEF in poly.h)");
}

/* Product of the polys (synthesis._pmul: starting from [1.0]). */
static int pmul(Poly *out, int count, const Poly *p0, const Poly *p1, const Poly *p2)
{
    Poly acc;
    const Poly *list[3];
    int i;
    list[0] = p0;
    list[1] = p1;
    list[2] = p2;
    acc.n = 1;
    acc.c[0] = 1.0;
    for (i = 0; i < count; i++) {
        if (!sp_mul(&acc, &acc, list[i])) {
            return 0;
        }
    }
    *out = acc;
    return 1;
}

/* All roots in the open left half plane (np.all(np.roots(x).real < 0)). -1: the
 * root finder failed. */
static int hurwitz(const Poly *x)
{
    SpComplex r[SP_MAX_COEF];
    int count, all_real, i;
    if (!sp_roots(x, r, &count, &all_real)) {
        return -1;
    }
    for (i = 0; i < count; i++) {
        if (!(r[i].re < 0.0)) {
            return 0;
        }
    }
    return 1;
}

static int no_roots(char *msg, size_t size)
{
    return refuse(msg, size, "the root finder did not converge (QR iteration)");
}

/* ------------------------------------------------------------ synthesis.spectral_factor */
/* even is of the form x(-s)x(s) as far as its powers go: an even degree, no odd powers
 * (relative to its largest coefficient); 0 with msg if not. */
static int check_even(const Poly *even, const char *name, char *msg, size_t size)
{
    double top;
    int deg = even->n - 1, i;
    if (deg % 2) {
        snprintf(msg, size, "%s: degree %d is odd; not of the form x(-s)x(s)", name, deg);
        return 0;
    }
    top = sp_maxabs(even);
    for (i = 1; i < even->n; i += 2) {
        if (fabs(even->c[i]) > 1e-10 * top) {
            snprintf(msg, size, "%s: has odd powers of s; not of the form x(-s)x(s)", name);
            return 0;
        }
    }
    return 1;
}

/* The left-half-plane square roots of the count roots sroots (in s^2) into roots; the
 * number of them on the imaginary axis, listed (", "-separated) in text. */
static int left_square_roots(const SpComplex *sroots, int count, SpComplex *roots, char *text,
                             size_t text_size)
{
    char num[64];
    int i, bad = 0;
    text[0] = '\0';
    for (i = 0; i < count; i++) {
        SpComplex r = sp_csqrt(sroots[i]);
        double scale;
        r = sp_complex(-r.re, -r.im);
        if (r.re > 0.0) {
            r = sp_complex(-r.re, -r.im);
        }
        roots[i] = r;
        scale = sp_cabs(r) > 1e-300 ? sp_cabs(r) : 1e-300;
        if (fabs(r.re) <= SS_AXIS_TOL * scale) {
            size_t used = strlen(text);
            format_complex(num, sizeof num, r);
            snprintf(text + used, text_size - used, "%s%s", bad ? ", " : "", num);
            bad++;
        }
    }
    return bad;
}

int sea_spectral_factor(const Poly *even_in, const char *name, Poly *d, char *msg, size_t size)
{
    Poly even = *even_in, sig;
    SpComplex sroots[SP_MAX_COEF], roots[SP_MAX_COEF];
    double lead;
    int n, i, count = 0, all_real;
    char text[512];
    sp_trim(&even);
    if (!check_even(&even, name, msg, size)) {
        return 0;
    }
    n = (even.n - 1) / 2;
    sig.n = n + 1;
    for (i = 0; i <= n; i++) {
        sig.c[i] = even.c[2 * i];
    }
    lead = sig.c[0] * ((n % 2) ? -1.0 : 1.0);
    if (lead <= 0.0) {
        snprintf(msg, size, "%s: leading coefficient has the wrong sign for a factor", name);
        return 0;
    }
    if (n > 0 && !sp_roots(&sig, sroots, &count, &all_real)) {
        return no_roots(msg, size);
    }
    if (left_square_roots(sroots, count, roots, text, sizeof text)) {
        snprintf(msg, size, "%s: roots on the imaginary axis (%s); no stable spectral factor",
                 name, text);
        return 0;
    }
    if (!sp_from_roots(d, roots, count)) {
        snprintf(msg, size, "%s: spectral factor is not real", name);
        return 0;
    }
    sp_scale(d, d, sqrt(lead));
    return 1;
}

/* ------------------------------------------------------------ synthesis.check_coprime */
static int check_coprime(const Poly *a, const Poly *b, char *msg, size_t size)
{
    SpComplex r[SP_MAX_COEF];
    int count, all_real, i, j;
    if (!sp_roots(a, r, &count, &all_real)) {
        return no_roots(msg, size);
    }
    for (i = 0; i < count; i++) {
        double mag = sp_cabs(r[i]), scale = 0.0, base = mag > 1.0 ? mag : 1.0;
        SpComplex v = sp_ceval(b, r[i]);
        for (j = 0; j < b->n; j++) {
            scale += fabs(b->c[j]) * pow(base, (double)(b->n - 1 - j));
        }
        if (sp_cabs(v) <= 1e-8 * scale) {
            char num[64];
            if (all_real) {
                snprintf(num, sizeof num, "%.6g", r[i].re);
            } else {
                format_complex(num, sizeof num, r[i]);
            }
            snprintf(msg, size, "a(s) and b(s) are not coprime: common root %s", num);
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------ Sylvester systems */
/* S (m x m) and the right-hand side rhs (m x 1) set to zero. */
static void clear_system(int m, SlMatrix S, SlMatrix rhs)
{
    int i, j;
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            S[i][j] = 0.0;
        }
        rhs[i][0] = 0.0;
    }
}

/* Divide each column of S (m x m) by its largest |entry|, kept in colscale. */
static void scale_columns(int m, SlMatrix S, double *colscale)
{
    int i, j;
    for (j = 0; j < m; j++) {
        double big = 0.0;
        for (i = 0; i < m; i++) {
            big = fabs(S[i][j]) > big ? fabs(S[i][j]) : big;
        }
        colscale[j] = big;
        for (i = 0; i < m; i++) {
            S[i][j] = S[i][j] / big;
        }
    }
}

/* The n unknowns from row `first` of the solution of the column-scaled system as a
 * polynomial. */
static void unscaled_solution(SlMatrix x, const double *colscale, int first, int n, Poly *out)
{
    int i;
    out->n = n;
    for (i = 0; i < n; i++) {
        out->c[i] = x[first + i][0] / colscale[first + i];
    }
}

/* ------------------------------------------------------------ synthesis.solve_diophantine */
/* The degrees of a p + b q = c admit the solution: deg b < deg a = n, deg c <= 2 n, and
 * its system fits; 0 with msg if not. */
static int check_diophantine_degrees(const Poly *a, const Poly *b, const Poly *c, char *msg,
                                     size_t size)
{
    int n = a->n - 1;
    if (b->n - 1 >= n) {
        return refuse(msg, size, "the plant must be strictly proper (deg b < deg a)");
    }
    if (c->n - 1 > 2 * n) {
        snprintf(msg, size, "deg c = %d exceeds 2 deg a = %d", c->n - 1, 2 * n);
        return 0;
    }
    if (2 * n + 1 > SL_MAX) {
        return too_long(msg, size);
    }
    return 1;
}

/* The Sylvester system (m = 2 n + 1) of a p + b q = c: columns for p_j (a shifted) and
 * for q_j (b as degree n, leading zeros), c at the bottom of rhs. */
static void diophantine_system(const Poly *a, const Poly *b, const Poly *c, int n, SlMatrix S,
                               SlMatrix rhs)
{
    double bpad[SL_MAX];
    int m = 2 * n + 1, i, j;
    clear_system(m, S, rhs);
    for (j = 0; j <= n; j++) {          /* columns for p_j, shifting a */
        for (i = 0; i < a->n; i++) {
            S[j + i][j] = a->c[i];
        }
    }
    for (i = 0; i <= n; i++) {          /* b as degree n (leading zeros) */
        bpad[i] = i >= n + 1 - b->n ? b->c[i - (n + 1 - b->n)] : 0.0;
    }
    for (j = 0; j < n; j++) {           /* columns for q_j */
        for (i = 0; i <= n; i++) {
            S[j + 1 + i][n + 1 + j] = bpad[i];
        }
    }
    for (i = 0; i < c->n; i++) {
        rhs[m - c->n + i][0] = c->c[i];
    }
}

static int solve_diophantine(const Poly *a_in, const Poly *b_in, const Poly *c_in, Poly *p,
                             Poly *q, char *msg, size_t size)
{
    Poly a = *a_in, b = *b_in, c = *c_in;
    SlMatrix S, rhs;
    double colscale[SL_MAX];
    int n, m;
    sp_trim(&a);
    sp_trim(&b);
    sp_trim(&c);
    if (!check_diophantine_degrees(&a, &b, &c, msg, size)) {
        return 0;
    }
    n = a.n - 1;
    m = 2 * n + 1;
    diophantine_system(&a, &b, &c, n, S, rhs);
    scale_columns(m, S, colscale);          /* column scaling */
    if (!sl_solve(m, S, rhs, 1)) {
        return refuse(msg, size, "LinAlgError: Singular matrix (the Diophantine equation)");
    }
    unscaled_solution(rhs, colscale, 0, n + 1, p);
    unscaled_solution(rhs, colscale, n + 1, n, q);
    return 1;
}

/* ------------------------------------------------------------ synthesis._solve_bezout */
/* The system (m = deg c + 1) of a x + b y = c: columns for x_j (a shifted) and for y_j
 * (b shifted), c in rhs. */
static void bezout_system(const Poly *a, const Poly *b, const Poly *c, SlMatrix S, SlMatrix rhs)
{
    int na = a->n - 1, nb = b->n - 1, nc = c->n - 1, nx = nc - na, m = nc + 1, i, j;
    clear_system(m, S, rhs);
    for (i = 0; i < m; i++) {
        rhs[i][0] = c->c[i];
    }
    for (j = 0; j <= nx; j++) {
        for (i = 0; i < a->n; i++) {
            S[j + i][j] = a->c[i];
        }
    }
    for (j = 0; j < na; j++) {
        int row = m - (nb + 1) - (na - 1 - j);
        for (i = 0; i < b->n; i++) {
            S[row + i][nx + 1 + j] = b->c[i];
        }
    }
}

/* a x + b y = c with deg y < deg a (inputs as given, not trimmed). */
static int solve_bezout(const Poly *a, const Poly *b, const Poly *c, Poly *x, Poly *y, char *msg,
                        size_t size)
{
    SlMatrix S, rhs;
    double colscale[SL_MAX];
    int na = a->n - 1, nb = b->n - 1, nc = c->n - 1, nx = nc - na, m = nc + 1;
    if (nx < 0 || nb + na - 1 > nc) {
        snprintf(msg, size, "a x + b y = c: degrees %d, %d, %d admit no solution", na, nb, nc);
        return 0;
    }
    if (m > SL_MAX) {
        return too_long(msg, size);
    }
    bezout_system(a, b, c, S, rhs);
    scale_columns(m, S, colscale);
    if (!sl_solve(m, S, rhs, 1)) {
        return refuse(msg, size, "LinAlgError: Singular matrix (the Bezout equation)");
    }
    unscaled_solution(rhs, colscale, 0, nx + 1, x);
    unscaled_solution(rhs, colscale, nx + 1, na, y);
    return 1;
}

/* ------------------------------------------------------------ synthesis._spectral_pair */
static int spectral_pair(const Poly *a, const Poly *b, double rho, double lam, double k,
                         Poly *d_rho, Poly *d_lk, char *msg, size_t size)
{
    Poly aa, bb, ma, mb, e1, e2, t;
    int i;
    sp_mirror(&ma, a);
    sp_mirror(&mb, b);
    if (!pmul(&aa, 2, &ma, a, NULL) || !pmul(&bb, 2, &mb, b, NULL) || bb.n > aa.n) {
        return too_long(msg, size);
    }
    if (bb.n < aa.n) {  /* bb padded to aa's length */
        int shift = aa.n - bb.n;
        memmove(bb.c + shift, bb.c, sizeof(double) * (size_t)bb.n);
        for (i = 0; i < shift; i++) {
            bb.c[i] = 0.0;
        }
        bb.n = aa.n;
    }
    sp_scale(&t, &aa, rho * rho);
    sp_add(&e1, &t, &bb, 1.0);
    if (!sea_spectral_factor(&e1, "rho^2 a(-s)a(s) + b(-s)b(s)", d_rho, msg, size)) {
        return 0;
    }
    sp_scale(&t, &aa, k * k);
    sp_scale(&e2, &bb, lam * lam);
    sp_add(&e2, &t, &e2, 1.0);
    return sea_spectral_factor(&e2, "k^2 a(-s)a(s) + lam^2 b(-s)b(s)", d_lk, msg, size);
}

static int type_zero(const Poly *p, char *msg, size_t size)
{
    if (fabs(p->c[p->n - 1]) <= 1e-12 * sp_maxabs(p)) {
        return refuse(msg, size, "the solution of a p + b q = d_rho d_lk is not type 0 "
                      "(p(0) = 0)");
    }
    return 1;
}

/* ------------------------------------------------------------ synthesis.h2_two_dof */
int sea_h2_two_dof(const Poly *a_in, const Poly *b_in, double rho, double lam, double k,
                   Synthesis *out, char *msg, size_t size)
{
    Poly a = *a_in, b = *b_in;
    sp_trim(&a);
    sp_trim(&b);
    if (fabs(b.c[b.n - 1]) <= 1e-14 * sp_maxabs(&b)) {
        return refuse(msg, size, "b(0) = 0: the 2-DOF design needs P(0) != 0");
    }
    if (!check_coprime(&a, &b, msg, size)
        || !spectral_pair(&a, &b, rho, lam, k, &out->d_rho, &out->d_lk, msg, size)) {
        return 0;
    }
    if (!pmul(&out->c, 2, &out->d_rho, &out->d_lk, NULL)) {
        return too_long(msg, size);
    }
    if (!solve_diophantine(&a, &b, &out->c, &out->p, &out->q, msg, size)
        || !type_zero(&out->p, msg, size)) {
        return 0;
    }
    sp_scale(&out->n1, &out->d_lk, out->d_rho.c[out->d_rho.n - 1] / b.c[b.n - 1]);
    return 1;
}

/* ------------------------------------------------------------ synthesis.h2_two_dof_delayed */
/* The design for P_d = (b n)/(a d), n/d the Pade approximant: d_rho = d d_rho0,
 * d_lk = d d_lk0, q = d q1 with a p + b n q1 = d d_rho0 d_lk0 (= c_over_d). */
static int h2_two_dof_delayed(const Poly *a_in, const Poly *b_in, const Poly *n_in,
                              const Poly *d_in, double rho, double lam, double k, Synthesis *out,
                              Poly *c_over_d, char *msg, size_t size)
{
    Poly a = *a_in, b = *b_in, n = *n_in, d = *d_in, d_rho0, d_lk0, bn, q1;
    sp_trim(&a);
    sp_trim(&b);
    sp_trim(&n);
    sp_trim(&d);
    if (!spectral_pair(&a, &b, rho, lam, k, &d_rho0, &d_lk0, msg, size)) {
        return 0;
    }
    if (!pmul(&out->d_rho, 2, &d, &d_rho0, NULL) || !pmul(&out->d_lk, 2, &d, &d_lk0, NULL)
        || !pmul(c_over_d, 3, &d, &d_rho0, &d_lk0) || !pmul(&bn, 2, &b, &n, NULL)) {
        return too_long(msg, size);
    }
    if (!solve_bezout(&a, &bn, c_over_d, &out->p, &q1, msg, size)
        || !type_zero(&out->p, msg, size)) {
        return 0;
    }
    if (!pmul(&out->q, 2, &d, &q1, NULL) || !pmul(&out->c, 2, &d, c_over_d, NULL)) {
        return too_long(msg, size);
    }
    sp_scale(&out->n1, &out->d_lk, out->d_rho.c[out->d_rho.n - 1] / bn.c[bn.n - 1]);
    return 1;
}

/* ------------------------------------------------------------ synthesis.pade */
void sea_pade(double T_d, int order, Poly *num, Poly *den)
{
    double fact[2 * SS_PADE_ORDER_MAX + 1];
    int k, N = order;
    num->n = den->n = 1;
    num->c[0] = den->c[0] = 1.0;
    if (T_d == 0.0 || N < 1 || N > SS_PADE_ORDER_MAX) {
        return;
    }
    fact[0] = 1.0;
    for (k = 1; k <= 2 * N; k++) {
        fact[k] = fact[k - 1] * (double)k;  /* exact: 8! < 2^53 */
    }
    den->n = N + 1;
    for (k = 0; k <= N; k++) {  /* c_k (s T_d)^k, highest power first */
        double ck = (fact[2 * N - k] * fact[N]) / (fact[2 * N] * fact[k] * fact[N - k]);
        den->c[N - k] = ck * pow(T_d, (double)k);
    }
    sp_mirror(num, den);
}

/* numpy's complex division (Smith's method with a reciprocal). */
static SpComplex np_cdiv(SpComplex a, SpComplex b)
{
    double rat, scl;
    if (fabs(b.re) >= fabs(b.im)) {
        if (b.re == 0.0 && b.im == 0.0) {
            return sp_complex(a.re / fabs(b.re), a.im / fabs(b.im));
        }
        rat = b.im / b.re;
        scl = 1.0 / (b.re + b.im * rat);
        return sp_complex((a.re + a.im * rat) * scl, (a.im - a.re * rat) * scl);
    }
    rat = b.re / b.im;
    scl = 1.0 / (b.im + b.re * rat);
    return sp_complex((a.re * rat + a.im) * scl, (a.im * rat - a.re) * scl);
}

/* |num(jw)/den(jw)| */
static double gain_at(const Poly *num, const Poly *den, double w)
{
    SpComplex z = sp_complex(0.0, w);
    return sp_cabs(np_cdiv(sp_ceval(num, z), sp_ceval(den, z)));
}

/* ------------------------------------------------------------ synthesis.bandwidth */
double sea_bandwidth(const Poly *num, const Poly *den)
{
    const int points = 1401;  /* 200 a decade from 1e-2 to 1e5 rad/s */
    double level = fabs(sp_eval(num, 0.0) / sp_eval(den, 0.0)) / sqrt(2.0);
    double step = (5.0 - -2.0) / (double)(points - 1), lo, hi, prev = 0.0;
    int i, it;
    for (i = 0; i < points; i++) {
        double w = pow(10.0, i == points - 1 ? 5.0 : (double)i * step + -2.0);
        if (gain_at(num, den, w) < level) {
            if (i == 0) {
                return w;
            }
            lo = prev;
            hi = w;
            for (it = 0; it < 60; it++) {
                double mid = 0.5 * (lo + hi);
                if (gain_at(num, den, mid) < level) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return 0.5 * (lo + hi);
        }
        prev = w;
    }
    return HUGE_VAL;
}

/* synthesis.phase_deg: the phase of num/den at jw [deg], unwrapped from w = 0 on 2000
 * points (np.unwrap). */
static double phase_deg(const Poly *num, const Poly *den, double w)
{
    const int points = 2000;
    const double pi = SS_PI, period = 2.0 * SS_PI;
    double step = w / (double)(points - 1), prev = 0.0, total = 0.0, last = 0.0;
    int i;
    for (i = 0; i < points; i++) {
        double x = i == points - 1 ? w : (double)i * step;
        SpComplex z = sp_complex(0.0, x);
        SpComplex g = np_cdiv(sp_ceval(num, z), sp_ceval(den, z));
        double ph = atan2(g.im, g.re);
        if (i > 0) {
            double dd = ph - prev, ddmod = fmod(dd + pi, period), correct;
            if (ddmod < 0.0) {
                ddmod += period;  /* np.mod: the sign of the divisor */
            }
            ddmod -= pi;
            if (ddmod == -pi && dd > 0.0) {
                ddmod = pi;
            }
            correct = fabs(dd) < pi ? 0.0 : ddmod - dd;
            total += correct;
        }
        prev = ph;
        last = ph;
    }
    return (last + total) * (180.0 / SS_PI);
}

static double pade_phase_error_deg(double T_d, int order, double w)
{
    Poly n, d;
    sea_pade(T_d, order, &n, &d);
    return fabs(phase_deg(&n, &d, w) + (w * T_d) * (180.0 / SS_PI));
}

/* synthesis._check_approximant: refuse a delay the approximant does not represent at
 * the loop's bandwidth. */
static int check_approximant(const SynthesisParams *in, const Synthesis *out, const char *what,
                             char *msg, size_t size)
{
    double wb, err;
    int need = 0, n;
    char hint[64];
    if (in->T_d == 0.0) {
        return 1;
    }
    wb = sea_bandwidth(&out->G1_num, &out->G1_den);
    if (!isfinite(wb)) {
        return 1;
    }
    err = pade_phase_error_deg(in->T_d, in->pade_order, wb);
    if (!(err > SS_PADE_PHASE_TOL_DEG)) {
        return 1;
    }
    for (n = in->pade_order + 1; n <= SS_PADE_ORDER_MAX && !need; n++) {
        if (pade_phase_error_deg(in->T_d, n, wb) <= SS_PADE_PHASE_TOL_DEG) {
            need = n;
        }
    }
    if (need) {
        snprintf(hint, sizeof hint, "use pade_order >= %d", need);
    } else {
        snprintf(hint, sizeof hint, "no order up to %d does", SS_PADE_ORDER_MAX);
    }
    snprintf(msg, size, "T_d: the order-%d Pade approximant of the %g s delay is off by %.3g "
             "deg at the %s bandwidth %.4g Hz (at most %g deg); %s", in->pade_order, in->T_d,
             err, what, wb / (2.0 * SS_PI), SS_PADE_PHASE_TOL_DEG, hint);
    return 0;
}

/* ------------------------------------------------------------ synthesis.divide_exact */
/* 1 with the quotient in quot if factor divides num, else 0. */
static int divide_exact(const Poly *num, const Poly *factor, Poly *quot)
{
    Poly q, r;
    double top, qtop;
    int i;
    if (!sp_div(&q, &r, num, factor)) {
        return 0;
    }
    top = sp_maxabs(num);
    if (sp_maxabs(&r) > 1e-9 * top) {
        return 0;
    }
    qtop = sp_maxabs(&q);
    for (i = 0; i < q.n; i++) {
        if (fabs(q.c[i]) <= 1e-12 * qtop) {
            q.c[i] = 0.0;
        }
    }
    *quot = q;
    return 1;
}

/* synthesis._load_path: G2 = G a p / c, G's denominator divided out of a. */
static int load_path(const SynthesisParams *in, const Poly *a, const Poly *c, Synthesis *out)
{
    Poly gnum, gden, quot;
    gnum.n = 3;
    gnum.c[0] = in->J_A;
    gnum.c[1] = in->b_f + in->K_pv;
    gnum.c[2] = in->K_iv;
    sp_scale(&gnum, &gnum, -in->K_s);
    gden.n = 3;
    gden.c[0] = in->J_A;
    gden.c[1] = in->b_f + in->K_pv;
    gden.c[2] = in->K_s + in->K_iv;
    if (divide_exact(a, &gden, &quot)) {
        out->G2_den = *c;
        return pmul(&out->G2_num, 3, &gnum, &quot, &out->p);
    }
    return pmul(&out->G2_num, 3, &gnum, a, &out->p) && pmul(&out->G2_den, 2, &gden, c, NULL);
}

/* ------------------------------------------------------------ discrete.realise + discretise */
/* Block blk of the realisation: num / den[0] (padded to degree m) gives D[blk] and column
 * blk of B; 0 with msg if num is improper. */
static int realise_block(const Poly *num_in, int blk, int m, const Poly *den,
                         const double *monic, SlMatrix B, DiscreteSS *out, char *msg,
                         size_t size)
{
    Poly num = *num_in;
    double pad[SP_MAX_COEF] = {0.0};
    int i;
    sp_trim(&num);
    for (i = 0; i < num.n; i++) {
        num.c[i] = num.c[i] / den->c[0];
    }
    if (num.n - 1 > m) {
        snprintf(msg, size, "block %d is improper: deg num %d > deg den %d", blk,
                 num.n - 1, m);
        return 0;
    }
    for (i = 0; i <= m; i++) {
        pad[i] = i >= m + 1 - num.n ? num.c[i - (m + 1 - num.n)] : 0.0;
    }
    out->D[blk] = pad[0];
    for (i = 0; i < m; i++) {
        B[i][blk] = pad[i + 1] - pad[0] * monic[i + 1];
    }
    return 1;
}

/* The continuous observable canonical form (A, B, C = e1, D) of the k blocks nums / den
 * (den trimmed, of degree m); 0 with msg if a block is improper. */
static int realise(const Poly *nums, int k, const Poly *den, int m, SlMatrix A, SlMatrix B,
                   DiscreteSS *out, char *msg, size_t size)
{
    double monic[SP_MAX_COEF];
    int i, j, blk;
    for (i = 0; i < den->n; i++) {
        monic[i] = den->c[i] / den->c[0];
    }
    for (i = 0; i < SL_MAX; i++) {
        for (j = 0; j < SL_MAX; j++) {
            A[i][j] = 0.0;
            B[i][j] = 0.0;
        }
    }
    for (i = 0; i < m; i++) {
        A[i][0] = -monic[i + 1];
        if (i + 1 < m) {
            A[i][i + 1] = 1.0;
        }
    }
    for (blk = 0; blk < k; blk++) {
        if (!realise_block(&nums[blk], blk, m, den, monic, B, out, msg, size)) {
            return 0;
        }
    }
    return 1;
}

/* out's A and B from X[0..m)[0..m) and X[0..m)[m..m+k). */
static void store_a_b(DiscreteSS *out, int m, int k, SlMatrix X)
{
    int i, j;
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            out->A[i][j] = X[i][j];
        }
        for (j = 0; j < k; j++) {
            out->B[i][j] = X[i][m + j];
        }
    }
}

/* Tustin (scipy cont2discrete gbt, alpha = 0.5) of (A, B) into out, C and D included. */
static int tustin(int m, int k, SlMatrix A, SlMatrix B, double Ts, DiscreteSS *out, char *msg,
                  size_t size)
{
    SlMatrix ima, imaT, rhs, cT;
    double h = 0.5 * Ts;
    int i, j;
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            double id = i == j ? 1.0 : 0.0;
            ima[i][j] = id - h * A[i][j];
            rhs[i][j] = id + h * A[i][j];
        }
        for (j = 0; j < k; j++) {
            rhs[i][m + j] = Ts * B[i][j];
        }
    }
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            imaT[i][j] = ima[j][i];
        }
        cT[i][0] = i == 0 ? 1.0 : 0.0;
    }
    if (!sl_solve(m, ima, rhs, m + k) || !sl_solve(m, imaT, cT, 1)) {
        return refuse(msg, size, "LinAlgError: Singular matrix (I - Ts A/2 in the Tustin "
                      "discretisation)");
    }
    store_a_b(out, m, k, rhs);
    for (i = 0; i < m; i++) {
        out->C[i] = cT[i][0];
    }
    for (j = 0; j < k; j++) {
        out->D[j] = out->D[j] + 0.5 * out->B[0][j];
    }
    return 1;
}

/* Zero-order hold of (A, B) into out: expm(Ts [[A, B], [0, 0]]); C = e1. */
static int zoh(int m, int k, SlMatrix A, SlMatrix B, double Ts, DiscreteSS *out, char *msg,
               size_t size)
{
    SlMatrix em, E;
    int size_em = m + k, i, j;
    for (i = 0; i < size_em; i++) {
        for (j = 0; j < size_em; j++) {
            double v = 0.0;
            if (i < m) {
                v = j < m ? A[i][j] : B[i][j - m];
            }
            em[i][j] = Ts * v;
        }
    }
    if (!sl_expm(size_em, em, E)) {
        return refuse(msg, size, "the matrix exponential of the ZOH discretisation failed");
    }
    store_a_b(out, m, k, E);
    for (i = 0; i < m; i++) {
        out->C[i] = i == 0 ? 1.0 : 0.0;
    }
    return 1;
}

int sea_discretise(const Poly *nums, int k, const Poly *den_in, double Ts, int method,
                   DiscreteSS *out, char *msg, size_t size)
{
    Poly den = *den_in;
    SlMatrix A, B;
    int m;
    sp_trim(&den);
    m = den.n - 1;
    if (m > SS_MAX_ORDER || m + k > SL_MAX || k > SS_MAX_INPUTS) {
        snprintf(msg, size, "a controller block has order %d > %d (SS_MAX_ORDER in "
                 "sea_synthesis.h)", m, SS_MAX_ORDER);
        return 0;
    }
    memset(out, 0, sizeof *out);
    out->n = m;
    out->n_in = k;
    if (!realise(nums, k, &den, m, A, B, out, msg, size)) {
        return 0;
    }
    if (m == 0) {
        return 1;
    }
    if (method == 0) {
        return tustin(m, k, A, B, Ts, out, msg, size);
    }
    return zoh(m, k, A, B, Ts, out, msg, size);
}

/* ------------------------------------------------------------ design_two_dof / design_pi */
/* P0 = b0/a0 (model.plant_polynomials), then the delayed plant b/a = (b0 n)/(a0 d)
 * (synthesis.delayed_plant). */
static int plant(const SynthesisParams *in, Poly *a0, Poly *b0, Synthesis *out)
{
    Poly n, d;
    b0->n = 2;
    b0->c[0] = in->K_s * in->K_pv;
    b0->c[1] = in->K_s * in->K_iv;
    a0->n = 4;
    a0->c[0] = in->J_A;
    a0->c[1] = in->b_f + in->K_pv;
    a0->c[2] = in->K_s + in->K_iv;
    a0->c[3] = 0.0;
    if (in->T_d == 0.0) {
        out->a = *a0;
        out->b = *b0;
    } else {
        sea_pade(in->T_d, in->pade_order, &n, &d);
        if (!pmul(&out->b, 2, b0, &n, NULL) || !pmul(&out->a, 2, a0, &d, NULL)) {
            return 0;
        }
    }
    sp_trim(&out->a);
    sp_trim(&out->b);
    sp_trim(a0);
    sp_trim(b0);
    return 1;
}

static int design_two_dof(const SynthesisParams *in, Synthesis *out, const Poly *a0,
                          const Poly *b0, char *msg, size_t size)
{
    const Poly *a = &out->a, *b = &out->b;
    Poly c_over_d;
    int stable, ok;
    if (in->T_d > 0.0) {
        Poly n, d;
        sea_pade(in->T_d, in->pade_order, &n, &d);
        if (!h2_two_dof_delayed(a0, b0, &n, &d, in->rho, in->lam, in->k, out, &c_over_d, msg,
                                size)) {
            return 0;
        }
        ok = load_path(in, a0, &c_over_d, out);
    } else {
        if (!sea_h2_two_dof(a, b, in->rho, in->lam, in->k, out, msg, size)) {
            return 0;
        }
        ok = load_path(in, a, &out->c, out);
    }
    if (!ok) {
        return too_long(msg, size);
    }
    sp_scale(&out->G1_num, b, out->d_rho.c[out->d_rho.n - 1] / b->c[b->n - 1]);
    out->G1_den = out->d_rho;
    stable = hurwitz(&out->c);
    if (stable < 0) {
        return no_roots(msg, size);
    }
    if (!stable) {
        return refuse(msg, size, "the 2-DOF design is not internally stable");
    }
    return check_approximant(in, out, "2-DOF design's", msg, size);
}

static int design_pi(const SynthesisParams *in, Synthesis *out, char *msg, size_t size)
{
    Poly ap, bq;
    int stable;
    out->d_rho.n = out->d_lk.n = 1;
    out->d_rho.c[0] = out->d_lk.c[0] = 0.0;
    out->p.n = 2;
    out->p.c[0] = 1.0;
    out->p.c[1] = 0.0;
    out->q.n = 2;
    out->q.c[0] = in->Kp;
    out->q.c[1] = in->Ki;
    out->n1 = out->q;
    if (!sp_mul(&ap, &out->a, &out->p) || !sp_mul(&bq, &out->b, &out->q)) {
        return too_long(msg, size);
    }
    sp_add(&out->c, &ap, &bq, 1.0);
    sp_trim(&out->c);
    out->G1_num = bq;
    out->G1_den = out->c;
    if (!load_path(in, &out->a, &out->c, out)) {
        return too_long(msg, size);
    }
    stable = hurwitz(&out->c);
    if (stable < 0) {
        return no_roots(msg, size);
    }
    if (!stable) {
        if (in->T_d != 0.0) {
            snprintf(msg, size, "the PI loop with Kp=%g, Ki=%g is unstable for the input delay "
                     "T_d = %g s", in->Kp, in->Ki, in->T_d);
        } else {
            snprintf(msg, size, "the PI loop with Kp=%g, Ki=%g is unstable", in->Kp, in->Ki);
        }
        return 0;
    }
    return check_approximant(in, out, "PI loop's", msg, size);
}

/* ------------------------------------------------------------ discrete.DiscreteTorqueController */
static int torque_loop(const SynthesisParams *in, Synthesis *out, char *msg, size_t size)
{
    Poly p = out->p, f, nums[3];
    double scale;
    int i, ok;
    sp_trim(&p);
    if (in->structure == 0) {
        f = out->d_rho;
    } else {
        f.n = 2;
        f.c[0] = 1.0;
        f.c[1] = out->q.c[out->q.n - 1] / out->q.c[0];
    }
    sp_trim(&f);
    if (f.n != p.n) {
        snprintf(msg, size, "anti-windup polynomial must have degree %d", p.n - 1);
        return 0;
    }
    scale = p.c[0] / f.c[0];
    sp_scale(&f, &f, scale);
    ok = hurwitz(&f);
    if (ok < 0) {
        return no_roots(msg, size);
    }
    if (!ok) {
        return refuse(msg, size, "anti-windup polynomial must be Hurwitz");
    }
    out->f = f;
    nums[0] = out->n1;
    sp_scale(&nums[1], &out->q, -1.0);
    sp_add(&nums[2], &f, &p, -1.0);
    if (!sea_discretise(nums, 3, &f, in->Ts, in->method, &out->torque, msg, size)) {
        return 0;
    }
    if (out->torque.D[2] >= 1.0) {
        snprintf(msg, size, "anti-windup feedthrough %g >= 1: pick another f",
                 out->torque.D[2]);
        return 0;
    }
    for (i = 0; i < 3; i++) {
        if (!isfinite(out->torque.D[i])) {
            return refuse(msg, size, "the discretised torque loop is not finite");
        }
    }
    return 1;
}

/* ------------------------------------------------------------ impedance.compensator */
static int inverse_compensator(const SynthesisParams *in, Synthesis *out, char *msg, size_t size)
{
    Poly n1 = out->G1_num, d1 = out->G1_den, n2 = out->G2_num, d2 = out->G2_den, rest, diff, t,
         lp;
    double wc = 2.0 * SS_PI * in->compensator_cutoff_hz;
    SpComplex r[SP_MAX_COEF];
    int count, all_real, i;
    sp_trim(&n1);
    sp_trim(&d1);
    sp_trim(&n2);
    sp_trim(&d2);
    if (!sp_roots(&n1, r, &count, &all_real)) {
        return no_roots(msg, size);
    }
    for (i = 0; i < count; i++) {
        if (r[i].re >= 0.0) {
            return refuse(msg, size, "G1 has zeros in the closed right half plane: it cannot "
                          "be inverted");
        }
    }
    if (!divide_exact(&d2, &d1, &rest)) {
        if (!sp_mul(&n2, &n2, &d1)) {
            return too_long(msg, size);
        }
        rest = d2;
    }
    sp_add(&diff, &d1, &n1, -1.0);
    if (!pmul(&t, 2, &diff, &rest, NULL)) {
        return too_long(msg, size);
    }
    sp_scale(&t, &t, in->I_d);
    sp_add(&out->CL_num, &n2, &t, 1.0);
    lp.n = 3;
    lp.c[0] = 1.0 / (wc * wc);
    lp.c[1] = 2.0 / wc;
    lp.c[2] = 1.0;
    if (!pmul(&out->CL_den, 3, &rest, &n1, &lp)) {
        return too_long(msg, size);
    }
    sp_trim(&out->CL_num);
    sp_trim(&out->CL_den);
    if (out->CL_num.n > out->CL_den.n) {
        return refuse(msg, size, "the inverse compensator is improper even with the low-pass");
    }
    return 1;
}

static int block_finite(const DiscreteSS *b)
{
    int i, j;
    for (i = 0; i < b->n; i++) {
        for (j = 0; j < b->n; j++) {
            if (!isfinite(b->A[i][j])) {
                return 0;
            }
        }
        for (j = 0; j < b->n_in; j++) {
            if (!isfinite(b->B[i][j])) {
                return 0;
            }
        }
        if (!isfinite(b->C[i])) {
            return 0;
        }
    }
    for (j = 0; j < b->n_in; j++) {
        if (!isfinite(b->D[j])) {
            return 0;
        }
    }
    return 1;
}

/* ------------------------------------------------------------ discrete.check_sampled_loop */
/* discrete.SCHUR_SQUARINGS, SCHUR_GROWTH, SCHUR_DECAY */
#define SS_SCHUR_SQUARINGS 64
#define SS_SCHUR_GROWTH 1e150
#define SS_SCHUR_DECAY 1e-150

/* max |M| over the n x n matrix; NaN if an entry is NaN (np.max's answer). */
static double max_abs(int n, SlMatrix M)
{
    double m = 0.0;
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            if (isnan(M[i][j])) {
                return M[i][j];
            }
            m = fabs(M[i][j]) > m ? fabs(M[i][j]) : m;
        }
    }
    return m;
}

static void square(int n, SlMatrix M)
{
    SlMatrix T;
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            double sum = 0.0;
            for (k = 0; k < n; k++) {
                sum += M[i][k] * M[k][j];
            }
            T[i][j] = sum;
        }
    }
    memcpy(M, T, sizeof T);
}

/* discrete.is_schur_stable: A^(2^i) -> 0 by repeated squaring (M is overwritten). */
static int schur_stable(int n, SlMatrix M)
{
    int it;
    for (it = 0; it < SS_SCHUR_SQUARINGS; it++) {
        double m = max_abs(n, M);
        if (!(m <= SS_SCHUR_GROWTH)) {
            return 0;
        }
        if (m < SS_SCHUR_DECAY) {
            return 1;
        }
        square(n, M);
    }
    return 0;
}

/* discrete.sampled_loop's A: the plant ZOH-discretised, the controller [C1, -C2] by the
 * method, u = Cc xc + dr r + dy Cp xp. */
static int sampled_loop_matrix(const Synthesis *out, const SynthesisParams *in, SlMatrix A,
                               int *n, char *msg, size_t size)
{
    DiscreteSS P, K;
    Poly nums[2];
    int i, j, np_;
    nums[0] = out->n1;
    sp_scale(&nums[1], &out->q, -1.0);
    if (!sea_discretise(&out->b, 1, &out->a, in->Ts, 1, &P, msg, size)
        || !sea_discretise(nums, 2, &out->p, in->Ts, in->method, &K, msg, size)) {
        return 0;
    }
    np_ = P.n;
    *n = P.n + K.n;
    if (*n > SL_MAX) {
        return too_long(msg, size);
    }
    for (i = 0; i < *n; i++) {
        for (j = 0; j < *n; j++) {
            if (i < np_) {
                A[i][j] = j < np_ ? P.A[i][j] + K.D[1] * P.B[i][0] * P.C[j]
                                  : P.B[i][0] * K.C[j - np_];
            } else {
                A[i][j] = j < np_ ? K.B[i - np_][1] * P.C[j] : K.A[i - np_][j - np_];
            }
        }
    }
    return 1;
}

static int check_sampled_loop(const SynthesisParams *in, const Synthesis *out, char *msg,
                              size_t size)
{
    SlMatrix A;
    int n;
    if (!sampled_loop_matrix(out, in, A, &n, msg, size)) {
        return 0;
    }
    if (!schur_stable(n, A)) {
        snprintf(msg, size, "Ts: the %s loop sampled at Ts = %g s (%s) is unstable: the "
                 "discretised controller does not stabilise the sampled plant; shorten Ts or "
                 "detune the design", in->structure == 0 ? "2-DOF" : "PI", in->Ts,
                 in->method == 1 ? "zoh" : "tustin");
        return 0;
    }
    return 1;
}

/* synthesis.PADE_T_D_MIN and check_delay_order: the shortest delay each Pade order takes
 * [s] (index = order). Below it the approximant's poles (about 2N/T_d rad/s) are so far
 * from the plant's that the controller blocks' canonical realisations lose their accuracy
 * in double precision (synthesis.py gives the measurements). */
static const double pade_t_d_min[SS_PADE_ORDER_MAX + 1] = {0.0, 0.0, 3e-6, 1e-4, 5e-4};

static int check_delay_order(const SynthesisParams *in, char *msg, size_t size)
{
    int lower = in->pade_order - 1;
    if (in->T_d == 0.0 || in->pade_order < 1 || in->pade_order > SS_PADE_ORDER_MAX
        || !(in->T_d < pade_t_d_min[in->pade_order])) {
        return 1;
    }
    while (lower > 1 && in->T_d < pade_t_d_min[lower]) {
        lower--;
    }
    snprintf(msg, size, "T_d: the %g s delay is too short for the order-%d Pade approximant "
             "(it needs T_d >= %g s: the controller cannot be realised accurately in double "
             "precision below); use pade_order <= %d, or T_d = 0", in->T_d, in->pade_order,
             pade_t_d_min[in->pade_order], lower);
    return 0;
}

int sea_synthesise(const SynthesisParams *in, Synthesis *out, char *msg, size_t size)
{
    Poly vnum, vden, a0, b0;
    memset(out, 0, sizeof *out);
    msg[0] = '\0';
    if (!check_delay_order(in, msg, size)) {
        return 0;
    }
    if (!plant(in, &a0, &b0, out)) {
        return too_long(msg, size);
    }
    if (!(in->structure == 0 ? design_two_dof(in, out, &a0, &b0, msg, size)
                             : design_pi(in, out, msg, size))) {
        return 0;
    }
    if (!check_sampled_loop(in, out, msg, size)) {
        return 0;
    }
    if (!torque_loop(in, out, msg, size)) {
        return 0;
    }
    if (in->compensator_kind == 0) {
        out->CL_num = out->G2_num;
        out->CL_den = out->G2_den;
    } else if (!inverse_compensator(in, out, msg, size)) {
        return 0;
    }
    if (!sea_discretise(&out->CL_num, 1, &out->CL_den, in->Ts, in->method, &out->compensator,
                        msg, size)) {
        return 0;
    }
    vnum.n = 2;
    vnum.c[0] = 1.0;
    vnum.c[1] = 0.0;
    vden.n = 2;
    vden.c[0] = in->T_f;
    vden.c[1] = 1.0;
    if (!sea_discretise(&vnum, 1, &vden, in->Ts, in->method, &out->velocity, msg, size)) {
        return 0;
    }
    if (!block_finite(&out->torque) || !block_finite(&out->compensator)
        || !block_finite(&out->velocity)) {
        return refuse(msg, size, "the discretised design is not finite (a parameter far "
                      "outside its physical range)");
    }
    return 1;
}
