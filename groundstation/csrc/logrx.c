/* logrx.c: the receive side of LCM's UDP multicast transport (udpm) for `aeroctl log`, without
 * a call into Python per message.
 *
 * One thread of its own reads the multicast socket with recvmmsg (up to RX_VLEN datagrams a
 * call; after a call that emptied the socket it sleeps idle_us, so a flood is read in batches
 * instead of one wake-up per datagram), reassembles LCM's fragmented messages, keeps the
 * messages whose channel starts with the prefix and appends each, already formatted as an LCM
 * event-log event (sync word, event number, receive time, channel and data lengths, channel,
 * data: what lcm-logplayer reads), to the filling one of two buffers. Payloads on the
 * telemetry channel of the telemetry size are also copied, back to back, into the buffer's
 * telemetry area (the caller decodes them with one numpy frombuffer); for every other event its
 * offset goes into the buffer's index. logrx_take() hands the filled buffer over (valid until
 * the next take) and the other one fills. A buffer that is full drops the event and counts it;
 * the kernel's drops on the socket (SO_RXQ_OVFL) and datagrams that are not LCM are counted too.
 *
 * The socket is set up as LCM's udpm provider sets up its own (SO_REUSEADDR, bound to the
 * group and port, IP_ADD_MEMBERSHIP on any interface, SO_RCVBUF, SO_TIMESTAMP), so it
 * receives what LCM's receivers on the same port receive, next to them. The receive time is the
 * kernel's timestamp of the datagram (of the last fragment), as LCM's own recv_utime.
 *
 * Memory: two buffers of the size given at open, RX_VLEN datagram buffers, and at most
 * FRAG_BYTES of messages being reassembled: nothing grows with the number of messages. */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <linux/sock_diag.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#define RX_VLEN        64
#define RX_DGRAM       65536
#define CTRL_BYTES     128
#define MAX_CHANNEL    63 /* LCM_MAX_CHANNEL_NAME_LENGTH */
#define FRAG_SLOTS     8  /* messages being reassembled at once (LCM keeps one per sender) */
#define FRAG_BYTES     (1 << 20)
#define EVENT_HEADER   28 /* sync, event number, utime, channel length, data length */
#define MAGIC_SHORT    0x4c433032u
#define MAGIC_LONG     0x4c433033u
#define LOG_SYNC       0xEDA1DA01u
#define DRAIN_QUIET_MS 20 /* after a stop: the socket quiet this long ends the drain */

typedef struct {
    uint8_t *log;
    uint64_t log_len, log_cap;
    uint8_t *tlm;
    uint64_t n_tlm, tlm_cap; /* payloads of tlm_size bytes */
    uint32_t *other;
    uint64_t n_other, other_cap;
    uint64_t n_events, first_event, tlm_events;
} rx_buf_t;

/* What one logrx_take() hands over, and the receiver's running totals. */
typedef struct {
    const uint8_t *log; /* the events, in the event-log format */
    uint64_t log_len;
    uint64_t n_events;    /* events in log */
    uint64_t first_event; /* event number of the first */
    const uint8_t *tlm;   /* payloads of the telemetry channel of its size, back to back */
    uint64_t n_tlm;
    uint64_t tlm_events;   /* events on the telemetry channel, of any size */
    const uint32_t *other; /* offsets in log of the events on other channels */
    uint64_t n_other;
    /* totals since open */
    uint64_t datagrams;      /* datagrams read */
    uint64_t events;         /* events kept (numbered) */
    uint64_t dropped_full;   /* messages dropped: the filling buffer was full */
    uint64_t dropped_socket; /* datagrams the kernel dropped: the socket's buffer was full */
    uint64_t malformed;      /* datagrams that are no LCM message, or a fragment that does not fit */
    uint64_t too_big;        /* fragmented messages larger than the reassembly room */
    uint64_t ignored;        /* messages on channels without the prefix */
    int32_t done;            /* the receive thread has ended (stopped and drained, or failed) */
    int32_t error;           /* errno of the receive call that failed, or 0 */
} logrx_batch_t;

typedef struct {
    int used;
    struct sockaddr_in from;
    uint32_t seqno, size, remaining;
    uint64_t age;
    int64_t utime;
    char channel[MAX_CHANNEL + 1];
    uint8_t *data;
} frag_t;

typedef struct logrx {
    int fd, wake[2];
    pthread_t thread;
    int thread_started;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    rx_buf_t buf[2];
    int filling;
    int stop, abort, done, error;
    char prefix[MAX_CHANNEL + 1], tlm_channel[MAX_CHANNEL + 1];
    size_t prefix_len;
    uint32_t tlm_size;
    long idle_us;
    uint64_t datagrams, events, dropped_full, malformed, too_big, ignored;
    uint32_t ovfl_last; /* the socket's drops as the last datagram read reported them */
    frag_t frag[FRAG_SLOTS];
    uint64_t frag_bytes, frag_clock;
    uint8_t *dgram;
    struct mmsghdr msgs[RX_VLEN];
    struct iovec iov[RX_VLEN];
    struct sockaddr_in from[RX_VLEN];
    uint8_t ctrl[RX_VLEN][CTRL_BYTES];
} logrx_t;

static void put_be32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

static void put_be64(uint8_t *p, uint64_t v)
{
    put_be32(p, (uint32_t)(v >> 32));
    put_be32(p + 4, (uint32_t)v);
}

static uint32_t get_be32(const uint8_t *p)
{
    return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3];
}

static int64_t now_utime(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

static int buf_alloc(rx_buf_t *b, uint64_t log_cap, uint32_t tlm_size, size_t tlm_events)
{
    memset(b, 0, sizeof *b);
    b->log_cap = log_cap;
    b->tlm_cap = tlm_events;
    b->other_cap = log_cap / (EVENT_HEADER + 1) + 1;
    b->log = malloc(log_cap);
    b->tlm = malloc(tlm_events * (size_t)tlm_size + 1);
    b->other = malloc(b->other_cap * sizeof(uint32_t));
    return b->log && b->tlm && b->other ? 0 : -1;
}

static void buf_free(rx_buf_t *b)
{
    free(b->log);
    free(b->tlm);
    free(b->other);
}

/* One complete message: keep it (as an event of the filling buffer) if its channel has the
 * prefix. Called with the mutex held. */
static void deliver(logrx_t *r, const char *ch, size_t chlen, const uint8_t *data, uint32_t len, int64_t utime)
{
    if (chlen < r->prefix_len || memcmp(ch, r->prefix, r->prefix_len) != 0 || memchr(ch, '\n', chlen) != NULL) {
        r->ignored++;
        return;
    }
    rx_buf_t *b = &r->buf[r->filling];
    const uint64_t need = EVENT_HEADER + chlen + (uint64_t)len;
    const int is_tlm = strlen(r->tlm_channel) == chlen && memcmp(ch, r->tlm_channel, chlen) == 0;
    const int tlm_copy = is_tlm && len == r->tlm_size;
    if (b->log_len + need > b->log_cap || (tlm_copy && b->n_tlm >= b->tlm_cap) ||
        (!is_tlm && b->n_other >= b->other_cap)) {
        r->dropped_full++;
        return;
    }
    if (b->n_events == 0) b->first_event = r->events;
    uint8_t *p = b->log + b->log_len;
    put_be32(p, LOG_SYNC);
    put_be64(p + 4, r->events);
    put_be64(p + 12, (uint64_t)utime);
    put_be32(p + 20, (uint32_t)chlen);
    put_be32(p + 24, len);
    memcpy(p + EVENT_HEADER, ch, chlen);
    memcpy(p + EVENT_HEADER + chlen, data, len);
    if (tlm_copy) {
        memcpy(b->tlm + b->n_tlm * r->tlm_size, data, len);
        b->n_tlm++;
    }
    if (is_tlm)
        b->tlm_events++;
    else
        b->other[b->n_other++] = (uint32_t)b->log_len;
    b->log_len += need;
    b->n_events++;
    r->events++;
}

static void frag_drop(logrx_t *r, frag_t *f)
{
    r->frag_bytes -= f->size;
    free(f->data);
    f->data = NULL;
    f->used = 0;
}

/* An LC03 fragment (LCM's reassembly: one message per sender and sequence number; a fragment
 * of another size for the same key restarts it). Called with the mutex held. */
static void on_fragment(logrx_t *r, const uint8_t *d, size_t n, const struct sockaddr_in *from, int64_t utime)
{
    if (n < 20) {
        r->malformed++;
        return;
    }
    const uint32_t seqno = get_be32(d + 4), size = get_be32(d + 8), off = get_be32(d + 12);
    const uint16_t fno = (uint16_t)((d[16] << 8) | d[17]), nfrag = (uint16_t)((d[18] << 8) | d[19]);
    const uint8_t *data = d + 20;
    size_t dlen = n - 20;
    const char *ch = NULL;
    size_t chlen = 0;
    if (fno == 0) {
        const uint8_t *z = memchr(data, 0, dlen);
        if (z == NULL || (size_t)(z - data) > MAX_CHANNEL) {
            r->malformed++;
            return;
        }
        ch = (const char *)data;
        chlen = (size_t)(z - data);
        data = z + 1;
        dlen -= chlen + 1;
    }
    frag_t *f = NULL;
    for (int i = 0; i < FRAG_SLOTS; i++)
        if (r->frag[i].used && r->frag[i].seqno == seqno && r->frag[i].from.sin_addr.s_addr == from->sin_addr.s_addr &&
            r->frag[i].from.sin_port == from->sin_port)
            f = &r->frag[i];
    if (f != NULL && f->size != size) {
        frag_drop(r, f);
        f = NULL;
    }
    if (f == NULL) {
        if (size > FRAG_BYTES) {
            if (fno == 0) r->too_big++;
            return;
        }
        /* room: a free slot and FRAG_BYTES in all, the oldest messages give way */
        for (;;) {
            frag_t *oldest = NULL, *free_slot = NULL;
            for (int i = 0; i < FRAG_SLOTS; i++) {
                if (!r->frag[i].used)
                    free_slot = &r->frag[i];
                else if (oldest == NULL || r->frag[i].age < oldest->age)
                    oldest = &r->frag[i];
            }
            if (free_slot != NULL && r->frag_bytes + size <= FRAG_BYTES) {
                f = free_slot;
                break;
            }
            frag_drop(r, oldest);
        }
        memset(f, 0, sizeof *f);
        /* zeroed: a duplicated fragment standing in for a lost one completes the count, and
         * the hole must then hold zeros (the message fails its checks), not old heap bytes */
        f->data = calloc(size ? size : 1, 1);
        if (f->data == NULL) {
            r->too_big++;
            return;
        }
        f->used = 1;
        f->from = *from;
        f->seqno = seqno;
        f->size = size;
        f->remaining = nfrag;
        f->age = r->frag_clock++;
        r->frag_bytes += size;
    }
    if (ch != NULL) {
        memcpy(f->channel, ch, chlen);
        f->channel[chlen] = 0;
    }
    if ((uint64_t)off + dlen > f->size) {
        r->malformed++;
        frag_drop(r, f);
        return;
    }
    memcpy(f->data + off, data, dlen);
    f->utime = utime;
    if (--f->remaining == 0) {
        deliver(r, f->channel, strlen(f->channel), f->data, f->size, f->utime);
        frag_drop(r, f);
    }
}

/* One datagram. Called with the mutex held. */
static void on_datagram(logrx_t *r, const uint8_t *d, size_t n, const struct sockaddr_in *from, int64_t utime)
{
    r->datagrams++;
    if (n < 8) {
        r->malformed++;
        return;
    }
    const uint32_t magic = get_be32(d);
    if (magic == MAGIC_LONG) {
        on_fragment(r, d, n, from, utime);
        return;
    }
    if (magic != MAGIC_SHORT) {
        r->malformed++;
        return;
    }
    const uint8_t *z = memchr(d + 8, 0, n - 8);
    if (z == NULL || (size_t)(z - (d + 8)) > MAX_CHANNEL) {
        r->malformed++;
        return;
    }
    const size_t chlen = (size_t)(z - (d + 8));
    deliver(r, (const char *)(d + 8), chlen, z + 1, (uint32_t)(n - 8 - chlen - 1), utime);
}

/* Read what the socket holds (recvmmsg until it is empty); -1 with errno on a failure. */
static int read_socket(logrx_t *r)
{
    for (;;) {
        for (int i = 0; i < RX_VLEN; i++) {
            struct msghdr *h = &r->msgs[i].msg_hdr;
            r->iov[i].iov_base = r->dgram + (size_t)i * RX_DGRAM;
            r->iov[i].iov_len = RX_DGRAM;
            h->msg_iov = &r->iov[i];
            h->msg_iovlen = 1;
            h->msg_name = &r->from[i];
            h->msg_namelen = sizeof r->from[i];
            h->msg_control = r->ctrl[i];
            h->msg_controllen = CTRL_BYTES;
            h->msg_flags = 0;
        }
        int k = recvmmsg(r->fd, r->msgs, RX_VLEN, MSG_DONTWAIT, NULL);
        if (k < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK) return 0;
            if (errno == EINTR) continue;
            return -1;
        }
        const int64_t fallback = now_utime();
        pthread_mutex_lock(&r->mu);
        const int was_empty = r->buf[r->filling].n_events == 0;
        for (int i = 0; i < k; i++) {
            struct msghdr *h = &r->msgs[i].msg_hdr;
            int64_t utime = fallback;
            for (struct cmsghdr *c = CMSG_FIRSTHDR(h); c != NULL; c = CMSG_NXTHDR(h, c)) {
                if (c->cmsg_level != SOL_SOCKET) continue;
                if (c->cmsg_type == SCM_TIMESTAMP) {
                    struct timeval tv;
                    memcpy(&tv, CMSG_DATA(c), sizeof tv);
                    utime = (int64_t)tv.tv_sec * 1000000 + tv.tv_usec;
                } else if (c->cmsg_type == SO_RXQ_OVFL) {
                    uint32_t v;
                    memcpy(&v, CMSG_DATA(c), sizeof v);
                    r->ovfl_last = v;
                }
            }
            on_datagram(r, r->dgram + (size_t)i * RX_DGRAM, r->msgs[i].msg_len, &r->from[i], utime);
        }
        if (was_empty && r->buf[r->filling].n_events > 0) pthread_cond_signal(&r->cv);
        pthread_mutex_unlock(&r->mu);
        if (k < RX_VLEN) return 0;
    }
}

static void *rx_thread(void *arg)
{
    logrx_t *r = arg;
    sigset_t all; /* signals go to the process's other threads (Python's handlers), as LCM's */
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, NULL);
    struct pollfd pf[2] = {{.fd = r->fd, .events = POLLIN}, {.fd = r->wake[0], .events = POLLIN}};
    int err = 0;
    for (;;) {
        pthread_mutex_lock(&r->mu);
        const int stop = r->stop, abort_now = r->abort;
        pthread_mutex_unlock(&r->mu);
        if (abort_now) break;
        if (stop) {
            /* drain: read until nothing more arrives for DRAIN_QUIET_MS (what reached this
             * machine before the stop is kept), unless close() comes first */
            if (read_socket(r) < 0) {
                err = errno;
                break;
            }
            struct pollfd q = {.fd = r->fd, .events = POLLIN};
            const int p = poll(&q, 1, DRAIN_QUIET_MS);
            if (p == 0) break;
            if (p < 0 && errno != EINTR) {
                err = errno;
                break;
            }
            continue;
        }
        int p = poll(pf, 2, -1);
        if (p < 0) {
            if (errno == EINTR) continue;
            err = errno;
            break;
        }
        if (pf[1].revents) continue; /* the stop flag is looked at above */
        if (read_socket(r) < 0) {
            err = errno;
            break;
        }
        if (r->idle_us > 0) {
            struct timespec ts = {r->idle_us / 1000000, (r->idle_us % 1000000) * 1000};
            nanosleep(&ts, NULL);
        }
    }
    pthread_mutex_lock(&r->mu);
    r->done = 1;
    r->error = err;
    pthread_cond_broadcast(&r->cv);
    pthread_mutex_unlock(&r->mu);
    return NULL;
}

void logrx_close(logrx_t *r);

/* Open the receiver on group:port (IPv4 multicast) and start its thread. err gets a one-line
 * reason when it returns NULL. */
logrx_t *logrx_open(const char *group, int port, int rcvbuf, const char *prefix, const char *tlm_channel,
                    uint32_t tlm_size, uint64_t buf_bytes, long idle_us, char *err, int errlen)
{
    logrx_t *r = calloc(1, sizeof *r);
    if (r == NULL) {
        snprintf(err, (size_t)errlen, "out of memory");
        return NULL;
    }
    r->fd = r->wake[0] = r->wake[1] = -1;
    pthread_mutex_init(&r->mu, NULL);
    pthread_cond_init(&r->cv, NULL);
    const char *what = "";
    if (strlen(prefix) > MAX_CHANNEL || strlen(tlm_channel) > MAX_CHANNEL || buf_bytes < 4096 ||
        buf_bytes > (1ull << 31)) {
        snprintf(err, (size_t)errlen, "bad arguments");
        goto fail_quiet;
    }
    strcpy(r->prefix, prefix);
    strcpy(r->tlm_channel, tlm_channel);
    r->prefix_len = strlen(prefix);
    r->tlm_size = tlm_size;
    r->idle_us = idle_us;
    /* every buffer: its event log, and the telemetry payloads of as many events as fit in it */
    const size_t tlm_events = buf_bytes / (EVENT_HEADER + strlen(tlm_channel) + tlm_size) + 1;
    for (int i = 0; i < 2; i++)
        if (buf_alloc(&r->buf[i], buf_bytes, tlm_size, tlm_events) != 0) {
            what = "malloc";
            errno = ENOMEM;
            goto fail;
        }
    r->dgram = malloc((size_t)RX_VLEN * RX_DGRAM);
    if (r->dgram == NULL) {
        what = "malloc";
        errno = ENOMEM;
        goto fail;
    }
    struct in_addr mc;
    if (inet_aton(group, &mc) == 0 || port < 0 || port > 65535) {
        snprintf(err, (size_t)errlen, "bad multicast address %s:%d", group, port);
        goto fail_quiet;
    }
    r->fd = socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (r->fd < 0) {
        what = "socket";
        goto fail;
    }
    int one = 1;
    if (setsockopt(r->fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) < 0) {
        what = "SO_REUSEADDR";
        goto fail;
    }
    if (rcvbuf > 0) setsockopt(r->fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
    setsockopt(r->fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one);
    setsockopt(r->fd, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one);
    struct sockaddr_in addr;
    memset(&addr, 0, sizeof addr);
    addr.sin_family = AF_INET;
    addr.sin_addr = mc;
    addr.sin_port = htons((uint16_t)port);
    if (bind(r->fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        what = "bind";
        goto fail;
    }
    struct ip_mreq mreq;
    mreq.imr_multiaddr = mc;
    mreq.imr_interface.s_addr = htonl(INADDR_ANY);
    if (setsockopt(r->fd, IPPROTO_IP, IP_ADD_MEMBERSHIP, &mreq, sizeof mreq) < 0) {
        what = "joining the multicast group";
        goto fail;
    }
    if (pipe2(r->wake, O_CLOEXEC | O_NONBLOCK) < 0) {
        what = "pipe";
        goto fail;
    }
    if (pthread_create(&r->thread, NULL, rx_thread, r) != 0) {
        what = "pthread_create";
        goto fail;
    }
    r->thread_started = 1;
    (void)pthread_setname_np(r->thread, "aeroctl-logrx"); /* seen in top -H, ps -L and /proc */
    return r;
fail:
    snprintf(err, (size_t)errlen, "%s: %s", what, strerror(errno));
fail_quiet:
    logrx_close(r);
    return NULL;
}

/* The datagrams the kernel dropped on the socket since it was opened (its receive buffer was
 * full): SO_MEMINFO's count now, else what the last datagram's SO_RXQ_OVFL said. */
static uint64_t socket_drops(logrx_t *r)
{
    uint32_t mi[SK_MEMINFO_VARS];
    socklen_t len = sizeof mi;
    if (r->fd >= 0 && getsockopt(r->fd, SOL_SOCKET, SO_MEMINFO, mi, &len) == 0 &&
        len > SK_MEMINFO_DROPS * sizeof(uint32_t) && mi[SK_MEMINFO_DROPS] >= r->ovfl_last)
        return mi[SK_MEMINFO_DROPS];
    return r->ovfl_last;
}

/* Hand over what was received since the last take (the views stay valid until the next take
 * or close), waiting up to timeout_ms for the first event. Returns the number of events. */
uint64_t logrx_take(logrx_t *r, int timeout_ms, logrx_batch_t *out)
{
    pthread_mutex_lock(&r->mu);
    if (r->buf[r->filling].n_events == 0 && !r->done && timeout_ms > 0) {
        struct timespec dl;
        clock_gettime(CLOCK_REALTIME, &dl);
        dl.tv_sec += timeout_ms / 1000;
        dl.tv_nsec += (long)(timeout_ms % 1000) * 1000000;
        if (dl.tv_nsec >= 1000000000) {
            dl.tv_sec++;
            dl.tv_nsec -= 1000000000;
        }
        while (r->buf[r->filling].n_events == 0 && !r->done)
            if (pthread_cond_timedwait(&r->cv, &r->mu, &dl) == ETIMEDOUT) break;
    }
    rx_buf_t *b = &r->buf[r->filling];
    rx_buf_t *next = &r->buf[1 - r->filling];
    next->log_len = next->n_tlm = next->n_other = next->n_events = next->tlm_events = 0;
    r->filling = 1 - r->filling;
    memset(out, 0, sizeof *out);
    out->log = b->log;
    out->log_len = b->log_len;
    out->n_events = b->n_events;
    out->first_event = b->first_event;
    out->tlm = b->tlm;
    out->n_tlm = b->n_tlm;
    out->tlm_events = b->tlm_events;
    out->other = b->other;
    out->n_other = b->n_other;
    out->datagrams = r->datagrams;
    out->events = r->events;
    out->dropped_full = r->dropped_full;
    out->dropped_socket = socket_drops(r);
    out->malformed = r->malformed;
    out->too_big = r->too_big;
    out->ignored = r->ignored;
    out->done = r->done;
    out->error = r->error;
    pthread_mutex_unlock(&r->mu);
    return out->n_events;
}

/* Stop receiving: the thread reads the socket until it stays quiet for DRAIN_QUIET_MS, then
 * ends (take() then says done). */
void logrx_stop(logrx_t *r)
{
    pthread_mutex_lock(&r->mu);
    r->stop = 1;
    pthread_mutex_unlock(&r->mu);
    if (r->wake[1] >= 0) {
        ssize_t w = write(r->wake[1], "x", 1);
        (void)w;
    }
}

void logrx_close(logrx_t *r)
{
    if (r == NULL) return;
    if (r->thread_started) {
        pthread_mutex_lock(&r->mu);
        r->abort = 1;
        pthread_mutex_unlock(&r->mu);
        logrx_stop(r);
        pthread_join(r->thread, NULL);
    }
    if (r->fd >= 0) close(r->fd);
    if (r->wake[0] >= 0) close(r->wake[0]);
    if (r->wake[1] >= 0) close(r->wake[1]);
    for (int i = 0; i < FRAG_SLOTS; i++) free(r->frag[i].data);
    for (int i = 0; i < 2; i++) buf_free(&r->buf[i]);
    free(r->dgram);
    pthread_mutex_destroy(&r->mu);
    pthread_cond_destroy(&r->cv);
    free(r);
}

/* sizeof(logrx_batch_t), for the caller's check of its declaration */
size_t logrx_batch_size(void) { return sizeof(logrx_batch_t); }
