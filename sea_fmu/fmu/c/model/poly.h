/*
 * poly.h - real polynomials and their roots, portable C99 + libm (no LAPACK).
 *
 * A Poly holds its coefficients highest power first, as numpy does (c[0] s^(n-1) +
 * ... + c[n-1]); the operations mirror the numpy functions sea_fmu/core/synthesis.py
 * uses (np.polymul, np.polyadd, np.polysub, np.polydiv, np.roots), so the C synthesis
 * takes the same steps as the Python one.
 *
 * Roots: eigenvalues of the companion matrix, as np.roots computes them, by
 * balancing (Parlett-Reinsch, powers of 2) and the Francis double-shift QR
 * iteration on the (already Hessenberg) matrix, then at most 8 Newton steps on
 * the polynomial itself per root, each kept only if it lowers |p(z)|. Complex roots
 * come out in exact conjugate pairs, real roots with an imaginary part of exactly 0.
 * Accuracy: every root is an exact root of a polynomial whose coefficients differ
 * from p's by about one rounding (component-wise backward error |p(z)| / sum |c_i|
 * |z|^i: at most 1.2e-16 measured on 2000 random polynomials of degree 1 to 14 with
 * roots over 7 decades, numpy's np.roots 1.6e-12 on the same; see
 * tests/fmu/test_native_synthesis.py); the error in the root itself is that times the
 * root's condition number (a root of multiplicity m: about eps^(1/m) relative, as for
 * any method in double precision).
 */
#ifndef SEA_POLY_H
#define SEA_POLY_H

#define SP_MAX_COEF 32  /* degree <= 31 */

typedef struct {
    int n;                   /* number of coefficients (degree + 1), >= 1 */
    double c[SP_MAX_COEF];   /* highest power first */
} Poly;

typedef struct {
    double re, im;
} SpComplex;

/* out = the coefficients c[0..n-1]; returns 0 if n is out of range. */
int sp_set(Poly *out, const double *c, int n);
/* Drop leading exact zeros (synthesis.trim with rtol 0); all zero gives [0]. */
void sp_trim(Poly *p);
/* Largest |coefficient|. */
double sp_maxabs(const Poly *p);
/* out = a * b (np.polymul); returns 0 if the degree would exceed SP_MAX_COEF - 1.
 * out may alias a or b. */
int sp_mul(Poly *out, const Poly *a, const Poly *b);
/* out = a + sign * b (np.polyadd / np.polysub: the shorter padded, nothing trimmed). */
void sp_add(Poly *out, const Poly *a, const Poly *b, double sign);
/* out = k * p. */
void sp_scale(Poly *out, const Poly *p, double k);
/* Coefficients of p(-s). */
void sp_mirror(Poly *out, const Poly *p);
/* np.polydiv(u, v): quotient and remainder (leading remainder terms within 1e-8 of
 * zero dropped, as numpy does). Returns 0 if v is zero or too long. */
int sp_div(Poly *q, Poly *r, const Poly *u, const Poly *v);
/* p(x) for real x and p(z) for complex z (Horner). */
double sp_eval(const Poly *p, double x);
SpComplex sp_ceval(const Poly *p, SpComplex z);
/* np.roots(p): *count roots (leading zeros stripped, trailing zeros give exact 0
 * roots). *all_real is 1 if every imaginary part is 0 (numpy then returns a real
 * array). Returns 0 if the QR iteration does not converge. */
int sp_roots(const Poly *p, SpComplex *roots, int *count, int *all_real);
/* The monic real polynomial with the given roots (conjugate pairs multiplied as
 * real quadratics). Returns 0 if there are too many or they are not in pairs. */
int sp_from_roots(Poly *out, const SpComplex *roots, int count);

/* Complex helpers. */
SpComplex sp_complex(double re, double im);
double sp_cabs(SpComplex z);
/* Principal square root (branch cut on the negative real axis, as numpy's). */
SpComplex sp_csqrt(SpComplex z);

#endif /* SEA_POLY_H */
