/*
 * signal_source_model.h - the state of the native SignalSource (signal_source_fmu.c):
 * its noise generator and which communication point y was last computed for. Plain
 * data, so an FMU state is a copy of it.
 */
#ifndef SIGNAL_SOURCE_MODEL_H
#define SIGNAL_SOURCE_MODEL_H

#include <stdint.h>

typedef struct {
    uint64_t rng;       /* splitmix64 state (starts at the seed; sea_noise.h) */
    int published;      /* y is the value at (at_base, at_n) */
    int failed;         /* the last value was not finite (the next doStep fails) */
    long long at_n;
    double at_base;
} SignalSource;

#endif /* SIGNAL_SOURCE_MODEL_H */
