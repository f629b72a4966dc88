/*
 * signal_source_model.h - the state of the native SignalSource (signal_source_fmu.c):
 * the law its parameters describe, its noise generators and which communication point
 * y was last computed for. Plain data, so an FMU state is a copy of it.
 *
 * SignalLaw is one signal of sea_fmu/core/sources.py: the law of the scalar parameters
 * (kinds 0..5), or a node of the signal compiled into the FMU (signal_source_program.h,
 * kinds 6 table and 7 sum): a table's points and a sum's terms are the `count` entries
 * from `first` of SIGNAL_POINTS and SIGNAL_NODES.
 */
#ifndef SIGNAL_SOURCE_MODEL_H
#define SIGNAL_SOURCE_MODEL_H

#include <stdint.h>

#include "signal_source_program.h"

typedef struct {
    int kind;                     /* 0 constant .. 5 noise, 6 table, 7 sum */
    double value, height, amplitude, frequency, f0, f1, duration, phase, offset, start;
    double std, scale;            /* noise; table (y = offset + scale interp(t)) */
    int method;                   /* chirp: 0 linear, 1 logarithmic */
    int rng;                      /* noise: its generator in SignalSource.rng */
    long first, count;            /* table: points; sum: terms */
    uint64_t seed;
} SignalLaw;

typedef struct {
    SignalLaw law;      /* the scalar parameters' law (kinds 0..5), set at initialisation */
    uint64_t rng[SIGNAL_N_RNG];  /* splitmix64 states (start at the seeds; sea_noise.h) */
    int published;      /* y is the value at (at_base, at_n) */
    int failed;         /* the last value was not finite (the next doStep fails) */
    long long at_n;
    double at_base;
} SignalSource;

#endif /* SIGNAL_SOURCE_MODEL_H */
