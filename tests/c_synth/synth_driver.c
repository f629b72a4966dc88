/*
 * synth_driver.c - a command-line driver of the native controller synthesis
 * (sea_fmu/fmu/c/model/sea_synthesis.c, poly.c, sea_linalg.c) for the tests.
 *
 * Reads one request per line from stdin, writes the answer as lines of text
 * (numbers with 17 significant digits) ending with a line "end":
 *
 *   roots N c0 .. c(N-1)                   -> "roots COUNT ALL_REAL re im re im ..."
 *   spectral N c0 .. c(N-1)                -> "d N d0 .." or "error MESSAGE"
 *   h2 NA a.. NB b.. rho lam k             -> polys d_rho d_lk p q n1 c, or "error ..."
 *   synth J_A b_f K_s K_pv K_iv omega_max rho lam k Kp Ki Ts T_f cutoff_hz I_d T_d
 *         structure compensator_kind method pade_order
 *                                          -> every poly and block, or "error ..."
 *   bench REPS <the synth arguments>       -> "seconds_per_synthesis S"
 *
 * A poly is printed "name N c0 .. c(N-1)", a block "name n n_in" then rows "A ..",
 * "B ..", "C ..", "D ..".
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sea_synthesis.h"

static int read_poly(Poly *p)
{
    int n, i;
    if (scanf("%d", &n) != 1 || n < 1 || n > SP_MAX_COEF) {
        return 0;
    }
    p->n = n;
    for (i = 0; i < n; i++) {
        if (scanf("%lf", &p->c[i]) != 1) {
            return 0;
        }
    }
    return 1;
}

static void print_poly(const char *name, const Poly *p)
{
    int i;
    printf("%s %d", name, p->n);
    for (i = 0; i < p->n; i++) {
        printf(" %.17g", p->c[i]);
    }
    printf("\n");
}

static void print_block(const char *name, const DiscreteSS *b)
{
    int i, j;
    printf("%s %d %d\nA", name, b->n, b->n_in);
    for (i = 0; i < b->n; i++) {
        for (j = 0; j < b->n; j++) {
            printf(" %.17g", b->A[i][j]);
        }
    }
    printf("\nB");
    for (i = 0; i < b->n; i++) {
        for (j = 0; j < b->n_in; j++) {
            printf(" %.17g", b->B[i][j]);
        }
    }
    printf("\nC");
    for (i = 0; i < b->n; i++) {
        printf(" %.17g", b->C[i]);
    }
    printf("\nD");
    for (j = 0; j < b->n_in; j++) {
        printf(" %.17g", b->D[j]);
    }
    printf("\n");
}

static int read_params(SynthesisParams *in)
{
    double *d[16];
    int i;
    d[0] = &in->J_A; d[1] = &in->b_f; d[2] = &in->K_s; d[3] = &in->K_pv; d[4] = &in->K_iv;
    d[5] = &in->omega_max; d[6] = &in->rho; d[7] = &in->lam; d[8] = &in->k; d[9] = &in->Kp;
    d[10] = &in->Ki; d[11] = &in->Ts; d[12] = &in->T_f; d[13] = &in->compensator_cutoff_hz;
    d[14] = &in->I_d;
    d[15] = &in->T_d;
    for (i = 0; i < 16; i++) {
        if (scanf("%lf", d[i]) != 1) {
            return 0;
        }
    }
    return scanf("%d %d %d %d", &in->structure, &in->compensator_kind, &in->method,
                 &in->pade_order) == 4;
}

/* The design's result (large: not on the stack). */
static Synthesis out;
static char msg[1024];

/* roots N c0 .. c(N-1) */
static int request_roots(void)
{
    Poly p;
    SpComplex r[SP_MAX_COEF];
    int count, all_real, i;
    if (!read_poly(&p)) {
        return 2;
    }
    if (!sp_roots(&p, r, &count, &all_real)) {
        printf("error no convergence\n");
    } else {
        printf("roots %d %d", count, all_real);
        for (i = 0; i < count; i++) {
            printf(" %.17g %.17g", r[i].re, r[i].im);
        }
        printf("\n");
    }
    return 0;
}

/* spectral N c0 .. c(N-1) */
static int request_spectral(void)
{
    Poly p, d;
    if (!read_poly(&p)) {
        return 2;
    }
    if (sea_spectral_factor(&p, "x", &d, msg, sizeof msg)) {
        print_poly("d", &d);
    } else {
        printf("error %s\n", msg);
    }
    return 0;
}

/* h2 NA a.. NB b.. rho lam k */
static int request_h2(void)
{
    Poly a, b;
    double rho, lam, k;
    if (!read_poly(&a) || !read_poly(&b) || scanf("%lf %lf %lf", &rho, &lam, &k) != 3) {
        return 2;
    }
    memset(&out, 0, sizeof out);
    if (sea_h2_two_dof(&a, &b, rho, lam, k, &out, msg, sizeof msg)) {
        print_poly("d_rho", &out.d_rho);
        print_poly("d_lk", &out.d_lk);
        print_poly("p", &out.p);
        print_poly("q", &out.q);
        print_poly("n1", &out.n1);
        print_poly("c", &out.c);
    } else {
        printf("error %s\n", msg);
    }
    return 0;
}

/* Every poly and block of a synthesis. */
static void print_synthesis(const Synthesis *s)
{
    print_poly("a", &s->a);
    print_poly("b", &s->b);
    print_poly("d_rho", &s->d_rho);
    print_poly("d_lk", &s->d_lk);
    print_poly("p", &s->p);
    print_poly("n1", &s->n1);
    print_poly("q", &s->q);
    print_poly("c", &s->c);
    print_poly("G1_num", &s->G1_num);
    print_poly("G1_den", &s->G1_den);
    print_poly("G2_num", &s->G2_num);
    print_poly("G2_den", &s->G2_den);
    print_poly("CL_num", &s->CL_num);
    print_poly("CL_den", &s->CL_den);
    print_poly("f", &s->f);
    print_block("torque", &s->torque);
    print_block("compensator", &s->compensator);
    print_block("velocity", &s->velocity);
}

/* synth <params> (bench = 0) or bench REPS <params> (bench = 1) */
static int request_synth(int bench)
{
    SynthesisParams in;
    long reps = 0, i;
    if ((bench && scanf("%ld", &reps) != 1) || !read_params(&in)) {
        return 2;
    }
    if (reps > 0) {
        clock_t t0 = clock();
        for (i = 0; i < reps; i++) {
            sea_synthesise(&in, &out, msg, sizeof msg);
        }
        printf("seconds_per_synthesis %.6g\n",
               (double)(clock() - t0) / CLOCKS_PER_SEC / (double)reps);
    } else if (sea_synthesise(&in, &out, msg, sizeof msg)) {
        print_synthesis(&out);
    } else {
        printf("error %s\n", msg);
    }
    return 0;
}

/* One request; 0, or 2 when it is unknown or its arguments cannot be read. */
static int request(const char *cmd)
{
    if (strcmp(cmd, "roots") == 0) {
        return request_roots();
    }
    if (strcmp(cmd, "spectral") == 0) {
        return request_spectral();
    }
    if (strcmp(cmd, "h2") == 0) {
        return request_h2();
    }
    if (strcmp(cmd, "synth") == 0 || strcmp(cmd, "bench") == 0) {
        return request_synth(cmd[0] == 'b');
    }
    fprintf(stderr, "unknown request %s\n", cmd);
    return 2;
}

int main(void)
{
    char cmd[32];
    while (scanf("%31s", cmd) == 1) {
        int code = request(cmd);
        if (code != 0) {
            return code;
        }
        printf("end\n");
        fflush(stdout);
    }
    return 0;
}
