/*
 * sea_bridge_link.c - the OS side of the native SeaPlantBridge (sea_bridge_link.h):
 * POSIX sockets, poll and clock_gettime; Winsock, select and QueryPerformanceCounter
 * on _WIN32. Messages are worded as sea_fmu/hil/protocol.py's.
 */
#if defined(_WIN32)
#define _CRT_RAND_S
#include <winsock2.h>
#include <ws2tcpip.h>
#include <windows.h>
#include <sys/stat.h>
#else
#define _POSIX_C_SOURCE 200809L
#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#endif
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sea_bridge_link.h"

#if defined(_WIN32)
#define BAD_SOCKET ((long long)INVALID_SOCKET)
#define SOCK(link) ((SOCKET)(link)->fd)
#define CLOSE_SOCKET(s) closesocket(s)
#else
#define BAD_SOCKET (-1LL)
#define SOCK(link) ((int)(link)->fd)
#define CLOSE_SOCKET(s) close(s)
#endif

#define KEY_MIN 16
#define KEY_MAX 4096

void sea_link_init(SeaLink *link)
{
    link->fd = BAD_SOCKET;
    link->signal_fd = -1;
}

static int is_loopback_addr(const struct addrinfo *ai)
{
    const struct sockaddr_in *in = (const struct sockaddr_in *)(const void *)ai->ai_addr;
    return (ntohl(in->sin_addr.s_addr) >> 24) == 127u;
}

static int resolve(const char *host, struct addrinfo **out)
{
    struct addrinfo hints;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    return getaddrinfo(host, NULL, &hints, out);
}

static int startup(void)
{
#if defined(_WIN32)
    WSADATA data;
    return WSAStartup(MAKEWORD(2, 2), &data) == 0;
#else
    return 1;
#endif
}

static void cleanup(void)
{
#if defined(_WIN32)
    WSACleanup();
#endif
}

int sea_link_is_loopback(const char *host)
{
    struct addrinfo *list = NULL, *ai;
    int all = 1;
    if (!startup()) {
        return 0;
    }
    if (resolve(host, &list) != 0 || list == NULL) {
        cleanup();
        return 0;
    }
    for (ai = list; ai != NULL; ai = ai->ai_next) {
        all = all && is_loopback_addr(ai);
    }
    freeaddrinfo(list);
    cleanup();
    return all;
}

/* The host's signal socket, from the environment (sea_fmu.cosim.compiled); -1: none. */
static int signal_socket(void)
{
#if defined(_WIN32)
    return -1;
#else
    const char *text = getenv(SEA_LINK_SIGNAL_ENV);
    char *end = NULL;
    long fd;
    if (text == NULL || *text == '\0') {
        return -1;
    }
    fd = strtol(text, &end, 10);
    if (*end != '\0' || fd < 0 || fd > 1000000 || fcntl((int)fd, F_GETFD) == -1) {
        return -1;
    }
    return (int)fd;
#endif
}

static long long connect_to(const struct addrinfo *ai, int port)
{
    struct sockaddr_in addr;
#if defined(_WIN32)
    SOCKET s = socket(AF_INET, SOCK_DGRAM, IPPROTO_UDP);
    u_long on = 1;
    if (s == INVALID_SOCKET) {
        return BAD_SOCKET;
    }
    ioctlsocket(s, FIONBIO, &on);
#else
    int s = socket(AF_INET, SOCK_DGRAM, 0);
    if (s < 0) {
        return BAD_SOCKET;
    }
    fcntl(s, F_SETFD, FD_CLOEXEC);
    fcntl(s, F_SETFL, fcntl(s, F_GETFL) | O_NONBLOCK);
#endif
    memcpy(&addr, ai->ai_addr, sizeof addr);
    addr.sin_port = htons((unsigned short)port);
    if (connect(s, (const struct sockaddr *)(const void *)&addr, sizeof addr) != 0) {
        CLOSE_SOCKET(s);
        return BAD_SOCKET;
    }
    return (long long)s;
}

int sea_link_open(SeaLink *link, const char *host, int port, char *msg, size_t size)
{
    struct addrinfo *list = NULL;
    int rc;
    sea_link_close(link);
    if (!startup()) {
        snprintf(msg, size, "cannot start Winsock");
        return 0;
    }
    rc = resolve(host, &list);
    if (rc != 0 || list == NULL) {
        snprintf(msg, size, "cannot resolve the rig host '%s': [Errno %d] %s", host, rc,
                 rc != 0 ? gai_strerror(rc) : "no address");
        cleanup();
        return 0;
    }
    link->fd = connect_to(list, port);
    freeaddrinfo(list);
    if (link->fd == BAD_SOCKET) {
        snprintf(msg, size, "cannot open a UDP socket to the rig host '%s': %s", host,
                 strerror(errno));
        cleanup();
        return 0;
    }
    link->signal_fd = signal_socket();
    return 1;
}

void sea_link_close(SeaLink *link)
{
    if (link->fd != BAD_SOCKET) {
        CLOSE_SOCKET(SOCK(link));
        cleanup();
    }
    sea_link_init(link);
}

void sea_link_send(const SeaLink *link, const uint8_t *data, size_t n)
{
    if (link->fd != BAD_SOCKET) {
        (void)send(SOCK(link), (const char *)data, (int)n, 0);
    }
}

#if defined(_WIN32)
SeaLinkEvent sea_link_wait(SeaLink *link, double seconds, int *signum)
{
    fd_set rd, er;
    struct timeval tv;
    int n;
    (void)signum;
    FD_ZERO(&rd);
    FD_ZERO(&er);
    FD_SET(SOCK(link), &rd);
    FD_SET(SOCK(link), &er);
    seconds = seconds < 0.0 ? 0.0 : seconds;
    tv.tv_sec = (long)seconds;
    tv.tv_usec = (long)((seconds - (double)tv.tv_sec) * 1e6);
    n = select(0, &rd, NULL, &er, &tv);
    if (n < 0 || FD_ISSET(SOCK(link), &er)) {
        return SEA_LINK_FAILED;
    }
    return n == 0 ? SEA_LINK_IDLE : SEA_LINK_DATA;
}
#else
/* A signal the host recorded (SIGINT or SIGTERM) on its signal socket, else 0; a byte
 * of another signal makes the bridge stop watching the socket. Peeked, not read: every
 * bridge instance of the run sees it. */
static int host_signal(SeaLink *link)
{
    unsigned char b = 0;
    if (recv(link->signal_fd, &b, 1, MSG_PEEK | MSG_DONTWAIT) != 1) {
        return 0;
    }
    if (b == SIGINT || b == SIGTERM) {
        return (int)b;
    }
    link->signal_fd = -1;
    return 0;
}

SeaLinkEvent sea_link_wait(SeaLink *link, double seconds, int *signum)
{
    struct pollfd p[2];
    int n, ms = seconds <= 0.0 ? 0 : (int)(seconds * 1000.0 + 0.999);
    p[0].fd = SOCK(link);
    p[0].events = POLLIN;
    p[0].revents = 0;
    p[1].fd = link->signal_fd;
    p[1].events = POLLIN;
    p[1].revents = 0;
    n = poll(p, link->signal_fd >= 0 ? 2 : 1, ms);
    if (n > 0 && (p[1].revents & POLLIN) && (*signum = host_signal(link)) != 0) {
        return SEA_LINK_SIGNAL;
    }
    if (n < 0) {
        return errno == EINTR ? SEA_LINK_IDLE : SEA_LINK_FAILED;
    }
    if (p[0].revents & POLLIN) {
        return SEA_LINK_DATA;
    }
    return (p[0].revents & (POLLERR | POLLHUP)) ? SEA_LINK_FAILED : SEA_LINK_IDLE;
}
#endif

long sea_link_recv(const SeaLink *link, uint8_t *buf, size_t size)
{
    long n = (long)recv(SOCK(link), (char *)buf, (int)size, 0);
    return n < 0 ? -1 : n;
}

double sea_link_now(void)
{
#if defined(_WIN32)
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
#endif
}

void sea_link_sleep(double seconds)
{
#if defined(_WIN32)
    Sleep((DWORD)(seconds * 1000.0 + 0.5));
#else
    struct timespec ts;
    ts.tv_sec = (time_t)seconds;
    ts.tv_nsec = (long)((seconds - (double)ts.tv_sec) * 1e9);
    nanosleep(&ts, NULL);
#endif
}

int sea_link_random(void *out, size_t n)
{
#if defined(_WIN32)
    unsigned char *p = (unsigned char *)out;
    size_t i;
    for (i = 0; i < n; i++) {
        unsigned int r;
        if (rand_s(&r) != 0) {
            return 0;
        }
        p[i] = (unsigned char)r;
    }
    return 1;
#else
    FILE *f = fopen("/dev/urandom", "rb");
    size_t got;
    if (f == NULL) {
        return 0;
    }
    got = fread(out, 1, n, f);
    fclose(f);
    return got == n;
#endif
}

/* ------------------------------------------------------------------ the key file */

#if defined(_WIN32)
static long read_file(const char *path, uint8_t *buf, size_t size, char *msg, size_t msize)
{
    struct _stat64 st;
    FILE *f;
    size_t n;
    if (_stat64(path, &st) != 0) {
        snprintf(msg, msize, "key file %s: %s", path, strerror(errno));
        return -1;
    }
    if ((st.st_mode & _S_IFMT) != _S_IFREG) {
        snprintf(msg, msize, "key file %s: not a regular file", path);
        return -1;
    }
    f = fopen(path, "rb");
    if (f == NULL) {
        snprintf(msg, msize, "key file %s: %s", path, strerror(errno));
        return -1;
    }
    n = fread(buf, 1, size, f);
    fclose(f);
    return (long)n;
}
#else
static const char *mode_problem(int fd, const char *path, char *msg, size_t msize)
{
    struct stat st;
    if (fstat(fd, &st) != 0) {
        snprintf(msg, msize, "key file %s: %s", path, strerror(errno));
        return msg;
    }
    if (!S_ISREG(st.st_mode)) {
        snprintf(msg, msize, "key file %s: not a regular file", path);
        return msg;
    }
    if (st.st_mode & 07) {
        snprintf(msg, msize, "key file %s: accessible by other users (mode %o); chmod o-rwx %s",
                 path, (unsigned)(st.st_mode & 07777), path);
        return msg;
    }
    return NULL;
}

static long read_file(const char *path, uint8_t *buf, size_t size, char *msg, size_t msize)
{
    ssize_t n;
    int fd = open(path, O_RDONLY | O_NONBLOCK);
    if (fd < 0) {
        snprintf(msg, msize, "key file %s: %s", path, strerror(errno));
        return -1;
    }
    fcntl(fd, F_SETFD, FD_CLOEXEC);
    if (mode_problem(fd, path, msg, msize) != NULL) {
        close(fd);
        return -1;
    }
    n = read(fd, buf, size);
    if (n < 0) {
        snprintf(msg, msize, "key file %s: %s", path, strerror(errno));
    }
    close(fd);
    return n < 0 ? -1 : (long)n;
}
#endif

long sea_link_read_key(const char *path, uint8_t *key, size_t size, char *msg, size_t msize)
{
    uint8_t buf[KEY_MAX + 3];
    long n = read_file(path, buf, sizeof buf, msg, msize);
    if (n < 0) {
        return -1;
    }
    if (n >= 2 && buf[n - 2] == '\r' && buf[n - 1] == '\n') {
        n -= 2;
    } else if (n >= 1 && buf[n - 1] == '\n') {
        n -= 1;
    }
    if (n < KEY_MIN || n > KEY_MAX || (size_t)n > size) {
        snprintf(msg, msize, "key file %s: %ld bytes of key, needs %d to %d", path, n, KEY_MIN,
                 KEY_MAX);
        return -1;
    }
    memcpy(key, buf, (size_t)n);
    memset(buf, 0, sizeof buf);
    return n;
}
