/*
 * sea_digits.h - the shortest decimal text of a double that reads back as the same
 * double, in portable C99 (snprintf, strtod; header only, nothing to link).
 *
 * One definition for every sea-fmu C program that prints a double in a message: the
 * rig library (sea_rig.c: sea_rig_repr, Python's repr), the native FMUs' core and
 * models (sea_fmu/fmu/c: the "%g" text of their messages) and the plant model the
 * reference rig serves (sea_fmu/fmu/c/model/sea_plant_model.c). It depends on nothing
 * else in sea-fmu, so a firmware port takes it with the library.
 */
#ifndef SEA_DIGITS_H
#define SEA_DIGITS_H

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>

/* The fewest significant digits (1 to 17) with which "%.*e" of the finite x reads back
 * as x; 17 always does. */
static inline int sea_shortest_digits(double x)
{
    char text[32];
    int digits;
    for (digits = 1; digits < 17; digits++) {
        snprintf(text, sizeof text, "%.*e", digits - 1, x);
        if (strtod(text, NULL) == x) {
            return digits;
        }
    }
    return 17;
}

/* The shortest "%.{15,16,17}g" of x that reads back as x ("nan", "inf", "-inf" as
 * such): "0.1", "1", "1e-05", "0.30000000000000004". Every text with at most 15
 * digits reads back, so the precision is the shortest digits, at least 15. */
static inline void sea_format_double(char *buf, size_t size, double x)
{
    int digits;
    if (isnan(x)) {
        snprintf(buf, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buf, size, x > 0 ? "inf" : "-inf");
        return;
    }
    digits = sea_shortest_digits(x);
    snprintf(buf, size, "%.*g", digits > 15 ? digits : 15, x);
}

#endif /* SEA_DIGITS_H */
