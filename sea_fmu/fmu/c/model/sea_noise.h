/*
 * sea_noise.h - the seeded Gaussian generator of the native models that draw one
 * normal per call from a 64-bit state: splitmix64 (Steele, Lea & Flood) and
 * Box-Muller. Not numpy's PCG64 + ziggurat: the same seed gives another sequence
 * than the Python models', of the same mean and variance. Header-only (static):
 * each model file that includes it gets its own copy, as the FMUs share no code.
 */
#ifndef SEA_NOISE_H
#define SEA_NOISE_H

#include <math.h>
#include <stdint.h>

static uint64_t sea_splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* Standard normal by Box-Muller (one value per call, two draws of the state). */
static double sea_normal(uint64_t *state)
{
    const double two_pi = 6.283185307179586;
    double u1 = ((double)(sea_splitmix64(state) >> 11) + 1.0) * 0x1.0p-53;  /* (0, 1] */
    double u2 = (double)(sea_splitmix64(state) >> 11) * 0x1.0p-53;          /* [0, 1) */
    return sqrt(-2.0 * log(u1)) * cos(two_pi * u2);
}

#endif /* SEA_NOISE_H */
