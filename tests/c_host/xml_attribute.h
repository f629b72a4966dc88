/* The XML attribute reader of the C test hosts (sea_host.c for FMI 2.0, and
 * ../fmi3_host/fmi3_host.c for FMI 3.0): enough of XML for a modelDescription. */
#ifndef SEA_TEST_XML_ATTRIBUTE_H
#define SEA_TEST_XML_ATTRIBUTE_H

#include <stdio.h>
#include <string.h>

/* Value of attribute `key` in the element starting at `p` (up to its '>'): 1 when found
 * and it fits in `out` (`size` bytes with the terminating NUL), else 0. */
static int attribute(const char *p, const char *key, char *out, size_t size)
{
    const char *end = strchr(p, '>');
    char pattern[80];
    const char *a, *q;
    snprintf(pattern, sizeof pattern, " %s=\"", key);
    a = strstr(p, pattern);
    if (a == NULL || (end != NULL && a > end)) {
        return 0;
    }
    a += strlen(pattern);
    q = strchr(a, '"');
    if (q == NULL || (size_t)(q - a) >= size) {
        return 0;
    }
    memcpy(out, a, (size_t)(q - a));
    out[q - a] = '\0';
    return 1;
}

#endif
