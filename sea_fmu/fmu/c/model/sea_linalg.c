/*
 * sea_linalg.c - LU solve and the matrix exponential (see sea_linalg.h).
 */
#include <math.h>
#include <string.h>

#include "sea_linalg.h"

int sl_solve(int n, SlMatrix A, SlMatrix B, int m)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        int piv = k;
        double big = fabs(A[k][k]);
        for (i = k + 1; i < n; i++) {
            if (fabs(A[i][k]) > big) {
                big = fabs(A[i][k]);
                piv = i;
            }
        }
        if (big == 0.0) {
            return 0;
        }
        if (piv != k) {
            for (j = 0; j < n; j++) {
                double t = A[k][j];
                A[k][j] = A[piv][j];
                A[piv][j] = t;
            }
            for (j = 0; j < m; j++) {
                double t = B[k][j];
                B[k][j] = B[piv][j];
                B[piv][j] = t;
            }
        }
        for (i = k + 1; i < n; i++) {
            double l = A[i][k] / A[k][k];
            A[i][k] = l;
            for (j = k + 1; j < n; j++) {
                A[i][j] -= l * A[k][j];
            }
            for (j = 0; j < m; j++) {
                B[i][j] -= l * B[k][j];
            }
        }
    }
    for (k = n - 1; k >= 0; k--) {
        for (j = 0; j < m; j++) {
            double acc = B[k][j];
            for (i = k + 1; i < n; i++) {
                acc -= A[k][i] * B[i][j];
            }
            B[k][j] = acc / A[k][k];
        }
    }
    return 1;
}

static void matmul(int n, SlMatrix X, SlMatrix Y, SlMatrix Z)
{
    int i, j, k;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            double acc = 0.0;
            for (k = 0; k < n; k++) {
                acc += X[i][k] * Y[k][j];
            }
            Z[i][j] = acc;
        }
    }
}

/* max over rows of (|A|^k 1) after `spins` more products with |A| (v holds |A|^j 1). */
static double spin(int n, SlMatrix absA, double *v, int spins)
{
    double w[SL_MAX], big = 0.0;
    int i, j, k;
    for (k = 0; k < spins; k++) {
        for (i = 0; i < n; i++) {
            double acc = 0.0;
            for (j = 0; j < n; j++) {
                acc += absA[i][j] * v[j];
            }
            w[i] = acc;
        }
        memcpy(v, w, sizeof(double) * (size_t)n);
    }
    for (i = 0; i < n; i++) {
        big = v[i] > big ? v[i] : big;
    }
    return big;
}

static double norm1(int n, SlMatrix X)
{
    double norm = 0.0;
    int i, j;
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) {
            col += fabs(X[i][j]);
        }
        norm = col > norm ? col : norm;
    }
    return norm;
}

/* ell(A, m) of Al-Mohy & Higham (2009): extra scalings against rounding in the Pade
 * approximant of degree m, from the norm of |A|^(2m+1). */
static int ell(double power_norm, double normA, double coeff, int m)
{
    double x;
    if (!(normA > 0.0) || !(power_norm > 0.0)) {
        return 0;
    }
    x = ceil(log2(power_norm / normA / coeff) / (double)(2 * m));
    return x > 0.0 ? (int)x : 0;
}

/* Pade coefficients b_0 .. b_m of the degrees 3, 5, 7, 9, 13 */
static const double PADE_B3[4] = {120.0, 60.0, 12.0, 1.0};
static const double PADE_B5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
static const double PADE_B7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                                  56.0, 1.0};
static const double PADE_B9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                   30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
static const double PADE_B13[14] = {
    64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
    129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
    40840800.0, 960960.0, 16380.0, 182.0, 1.0};
/* theta_m: largest norm for which degree m is accurate to unit roundoff */
static const double PADE_THETA[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                     9.504178996162932e-1, 2.097847961257068e0, 4.25};
/* |c_(2m+1)| / u constants of the backward-error bound (ell) */
static const double PADE_COEFF[5] = {1.1191048088221578e-11, 1.1167770708198077e-06,
                                     4.9826124310493469e-01, 6.5662862500000000e+05,
                                     1.2573361865339437e+19};

/* What sl_expm works out about A before the Pade approximant: |A| and |A|^k 1 (for the
 * ell bounds), the even powers of A, and the norms that choose the degree. */
typedef struct {
    SlMatrix absA, A2, A4, A6, A8;
    double v[SL_MAX]; /* |A|^k 1, k raised by each spin */
    double normA, d6, d8;
} Expm;

/* |A| and v = 1; 0 if A is not finite. */
static int expm_abs(int n, SlMatrix A, Expm *x)
{
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            if (!isfinite(A[i][j])) {
                return 0;
            }
            x->absA[i][j] = fabs(A[i][j]);
        }
        x->v[i] = 1.0;
    }
    return 1;
}

/* Degree 13: the scaling s (A / 2^s; A, A2, A4, A6 scaled in place) from the norms and
 * ell of the scaled matrix. */
static int expm_scaling(int n, SlMatrix A, Expm *x, double eta2)
{
    SlMatrix A10;
    double d10, eta3, eta4, scale, temp, e;
    int i, j, s;
    matmul(n, x->A6, x->A4, A10);
    d10 = pow(norm1(n, A10), 0.1);
    eta3 = x->d8 > d10 ? x->d8 : d10;
    eta4 = eta2 < eta3 ? eta2 : eta3;
    e = ceil(log2(eta4 / PADE_THETA[4]));
    s = e > 0.0 ? (int)e : 0;
    if (s) {  /* ell of the scaled matrix: |A / 2^s|^27 */
        scale = ldexp(1.0, -s);
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                x->absA[i][j] *= scale;
            }
            x->v[i] *= ldexp(1.0, -19 * s);
        }
        x->normA *= scale;
    }
    temp = spin(n, x->absA, x->v, 8);
    s += ell(temp, x->normA, PADE_COEFF[4], 13);
    if (s) {
        double s0 = ldexp(1.0, -s), s1 = ldexp(1.0, -2 * s), s2 = ldexp(1.0, -4 * s),
               s3 = ldexp(1.0, -6 * s);
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                A[i][j] *= s0;
                x->A2[i][j] *= s1;
                x->A4[i][j] *= s2;
                x->A6[i][j] *= s3;
            }
        }
    }
    return s;
}

/* After `spins` more products of v with |A|: whether degree 2 k + 3 (k = 0 .. 3) is
 * accurate for the norm estimate eta with no extra scaling against rounding. */
static int degree_fits(int n, Expm *x, int spins, double eta, int k)
{
    double temp = spin(n, x->absA, x->v, spins);
    return eta < PADE_THETA[k] && ell(temp, x->normA, PADE_COEFF[k], 2 * k + 3) == 0;
}

/* The Pade degree m (3, 5, 7, 9 or 13) of Al-Mohy & Higham and, for 13, the scaling s;
 * computes the powers of A the degree needs. */
static int expm_degree(int n, SlMatrix A, Expm *x, int *s)
{
    double d4, eta1, eta2;
    x->normA = spin(n, x->absA, x->v, 1);
    matmul(n, A, A, x->A2);
    matmul(n, x->A2, x->A2, x->A4);
    matmul(n, x->A4, x->A2, x->A6);
    d4 = pow(norm1(n, x->A4), 0.25);
    x->d6 = pow(norm1(n, x->A6), 1.0 / 6.0);
    eta1 = d4 > x->d6 ? d4 : x->d6;
    if (degree_fits(n, x, 6, eta1, 0)) {      /* |A|^7 */
        return 3;
    }
    if (degree_fits(n, x, 4, eta1, 1)) {      /* |A|^11 */
        return 5;
    }
    matmul(n, x->A4, x->A4, x->A8);
    x->d8 = pow(norm1(n, x->A8), 0.125);
    eta2 = x->d6 > x->d8 ? x->d6 : x->d8;
    if (degree_fits(n, x, 4, eta2, 2)) {      /* |A|^15 */
        return 7;
    }
    if (degree_fits(n, x, 4, eta2, 3)) {      /* |A|^19 */
        return 9;
    }
    *s = expm_scaling(n, A, x, eta2);
    return 13;
}

/* Degree 13: T (the odd part, to be multiplied by A) and V (the even part) of the Pade
 * numerator. */
static void pade13_parts(int n, Expm *x, SlMatrix T, SlMatrix V)
{
    const double *b = PADE_B13;
    SlMatrix W, U;
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            T[i][j] = b[13] * x->A6[i][j] + b[11] * x->A4[i][j] + b[9] * x->A2[i][j];
            W[i][j] = b[12] * x->A6[i][j] + b[10] * x->A4[i][j] + b[8] * x->A2[i][j];
        }
    }
    matmul(n, x->A6, T, U);
    matmul(n, x->A6, W, V);
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            double id = i == j ? 1.0 : 0.0;
            T[i][j] = U[i][j] + b[7] * x->A6[i][j] + b[5] * x->A4[i][j] + b[3] * x->A2[i][j]
                      + b[1] * id;
            V[i][j] += b[6] * x->A6[i][j] + b[4] * x->A4[i][j] + b[2] * x->A2[i][j] + b[0] * id;
        }
    }
}

/* Degrees 3 to 9: T (the odd part, to be multiplied by A) and V (the even part). */
static void pade_low_parts(int n, int m, Expm *x, SlMatrix T, SlMatrix V)
{
    const double *b = m == 3 ? PADE_B3 : m == 5 ? PADE_B5 : m == 7 ? PADE_B7 : PADE_B9;
    int i, j;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            double id = i == j ? 1.0 : 0.0;
            double odd = b[1] * id + b[3] * x->A2[i][j];
            double even = b[0] * id + b[2] * x->A2[i][j];
            if (m >= 5) {
                odd += b[5] * x->A4[i][j];
                even += b[4] * x->A4[i][j];
            }
            if (m >= 7) {
                odd += b[7] * x->A6[i][j];
                even += b[6] * x->A6[i][j];
            }
            if (m >= 9) {
                odd += b[9] * x->A8[i][j];
                even += b[8] * x->A8[i][j];
            }
            T[i][j] = odd;
            V[i][j] = even;
        }
    }
}

/* E = ((V - U)^-1 (V + U))^(2^s) with U = A T; 0 if V - U is singular. */
static int pade_solve(int n, SlMatrix A, SlMatrix T, SlMatrix V, int s, SlMatrix E)
{
    SlMatrix U, W;
    int i, j;
    matmul(n, A, T, U);
    /* (V - U) X = (V + U) */
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            T[i][j] = V[i][j] - U[i][j];
            W[i][j] = V[i][j] + U[i][j];
        }
    }
    if (!sl_solve(n, T, W, n)) {
        return 0;
    }
    for (; s > 0; s--) {
        matmul(n, W, W, T);
        memcpy(W, T, sizeof(SlMatrix));
    }
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            E[i][j] = W[i][j];
        }
    }
    return 1;
}

int sl_expm(int n, SlMatrix A, SlMatrix E)
{
    Expm x;
    SlMatrix T, V;
    int m, s = 0;
    if (!expm_abs(n, A, &x)) {
        return 0;
    }
    m = expm_degree(n, A, &x, &s);
    /* U = A T (odd part), V = even part of the Pade numerator */
    if (m == 13) {
        pade13_parts(n, &x, T, V);
    } else {
        pade_low_parts(n, m, &x, T, V);
    }
    return pade_solve(n, A, T, V, s, E);
}
