/* libFuzzer harness for the frame codec: the first byte picks a mode. Mode A feeds the
 * input as a raw byte stream to proto_rx_step in input-chosen chunk sizes. Mode B treats
 * the input as de-COBSed frame content, appends a valid tag (signed channels) and CRC, and
 * encodes it, so the fuzzer reaches the auth, fingerprint and LCM decode paths; every
 * accepted message must re-encode and decode to the same message. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "hmac_sha256.h"
#include "proto_cobs.h"
#include "proto_crc.h"
#include "proto_frame.h"

static proto_params_t fuzz_params(void)
{
    proto_params_t p;
    memset(&p, 0, sizeof p);
    p.rx_direction = PROTO_DIR_UP;
    p.key_valid = 1;
    for (unsigned i = 0; i < PROTO_KEY_BYTES; ++i) p.key[i] = (uint8_t)(i * 13u + 1u);
    return p;
}

static void check_reencode(const proto_params_t *p, const proto_msg_t *m)
{
    static uint8_t wire[PROTO_WIRE_MAX];
    static proto_rx_state_t st2;
    proto_msg_t again;
    int n = proto_encode_frame(p, m, UINT64_MAX, wire, sizeof wire);
    if (n < 0) abort();
    proto_params_t rx = *p;
    rx.rx_direction = (proto_direction_t)proto_channel_table[m->channel].direction;
    proto_rx_init(&st2);
    size_t used;
    if (proto_rx_step(&st2, &rx, wire, (size_t)n, &used, &again) != 1) abort();
    if (again.channel != m->channel) abort();
    uint8_t a[PROTO_LCM_MAX_BYTES], b[PROTO_LCM_MAX_BYTES];
    int ka = proto_lcm_encode(m, a, sizeof a), kb = proto_lcm_encode(&again, b, sizeof b);
    if (ka != kb || ka < 0 || memcmp(a, b, (size_t)ka) != 0) abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static proto_rx_state_t st;
    static uint8_t raw[PROTO_FRAME_MAX + 64], wire[PROTO_WIRE_MAX + 64];
    proto_params_t p = fuzz_params();
    proto_msg_t msg;
    if (size < 1) return 0;
    proto_rx_init(&st);
    if ((data[0] & 1u) == 0) {
        size_t chunk = (size_t)(data[0] >> 1) + 1u, at = 1;
        while (at < size) {
            size_t n = size - at < chunk ? size - at : chunk, used = 0;
            if (proto_rx_step(&st, &p, data + at, n, &used, &msg) == 1) check_reencode(&p, &msg);
            at += used;
        }
        uint32_t total = st.counters.frames_ok;
        for (unsigned e = 0; e < PROTO_ERR_COUNT; ++e) total += st.counters.err[e];
        if (total > size) abort(); /* at most one verdict per byte */
        return 0;
    }
    /* mode B */
    size_t n = size - 1;
    if (n > PROTO_FRAME_MAX) n = PROTO_FRAME_MAX;
    memcpy(raw, data + 1, n);
    if (n >= 1) {
        int ch = proto_channel_from_id(raw[0]);
        if (ch >= 0 && proto_channel_table[ch].is_signed && (data[0] & 2u) && n + PROTO_AUTH_BYTES <= PROTO_FRAME_MAX) {
            memset(raw + n, 0, PROTO_COUNTER_BYTES);
            raw[n] = 1;
            n += PROTO_COUNTER_BYTES;
            uint8_t tag[HMAC_SHA256_TAG_BYTES];
            hmac_sha256(p.key, PROTO_KEY_BYTES, raw, n, tag);
            memcpy(raw + n, tag, PROTO_TAG_BYTES);
            n += PROTO_TAG_BYTES;
        }
    }
    if (n + PROTO_CRC_BYTES <= sizeof raw) {
        uint32_t crc = proto_crc32c(0, raw, n);
        for (unsigned i = 0; i < 4; ++i) raw[n + i] = (uint8_t)(crc >> (8u * i));
        n += PROTO_CRC_BYTES;
    }
    int k = proto_cobs_encode(raw, n, wire, sizeof wire - 1);
    if (k < 0) return 0;
    wire[k] = 0;
    size_t used;
    if (proto_rx_step(&st, &p, wire, (size_t)k + 1, &used, &msg) == 1) check_reencode(&p, &msg);
    return 0;
}
