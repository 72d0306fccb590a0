/* Host test driver of the C frame codec for the cross-language pytest suite (stdin/stdout,
 * hex text): decode a byte stream, encode frames from LCM bytes, compute gain digests. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "proto_frame.h"
#include "proto_gain.h"

static int hexval(int c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* Parses hex text into out; returns byte count or -1. */
static long parse_hex(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[0] != '\n' && s[0] != ' ') {
        int hi = hexval(s[0]), lo = s[1] ? hexval(s[1]) : -1;
        if (hi < 0 || lo < 0 || n >= cap) return -1;
        out[n++] = (uint8_t)(hi << 4 | lo);
        s += 2;
    }
    return (long)n;
}

static void print_hex(const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n; ++i) printf("%02x", p[i]);
}

static int set_key(proto_params_t *p, const char *hex)
{
    p->key_valid = 0;
    if (strcmp(hex, "-") == 0) return 0;
    if (parse_hex(hex, p->key, sizeof p->key) != (long)PROTO_KEY_BYTES) return -1;
    p->key_valid = 1;
    return 0;
}

static int cmd_decode(proto_params_t *p, size_t chunk)
{
    static proto_rx_state_t st; /* test driver, not firmware: large state off the stack */
    static uint8_t in[1 << 16];
    static uint8_t lcm[PROTO_LCM_MAX_BYTES];
    proto_msg_t msg;
    proto_rx_init(&st);
    size_t n;
    while ((n = fread(in, 1, sizeof in, stdin)) > 0) {
        size_t at = 0;
        while (at < n) {
            size_t want = n - at < chunk ? n - at : chunk, used = 0;
            while (want > 0) {
                if (proto_rx_step(&st, p, in + at, want, &used, &msg) == 1) {
                    int k = proto_lcm_encode(&msg, lcm, sizeof lcm);
                    if (k < 0) return 3;
                    printf("MSG %u ", proto_channel_table[msg.channel].id);
                    print_hex(lcm, (size_t)k);
                    printf("\n");
                }
                at += used;
                want -= used;
            }
        }
    }
    printf("OK %u\n", st.counters.frames_ok);
    for (unsigned e = 0; e < PROTO_ERR_COUNT; ++e) {
        printf("ERR %s %u\n", proto_err_name((proto_err_t)e), st.counters.err[e]);
    }
    printf("LAST_COUNTER %llu\n", (unsigned long long)st.replay.last_counter);
    return 0;
}

static int cmd_encode(proto_params_t *p)
{
    static char line[8192];
    static uint8_t lcm[PROTO_LCM_MAX_BYTES];
    static uint8_t out[PROTO_WIRE_MAX];
    proto_msg_t msg;
    while (fgets(line, sizeof line, stdin)) {
        unsigned id;
        unsigned long long counter;
        int pos = 0;
        if (sscanf(line, "%u %llu %n", &id, &counter, &pos) != 2) return 4;
        long n = parse_hex(line + pos, lcm, sizeof lcm);
        int ch = proto_channel_from_id((uint8_t)id);
        if (n < 0 || ch < 0) return 4;
        if (proto_lcm_decode((proto_channel_t)ch, lcm, (size_t)n, &msg) != 0) {
            printf("LCMERR\n");
            continue;
        }
        int k = proto_encode_frame(p, &msg, counter, out, sizeof out);
        if (k < 0) {
            printf("ENCERR %d\n", k);
            continue;
        }
        print_hex(out, (size_t)k);
        printf("\n");
    }
    return 0;
}

static int cmd_digest(void)
{
    static char line[8192];
    static uint8_t lcm[PROTO_LCM_MAX_BYTES];
    proto_msg_t msg;
    uint8_t d[PROTO_GAIN_DIGEST_BYTES];
    while (fgets(line, sizeof line, stdin)) {
        long n = parse_hex(line, lcm, sizeof lcm);
        if (n < 0 || proto_lcm_decode(PROTO_CH_GAIN_ENTRY, lcm, (size_t)n, &msg) != 0) return 4;
        proto_gain_entry_digest(&msg.u.gain_entry, d);
        print_hex(d, sizeof d);
        printf(" %d\n", proto_gain_entry_check_digest(&msg.u.gain_entry));
    }
    return 0;
}

int main(int argc, char **argv)
{
    proto_params_t p;
    memset(&p, 0, sizeof p);
    if (argc >= 3 && strcmp(argv[1], "decode") == 0) {
        p.rx_direction = strcmp(argv[2], "up") == 0 ? PROTO_DIR_UP : PROTO_DIR_DOWN;
        if (argc < 4 || set_key(&p, argv[3]) < 0) return 2;
        size_t chunk = argc >= 5 ? (size_t)strtoul(argv[4], NULL, 10) : 4096u;
        return cmd_decode(&p, chunk ? chunk : 1u);
    }
    if (argc >= 3 && strcmp(argv[1], "encode") == 0) {
        if (set_key(&p, argv[2]) < 0) return 2;
        return cmd_encode(&p);
    }
    if (argc >= 2 && strcmp(argv[1], "digest") == 0) return cmd_digest();
    fprintf(stderr, "usage: proto_tool decode up|down KEYHEX|- [CHUNK] | encode KEYHEX|- | digest\n");
    return 2;
}
