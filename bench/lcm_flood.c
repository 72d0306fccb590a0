/* lcm_flood.c: publish N pre-encoded telemetry messages on an LCM URL at a paced rate (the
 * `aeroctl log` ingest benchmark's publisher: a Python publisher spends ~10 us of CPU per
 * message, so it could not offer 50k msg/s on a shared machine).
 *
 * usage: lcm_flood URL CHANNEL RATE_HZ N < template.bin
 * The template is one encoded telemetry_t (fingerprint first); message k (1..N) is the template
 * with its big-endian int64 tick (bytes 8..15) and time_us (16..23) set to k and 1000 k.
 * Prints "sent N in S s" (the achieved rate is N / S). */
#define _POSIX_C_SOURCE 200809L
#include <lcm/lcm.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void put_be64(uint8_t *p, int64_t v)
{
    for (int i = 7; i >= 0; i--) {
        p[i] = (uint8_t)(v & 0xff);
        v >>= 8;
    }
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: lcm_flood URL CHANNEL RATE_HZ N < template.bin\n");
        return 2;
    }
    const double rate = atof(argv[3]);
    const long n = atol(argv[4]);
    uint8_t msg[4096];
    size_t len = fread(msg, 1, sizeof msg, stdin);
    if (len < 24 || rate <= 0 || n <= 0) {
        fprintf(stderr, "lcm_flood: want a template of >= 24 bytes, RATE_HZ > 0, N > 0\n");
        return 2;
    }
    lcm_t *lc = lcm_create(argv[1]);
    if (!lc) {
        fprintf(stderr, "lcm_flood: cannot open %s\n", argv[1]);
        return 1;
    }
    const double t0 = now_s();
    long sent = 0;
    while (sent < n) {
        long due = (long)((now_s() - t0) * rate) + 1;
        if (due > n) due = n;
        while (sent < due) {
            sent++;
            put_be64(msg + 8, sent);
            put_be64(msg + 16, sent * 1000);
            if (lcm_publish(lc, argv[2], msg, (unsigned)len) != 0) {
                fprintf(stderr, "lcm_flood: publish failed\n");
                lcm_destroy(lc);
                return 1;
            }
        }
        if (sent >= due) {
            struct timespec ts = {0, 100000};
            nanosleep(&ts, NULL);
        }
    }
    printf("sent %ld in %.6f s\n", sent, now_s() - t0);
    lcm_destroy(lc);
    return 0;
}
