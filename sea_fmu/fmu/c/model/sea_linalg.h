/*
 * sea_linalg.h - the dense linear algebra the synthesis needs, portable C99 + libm.
 *
 * Matrices are row-major double arrays with leading dimension SL_MAX.
 */
#ifndef SEA_LINALG_H
#define SEA_LINALG_H

#define SL_MAX 24

typedef double SlMatrix[SL_MAX][SL_MAX];

/* Solve A X = B for X (A n x n, B n x m, both overwritten: B holds X) by LU with
 * partial pivoting (the algorithm of LAPACK dgesv). Returns 0 if A is singular
 * (an exactly zero pivot). */
int sl_solve(int n, SlMatrix A, SlMatrix B, int m);

/* E = exp(A) (n x n, A is overwritten) by scaling and squaring with a Pade
 * approximant of degree 3, 5, 7, 9 or 13 chosen as in Al-Mohy & Higham, "A new
 * scaling and squaring algorithm for the matrix exponential" (2009), the algorithm
 * scipy.linalg.expm implements, so the two pick the same degree and scaling. Returns
 * 0 if A is not finite or the Pade denominator is singular. */
int sl_expm(int n, SlMatrix A, SlMatrix E);

#endif /* SEA_LINALG_H */
