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

int sl_expm(int n, SlMatrix A, SlMatrix E)
{
    /* Pade coefficients b_0 .. b_m of the degrees 3, 5, 7, 9, 13 */
    static const double b3[4] = {120.0, 60.0, 12.0, 1.0};
    static const double b5[6] = {30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0};
    static const double b7[8] = {17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0,
                                 56.0, 1.0};
    static const double b9[10] = {17643225600.0, 8821612800.0, 2075673600.0, 302702400.0,
                                  30270240.0, 2162160.0, 110880.0, 3960.0, 90.0, 1.0};
    static const double b13[14] = {
        64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
        129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
        40840800.0, 960960.0, 16380.0, 182.0, 1.0};
    /* theta_m: largest norm for which degree m is accurate to unit roundoff */
    static const double theta[5] = {1.495585217958292e-2, 2.539398330063230e-1,
                                    9.504178996162932e-1, 2.097847961257068e0, 4.25};
    /* |c_(2m+1)| / u constants of the backward-error bound (ell) */
    static const double coeff[5] = {1.1191048088221578e-11, 1.1167770708198077e-06,
                                    4.9826124310493469e-01, 6.5662862500000000e+05,
                                    1.2573361865339437e+19};
    SlMatrix absA, A2, A4, A6, A8, U, V, T, W;
    double v[SL_MAX], normA, d4, d6, d8, d10, eta1, eta2, temp;
    const double *b;
    int i, j, m, s = 0;
    for (i = 0; i < n; i++) {
        for (j = 0; j < n; j++) {
            if (!isfinite(A[i][j])) {
                return 0;
            }
            absA[i][j] = fabs(A[i][j]);
        }
        v[i] = 1.0;
    }
    normA = spin(n, absA, v, 1);
    matmul(n, A, A, A2);
    matmul(n, A2, A2, A4);
    matmul(n, A4, A2, A6);
    d4 = pow(norm1(n, A4), 0.25);
    d6 = pow(norm1(n, A6), 1.0 / 6.0);
    eta1 = d4 > d6 ? d4 : d6;
    temp = spin(n, absA, v, 6);                     /* |A|^7 */
    if (eta1 < theta[0] && ell(temp, normA, coeff[0], 3) == 0) {
        m = 3;
    } else if ((temp = spin(n, absA, v, 4)),        /* |A|^11 */
               eta1 < theta[1] && ell(temp, normA, coeff[1], 5) == 0) {
        m = 5;
    } else {
        matmul(n, A4, A4, A8);
        d8 = pow(norm1(n, A8), 0.125);
        eta2 = d6 > d8 ? d6 : d8;
        temp = spin(n, absA, v, 4);                 /* |A|^15 */
        if (eta2 < theta[2] && ell(temp, normA, coeff[2], 7) == 0) {
            m = 7;
        } else if ((temp = spin(n, absA, v, 4)),    /* |A|^19 */
                   eta2 < theta[3] && ell(temp, normA, coeff[3], 9) == 0) {
            m = 9;
        } else {
            double eta3, eta4, scale, x;
            matmul(n, A6, A4, T);
            d10 = pow(norm1(n, T), 0.1);
            eta3 = d8 > d10 ? d8 : d10;
            eta4 = eta2 < eta3 ? eta2 : eta3;
            x = ceil(log2(eta4 / theta[4]));
            s = x > 0.0 ? (int)x : 0;
            if (s) {  /* ell of the scaled matrix: |A / 2^s|^27 */
                scale = ldexp(1.0, -s);
                for (i = 0; i < n; i++) {
                    for (j = 0; j < n; j++) {
                        absA[i][j] *= scale;
                    }
                    v[i] *= ldexp(1.0, -19 * s);
                }
                normA *= scale;
            }
            temp = spin(n, absA, v, 8);
            s += ell(temp, normA, coeff[4], 13);
            m = 13;
            if (s) {
                double s0 = ldexp(1.0, -s), s1 = ldexp(1.0, -2 * s), s2 = ldexp(1.0, -4 * s),
                       s3 = ldexp(1.0, -6 * s);
                for (i = 0; i < n; i++) {
                    for (j = 0; j < n; j++) {
                        A[i][j] *= s0;
                        A2[i][j] *= s1;
                        A4[i][j] *= s2;
                        A6[i][j] *= s3;
                    }
                }
            }
        }
    }
    /* U = A (odd part), V = even part of the Pade numerator */
    if (m == 13) {
        b = b13;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                T[i][j] = b[13] * A6[i][j] + b[11] * A4[i][j] + b[9] * A2[i][j];
                W[i][j] = b[12] * A6[i][j] + b[10] * A4[i][j] + b[8] * A2[i][j];
            }
        }
        matmul(n, A6, T, U);
        matmul(n, A6, W, V);
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                double id = i == j ? 1.0 : 0.0;
                T[i][j] = U[i][j] + b[7] * A6[i][j] + b[5] * A4[i][j] + b[3] * A2[i][j]
                          + b[1] * id;
                V[i][j] += b[6] * A6[i][j] + b[4] * A4[i][j] + b[2] * A2[i][j] + b[0] * id;
            }
        }
    } else {
        b = m == 3 ? b3 : m == 5 ? b5 : m == 7 ? b7 : b9;
        for (i = 0; i < n; i++) {
            for (j = 0; j < n; j++) {
                double id = i == j ? 1.0 : 0.0;
                double odd = b[1] * id + b[3] * A2[i][j];
                double even = b[0] * id + b[2] * A2[i][j];
                if (m >= 5) {
                    odd += b[5] * A4[i][j];
                    even += b[4] * A4[i][j];
                }
                if (m >= 7) {
                    odd += b[7] * A6[i][j];
                    even += b[6] * A6[i][j];
                }
                if (m >= 9) {
                    odd += b[9] * A8[i][j];
                    even += b[8] * A8[i][j];
                }
                T[i][j] = odd;
                V[i][j] = even;
            }
        }
    }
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
