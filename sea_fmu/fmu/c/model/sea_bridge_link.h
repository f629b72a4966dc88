/*
 * sea_bridge_link.h - what the native SeaPlantBridge needs from the OS: a connected
 * UDP socket with waits in slices, a monotonic clock, random bytes and the key file.
 * POSIX sockets on Linux and macOS, Winsock on _WIN32 (sea_bridge_link.c); no FMI.
 */
#ifndef SEA_BRIDGE_LINK_H
#define SEA_BRIDGE_LINK_H

#include <stddef.h>
#include <stdint.h>

/* Longest single wait [s] (sea_fmu.core.waiting.WAIT_SLICE). */
#define SEA_LINK_SLICE 0.1
/* Environment variable naming a socket on which the host writes the number of each
 * signal it received (sea_fmu.cosim.compiled sets it to Python's wakeup socket). */
#define SEA_LINK_SIGNAL_ENV "SEA_FMU_SIGNAL_FD"

typedef struct {
    long long fd;      /* the socket (SOCKET on _WIN32); -1: none */
    int signal_fd;     /* the host's signal socket; -1: none */
} SeaLink;

typedef enum {
    SEA_LINK_DATA,      /* a datagram is waiting */
    SEA_LINK_IDLE,      /* the slice ended */
    SEA_LINK_SIGNAL,    /* the host received a signal (its number in *signum) */
    SEA_LINK_FAILED     /* the socket reported an error (e.g. ICMP port unreachable) */
} SeaLinkEvent;

void sea_link_init(SeaLink *link);
/* Resolve host (IPv4) and connect a UDP socket to host:port; 0 with msg on failure.
 * *loopback = 1 if every address host resolves to is a loopback one. */
int sea_link_open(SeaLink *link, const char *host, int port, char *msg, size_t size);
int sea_link_is_loopback(const char *host);
void sea_link_close(SeaLink *link);
/* Send n bytes (a failure is ignored: it shows as a missing reply). */
void sea_link_send(const SeaLink *link, const uint8_t *data, size_t n);
/* Wait at most `seconds` (<= SEA_LINK_SLICE) for a datagram or the host's signal. */
SeaLinkEvent sea_link_wait(SeaLink *link, double seconds, int *signum);
/* Receive one datagram into buf; its size, or -1 on an error. */
long sea_link_recv(const SeaLink *link, uint8_t *buf, size_t size);
/* Monotonic clock [s]; sleep [s] (<= SEA_LINK_SLICE). */
double sea_link_now(void);
void sea_link_sleep(double seconds);
/* n random bytes from the OS; 0 if none could be had. */
int sea_link_random(void *out, size_t n);
/* Read a key file by the rules of sea_fmu.hil.protocol.load_key (regular file, not
 * accessible by other users on POSIX, 16..4096 bytes after a trailing newline):
 * its length, or -1 with the reason in msg (worded as load_key's). */
long sea_link_read_key(const char *path, uint8_t *key, size_t size, char *msg, size_t msize);

#endif /* SEA_BRIDGE_LINK_H */
