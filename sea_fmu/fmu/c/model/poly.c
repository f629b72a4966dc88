/*
 * poly.c - real polynomials and their roots (see poly.h).
 */
#include <math.h>
#include <string.h>

#include "poly.h"

#define SP_MAX_DEG (SP_MAX_COEF - 1)

SpComplex sp_complex(double re, double im)
{
    SpComplex z;
    z.re = re;
    z.im = im;
    return z;
}

double sp_cabs(SpComplex z)
{
    return hypot(z.re, z.im);
}

SpComplex sp_csqrt(SpComplex z)
{
    double x = z.re, y = z.im, r, t;
    if (x == 0.0 && y == 0.0) {
        return sp_complex(0.0, y);
    }
    r = hypot(x, y);
    if (x >= 0.0) {
        t = sqrt(0.5 * (r + x));
        return sp_complex(t, y / (2.0 * t));
    }
    t = sqrt(0.5 * (r - x));
    return sp_complex(fabs(y) / (2.0 * t), copysign(t, y));
}

static SpComplex cmul(SpComplex a, SpComplex b)
{
    return sp_complex(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re);
}

static SpComplex cdiv(SpComplex a, SpComplex b)
{
    /* Smith's algorithm */
    double r, d;
    if (fabs(b.re) >= fabs(b.im)) {
        r = b.im / b.re;
        d = b.re + b.im * r;
        return sp_complex((a.re + a.im * r) / d, (a.im - a.re * r) / d);
    }
    r = b.re / b.im;
    d = b.re * r + b.im;
    return sp_complex((a.re * r + a.im) / d, (a.im * r - a.re) / d);
}

int sp_set(Poly *out, const double *c, int n)
{
    if (n < 1 || n > SP_MAX_COEF) {
        return 0;
    }
    out->n = n;
    memmove(out->c, c, sizeof(double) * (size_t)n);
    return 1;
}

void sp_trim(Poly *p)
{
    int first = 0;
    while (first < p->n && p->c[first] == 0.0) {
        first++;
    }
    if (first == p->n) {
        p->n = 1;
        p->c[0] = 0.0;
        return;
    }
    if (first > 0) {
        memmove(p->c, p->c + first, sizeof(double) * (size_t)(p->n - first));
        p->n -= first;
    }
}

double sp_maxabs(const Poly *p)
{
    double m = 0.0;
    int i;
    for (i = 0; i < p->n; i++) {
        if (fabs(p->c[i]) > m) {
            m = fabs(p->c[i]);
        }
    }
    return m;
}

int sp_mul(Poly *out, const Poly *a, const Poly *b)
{
    double r[SP_MAX_COEF];
    int n = a->n + b->n - 1, i, j;
    if (n > SP_MAX_COEF) {
        return 0;
    }
    for (i = 0; i < n; i++) {
        r[i] = 0.0;
    }
    for (i = 0; i < a->n; i++) {
        for (j = 0; j < b->n; j++) {
            r[i + j] += a->c[i] * b->c[j];
        }
    }
    out->n = n;
    memcpy(out->c, r, sizeof(double) * (size_t)n);
    return 1;
}

void sp_add(Poly *out, const Poly *a, const Poly *b, double sign)
{
    double r[SP_MAX_COEF];
    int n = a->n > b->n ? a->n : b->n, i, da = n - a->n, db = n - b->n;
    for (i = 0; i < n; i++) {
        double x = i >= da ? a->c[i - da] : 0.0;
        double y = i >= db ? b->c[i - db] : 0.0;
        r[i] = sign > 0.0 ? x + y : x - y;
    }
    out->n = n;
    memcpy(out->c, r, sizeof(double) * (size_t)n);
}

void sp_scale(Poly *out, const Poly *p, double k)
{
    int i;
    out->n = p->n;
    for (i = 0; i < p->n; i++) {
        out->c[i] = p->c[i] * k;
    }
}

void sp_mirror(Poly *out, const Poly *p)
{
    int i, deg = p->n - 1;
    out->n = p->n;
    for (i = 0; i < p->n; i++) {
        out->c[i] = ((deg - i) % 2) ? -p->c[i] : p->c[i];
    }
}

int sp_div(Poly *q, Poly *r, const Poly *u, const Poly *v)
{
    double scale, rr[SP_MAX_COEF], qq[SP_MAX_COEF];
    int m = u->n - 1, n = v->n - 1, k, j, nq = m - n + 1 > 1 ? m - n + 1 : 1, first, nr;
    if (v->c[0] == 0.0 || u->n > SP_MAX_COEF || v->n > SP_MAX_COEF) {
        return 0;
    }
    scale = 1.0 / v->c[0];
    memcpy(rr, u->c, sizeof(double) * (size_t)u->n);
    for (k = 0; k < nq; k++) {
        qq[k] = 0.0;
    }
    for (k = 0; k < m - n + 1; k++) {
        double d = scale * rr[k];
        qq[k] = d;
        for (j = 0; j <= n; j++) {
            rr[k + j] -= d * v->c[j];
        }
    }
    first = 0;
    nr = u->n;
    while (nr - first > 1 && fabs(rr[first]) <= 1e-8) {  /* np.allclose(r[0], 0) */
        first++;
    }
    q->n = nq;
    memcpy(q->c, qq, sizeof(double) * (size_t)nq);
    r->n = nr - first;
    memmove(r->c, rr + first, sizeof(double) * (size_t)(nr - first));
    return 1;
}

double sp_eval(const Poly *p, double x)
{
    double y = 0.0;
    int i;
    for (i = 0; i < p->n; i++) {
        y = y * x + p->c[i];
    }
    return y;
}

SpComplex sp_ceval(const Poly *p, SpComplex z)
{
    SpComplex y = sp_complex(0.0, 0.0);
    int i;
    for (i = 0; i < p->n; i++) {
        y = cmul(y, z);
        y.re += p->c[i];
    }
    return y;
}

/* ------------------------------------------------------------------ eigenvalues */
/* Parlett-Reinsch balancing by powers of 2 (a is n x n, row-major, stride SP_MAX_COEF). */
static void balance(double a[][SP_MAX_COEF], int n)
{
    const double radix = 2.0, sqrdx = 4.0;
    int done = 0, i, j, sweeps = 0;
    while (!done && sweeps++ < 100) {
        done = 1;
        for (i = 0; i < n; i++) {
            double r = 0.0, c = 0.0, f = 1.0, g, s;
            for (j = 0; j < n; j++) {
                if (j != i) {
                    c += fabs(a[j][i]);
                    r += fabs(a[i][j]);
                }
            }
            if (c == 0.0 || r == 0.0 || !isfinite(c) || !isfinite(r)) {
                continue;  /* (a non-finite matrix fails in hqr) */
            }
            g = r / radix;
            s = c + r;
            while (c < g) {
                f *= radix;
                c *= sqrdx;
            }
            g = r * radix;
            while (c > g) {
                f /= radix;
                c /= sqrdx;
            }
            if ((c + r) / f < 0.95 * s) {
                done = 0;
                g = 1.0 / f;
                for (j = 0; j < n; j++) {
                    a[i][j] *= g;
                }
                for (j = 0; j < n; j++) {
                    a[j][i] *= f;
                }
            }
        }
    }
}

static double sign_of(double a, double b)
{
    return b >= 0.0 ? fabs(a) : -fabs(a);
}

/* The sum of |a_ij| over the Hessenberg part of a (hqr's scale of "negligible"). */
static double hessenberg_norm(double a[][SP_MAX_COEF], int n)
{
    double anorm = 0.0;
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = (i > 0 ? i - 1 : 0); j < n; j++) {
            anorm += fabs(a[i][j]);
        }
    }
    return anorm;
}

/* The row l <= nn where the active block starts: the lowest negligible subdiagonal
 * element a[l][l-1] at or above nn (set to 0), or 0. */
static int small_subdiagonal(double a[][SP_MAX_COEF], int nn, double anorm)
{
    double s;
    int l;
    for (l = nn; l >= 1; l--) {
        s = fabs(a[l - 1][l - 1]) + fabs(a[l][l]);
        if (s == 0.0) {
            s = anorm;
        }
        if (fabs(a[l][l - 1]) + s == s) {
            a[l][l - 1] = 0.0;
            break;
        }
    }
    return l;
}

/* The two eigenvalues of the trailing 2 x 2 block at rows nn-1, nn (shifted back by t):
 * a real pair or a complex-conjugate pair. */
static void two_roots(double a[][SP_MAX_COEF], int nn, double t, double *wr, double *wi)
{
    double x = a[nn][nn], y = a[nn - 1][nn - 1], w = a[nn][nn - 1] * a[nn - 1][nn];
    double p = 0.5 * (y - x), q = p * p + w, z = sqrt(fabs(q));
    x += t;
    if (q >= 0.0) {
        z = p + sign_of(z, p);
        wr[nn - 1] = wr[nn] = x + z;
        if (z != 0.0) {
            wr[nn] = x - w / z;
        }
        wi[nn - 1] = wi[nn] = 0.0;
    } else {
        wr[nn - 1] = wr[nn] = x + p;
        wi[nn - 1] = -z;
        wi[nn] = z;
    }
}

/* The ad hoc shift of iterations 10, 20 and 40: shift a by x (accumulated in t), new
 * shifts x, y and w from the trailing subdiagonal. */
static void exceptional_shift(double a[][SP_MAX_COEF], int nn, double *t, double *x, double *y,
                              double *w)
{
    double s;
    int i;
    *t += *x;
    for (i = 0; i <= nn; i++) {
        a[i][i] -= *x;
    }
    s = fabs(a[nn][nn - 1]) + fabs(a[nn - 1][nn - 2]);
    *y = *x = 0.75 * s;
    *w = -0.4375 * s * s;
}

/* The row m >= l where the double-shift sweep starts (two consecutive small subdiagonal
 * elements), with the first column of the shifted matrix, scaled, in pqr. */
static int sweep_start(double a[][SP_MAX_COEF], int nn, int l, double x, double y, double w,
                       double *pqr)
{
    double z, r = 0.0, s, p = 0.0, q = 0.0, u, v;
    int m;
    for (m = nn - 2; m >= l; m--) {
        z = a[m][m];
        r = x - z;
        s = y - z;
        p = (r * s - w) / a[m + 1][m] + a[m][m + 1];
        q = a[m + 1][m + 1] - z - r - s;
        r = a[m + 2][m + 1];
        s = fabs(p) + fabs(q) + fabs(r);
        p /= s;
        q /= s;
        r /= s;
        if (m == l) {
            break;
        }
        u = fabs(a[m][m - 1]) * (fabs(q) + fabs(r));
        v = fabs(p) * (fabs(a[m - 1][m - 1]) + fabs(z) + fabs(a[m + 1][m + 1]));
        if (u + v == v) {
            break;
        }
    }
    pqr[0] = p;
    pqr[1] = q;
    pqr[2] = r;
    return m;
}

/* Apply the Householder reflector of step k (x, y, z; q, r) to the rows k.. and the
 * columns l.. of a. */
static void apply_reflector(double a[][SP_MAX_COEF], int nn, int l, int k, const double *xyz,
                            double q, double r)
{
    double p, x = xyz[0], y = xyz[1], z = xyz[2];
    int i, j, mmin;
    for (j = k; j <= nn; j++) {
        p = a[k][j] + q * a[k + 1][j];
        if (k != nn - 1) {
            p += r * a[k + 2][j];
            a[k + 2][j] -= p * z;
        }
        a[k + 1][j] -= p * y;
        a[k][j] -= p * x;
    }
    mmin = nn < k + 3 ? nn : k + 3;
    for (i = l; i <= mmin; i++) {
        p = x * a[i][k] + y * a[i][k + 1];
        if (k != nn - 1) {
            p += z * a[i][k + 2];
            a[i][k + 2] -= p * r;
        }
        a[i][k + 1] -= p * q;
        a[i][k] -= p;
    }
}

/* One Francis double-shift QR sweep over rows m..nn of the block l..nn, from the first
 * column p, q, r (pqr) that sweep_start found. */
static void francis_sweep(double a[][SP_MAX_COEF], int nn, int l, int m, const double *pqr)
{
    double p = pqr[0], q = pqr[1], r = pqr[2], s, x = 0.0, xyz[3];
    int i, k;
    for (i = m + 2; i <= nn; i++) {
        a[i][i - 2] = 0.0;
        if (i != m + 2) {
            a[i][i - 3] = 0.0;
        }
    }
    for (k = m; k <= nn - 1; k++) {
        if (k != m) {
            p = a[k][k - 1];
            q = a[k + 1][k - 1];
            r = 0.0;
            if (k != nn - 1) {
                r = a[k + 2][k - 1];
            }
            if ((x = fabs(p) + fabs(q) + fabs(r)) != 0.0) {
                p /= x;
                q /= x;
                r /= x;
            }
        }
        if ((s = sign_of(sqrt(p * p + q * q + r * r), p)) != 0.0) {
            if (k == m) {
                if (l != m) {
                    a[k][k - 1] = -a[k][k - 1];
                }
            } else {
                a[k][k - 1] = -s * x;
            }
            p += s;
            xyz[0] = p / s;
            xyz[1] = q / s;
            xyz[2] = r / s;
            q /= p;
            r /= p;
            apply_reflector(a, nn, l, k, xyz, q, r);
        }
    }
}

/* Eigenvalues of the upper Hessenberg matrix a (0-based, n x n, destroyed) by the
 * Francis double-shift QR iteration (EISPACK hqr). Returns 0 on no convergence. */
static int hqr(double a[][SP_MAX_COEF], int n, double *wr, double *wi)
{
    int nn, m, l, its;
    double x, y, w, t, pqr[3], anorm = hessenberg_norm(a, n);
    nn = n - 1;
    t = 0.0;
    while (nn >= 0) {
        its = 0;
        do {
            l = small_subdiagonal(a, nn, anorm);
            x = a[nn][nn];
            if (l == nn) {          /* one root found */
                wr[nn] = x + t;
                wi[nn] = 0.0;
                nn--;
            } else if (l == nn - 1) {  /* two roots found */
                two_roots(a, nn, t, wr, wi);
                nn -= 2;
            } else {
                if (its == 60) {
                    return 0;
                }
                y = a[nn - 1][nn - 1];
                w = a[nn][nn - 1] * a[nn - 1][nn];
                if (its == 10 || its == 20 || its == 40) {
                    exceptional_shift(a, nn, &t, &x, &y, &w);
                }
                ++its;
                m = sweep_start(a, nn, l, x, y, w, pqr);
                francis_sweep(a, nn, l, m, pqr);
            }
        } while (l < nn - 1);
    }
    return 1;
}

/* Newton steps on p at z, each kept only if it lowers |p(z)|. */
static SpComplex polish(const Poly *p, const Poly *dp, SpComplex z)
{
    SpComplex fz = sp_ceval(p, z);
    double best = sp_cabs(fz);
    int it;
    for (it = 0; it < 8 && best > 0.0; it++) {
        SpComplex d = sp_ceval(dp, z), next, fn;
        double size;
        if (d.re == 0.0 && d.im == 0.0) {
            break;
        }
        next = cdiv(fz, d);
        next = sp_complex(z.re - next.re, z.im - next.im);
        fn = sp_ceval(p, next);
        size = sp_cabs(fn);
        if (!(size < best)) {
            break;
        }
        z = next;
        fz = fn;
        best = size;
    }
    return z;
}

/* The eigenvalues wr + i wi of the companion matrix of p (degree n > 0), balanced; 0 on
 * no convergence. */
static int companion_eigenvalues(const Poly *p, int n, double *wr, double *wi)
{
    double m[SP_MAX_COEF][SP_MAX_COEF];
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            m[i][j] = 0.0;
        }
    }
    for (j = 0; j < n; j++) {
        m[0][j] = -p->c[j + 1] / p->c[0];
    }
    for (i = 1; i < n; i++) {
        m[i][i - 1] = 1.0;
    }
    balance(m, n);
    return hqr(m, n, wr, wi);
}

/* The eigenvalues polished as roots of p (derivative dp): a real one stays real (and
 * unpolished if polishing made |p| worse), one in the upper half plane stays there; the
 * lower half plane is left for conjugate_roots. */
static void polish_roots(const Poly *p, const Poly *dp, int n, const double *wr,
                         const double *wi, SpComplex *roots)
{
    int i;
    for (i = 0; i < n; i++) {
        if (wi[i] == 0.0) {
            /* a real root stays real */
            SpComplex z = polish(p, dp, sp_complex(wr[i], 0.0));
            roots[i] = sp_complex(z.re, 0.0);
            if (fabs(sp_eval(p, z.re)) > fabs(sp_eval(p, wr[i]))) {
                roots[i].re = wr[i];
            }
        } else if (wi[i] > 0.0) {
            SpComplex z = polish(p, dp, sp_complex(wr[i], wi[i]));
            if (!(z.im > 0.0)) {
                z = sp_complex(wr[i], wi[i]);
            }
            roots[i] = z;
        } else {
            roots[i] = sp_complex(0.0, 0.0);  /* the conjugate, filled below */
        }
    }
}

/* The index of the eigenvalue with imaginary part -wi[i] nearest to wr[i]; -1 if none. */
static int conjugate_partner(int n, const double *wr, const double *wi, int i)
{
    int k, pick = -1;
    double best = HUGE_VAL;
    for (k = 0; k < n; k++) {
        if (wi[k] == -wi[i] && fabs(wr[k] - wr[i]) < best) {
            best = fabs(wr[k] - wr[i]);
            pick = k;
        }
    }
    return pick;
}

/* The lower-half-plane roots as the exact conjugates of their polished partners; 1 if
 * every root is real. */
static int conjugate_roots(int n, const double *wr, const double *wi, SpComplex *roots)
{
    int i, all_real = 1;
    for (i = 0; i < n; i++) {  /* conjugates of the polished roots, exactly */
        if (wi[i] < 0.0) {
            int pick = conjugate_partner(n, wr, wi, i);
            roots[i] = pick >= 0 ? sp_complex(roots[pick].re, -roots[pick].im)
                                 : sp_complex(wr[i], wi[i]);
        }
        if (roots[i].im != 0.0) {
            all_real = 0;
        }
    }
    return all_real;
}

/* The n roots of p (degree n > 0) from its companion matrix, polished; 0 on no
 * convergence. */
static int nonzero_roots(const Poly *p, int n, SpComplex *roots, int *all_real)
{
    double wr[SP_MAX_COEF], wi[SP_MAX_COEF];
    Poly dp;
    int i;
    if (!companion_eigenvalues(p, n, wr, wi)) {
        return 0;
    }
    dp.n = n;
    for (i = 0; i < n; i++) {
        dp.c[i] = p->c[i] * (double)(n - i);
    }
    polish_roots(p, &dp, n, wr, wi, roots);
    *all_real = conjugate_roots(n, wr, wi, roots);
    return 1;
}

int sp_roots(const Poly *poly, SpComplex *roots, int *count, int *all_real)
{
    Poly p;
    int first = 0, last = poly->n - 1, n, i, trailing;
    *count = 0;
    *all_real = 1;
    while (first < poly->n && poly->c[first] == 0.0) {
        first++;
    }
    if (first == poly->n) {
        return 1;  /* np.roots of zeros: no roots */
    }
    while (poly->c[last] == 0.0) {
        last--;
    }
    trailing = poly->n - 1 - last;
    p.n = last - first + 1;
    memcpy(p.c, poly->c + first, sizeof(double) * (size_t)p.n);
    n = p.n - 1;  /* roots from the companion matrix */
    if (n > 0 && !nonzero_roots(&p, n, roots, all_real)) {
        return 0;
    }
    for (i = 0; i < trailing; i++) {
        roots[n + i] = sp_complex(0.0, 0.0);
    }
    *count = n + trailing;
    return 1;
}

int sp_from_roots(Poly *out, const SpComplex *roots, int count)
{
    Poly f;
    int i, used[SP_MAX_COEF];
    if (count > SP_MAX_DEG) {
        return 0;
    }
    out->n = 1;
    out->c[0] = 1.0;
    for (i = 0; i < count; i++) {
        used[i] = 0;
    }
    for (i = 0; i < count; i++) {
        if (used[i]) {
            continue;
        }
        used[i] = 1;
        if (roots[i].im == 0.0) {
            f.n = 2;
            f.c[0] = 1.0;
            f.c[1] = -roots[i].re;
        } else {
            int k, pick = -1;
            for (k = i + 1; k < count; k++) {
                if (!used[k] && roots[k].re == roots[i].re && roots[k].im == -roots[i].im) {
                    pick = k;
                    break;
                }
            }
            if (pick < 0) {
                return 0;
            }
            used[pick] = 1;
            f.n = 3;
            f.c[0] = 1.0;
            f.c[1] = -2.0 * roots[i].re;
            f.c[2] = roots[i].re * roots[i].re + roots[i].im * roots[i].im;
        }
        sp_mul(out, out, &f);
    }
    return 1;
}
