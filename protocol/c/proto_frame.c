/* Frame codec: streaming COBS deframer with a bounded buffer, checks in the order of
 * protocol/framing.md (cheap integrity first, authenticate before parsing), encoder that
 * builds the frame in place in the caller's buffer. No allocation, no globals. */
#include "proto_frame.h"

#include <assert.h>
#include <string.h>

#include "hmac_sha256.h"
#include "proto_cobs.h"
#include "proto_crc.h"

static const char *const proto_err_names[] = {
    "cobs", "oversize", "runt", "crc", "unknown_channel", "direction",
    "fingerprint", "decode", "auth", "replay",
};
static_assert(sizeof proto_err_names / sizeof proto_err_names[0] == PROTO_ERR_COUNT,
              "one name per proto_err_t");
static_assert(PROTO_FRAME_MAX <= 0xffffu, "rx length is 16-bit");

const char *proto_err_name(proto_err_t e)
{
    return ((unsigned)e < PROTO_ERR_COUNT) ? proto_err_names[e] : "?";
}

static int count_err(proto_counters_t *c, proto_err_t e)
{
    c->err[e]++;
    return PROTO_RC(e);
}

static void rx_reset_frame(proto_rx_state_t *st)
{
    st->len = 0;
    st->block_left = 0;
    st->block_code = 0;
    st->in_frame = 0;
}

void proto_rx_init(proto_rx_state_t *st)
{
    memset(st, 0, sizeof *st);
}

/* Append one decoded byte; on overflow count OVERSIZE and drop up to the next delimiter. */
static int rx_append(proto_rx_state_t *st, uint8_t b)
{
    if (st->len >= PROTO_FRAME_MAX) {
        rx_reset_frame(st);
        st->discarding = 1;
        return count_err(&st->counters, PROTO_ERR_OVERSIZE);
    }
    st->buf[st->len++] = b;
    return 0;
}

int proto_deframe_byte(proto_rx_state_t *st, uint8_t byte)
{
    if (byte == 0) {
        int rc = 0;
        if (st->discarding) {
            st->discarding = 0;
        } else if (!st->in_frame) {
            rc = 0; /* idle delimiter */
        } else if (st->block_left != 0) {
            rc = count_err(&st->counters, PROTO_ERR_COBS);
        } else {
            rc = st->len > 0 ? (int)st->len : count_err(&st->counters, PROTO_ERR_RUNT);
        }
        int keep_len = st->len;
        rx_reset_frame(st);
        if (rc > 0) st->len = (uint16_t)keep_len; /* frame stays in buf until the next byte */
        return rc;
    }
    if (st->discarding) return 0;
    if (!st->in_frame) {
        st->len = 0; /* the previous frame's bytes are gone from here on */
        st->in_frame = 1;
    }
    if (st->block_left == 0) {
        /* code byte: the previous block implies a zero unless it was a full 0xFF block */
        if (st->block_code != 0 && st->block_code != 0xffu) {
            int rc = rx_append(st, 0);
            if (rc < 0) return rc;
        }
        st->block_code = byte;
        st->block_left = (uint8_t)(byte - 1u);
        return 0;
    }
    st->block_left--;
    return rx_append(st, byte);
}

static uint32_t load_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t load_le64(const uint8_t *p)
{
    return (uint64_t)load_le32(p) | ((uint64_t)load_le32(p + 4) << 32);
}

static void store_le32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4; ++i) p[i] = (uint8_t)(v >> (8u * i));
}

void proto_params_set_key(proto_params_t *p, const uint8_t key[PROTO_KEY_BYTES])
{
    memcpy(p->key, key, PROTO_KEY_BYTES);
    p->key_valid = 1u;
    hmac_sha256_precompute(&p->mac, key, PROTO_KEY_BYTES);
    memcpy(p->mac_key, key, PROTO_KEY_BYTES);
    p->mac_ready = 1u;
}

/* HMAC of a frame's signed part, from the precomputed blocks when they are the key's. */
static void frame_mac(const proto_params_t *p, const uint8_t *data, size_t n,
                      uint8_t full[HMAC_SHA256_TAG_BYTES])
{
    if (p->mac_ready && memcmp(p->mac_key, p->key, PROTO_KEY_BYTES) == 0) {
        hmac_sha256_pre(&p->mac, data, n, full);
    } else {
        hmac_sha256(p->key, PROTO_KEY_BYTES, data, n, full);
    }
}

/* Truncated tag over signed_part; equal-time comparison so timing leaks no tag bytes. */
static int tag_matches(const proto_params_t *p, const uint8_t *signed_part, size_t n,
                       const uint8_t *tag)
{
    uint8_t full[HMAC_SHA256_TAG_BYTES];
    frame_mac(p, signed_part, n, full);
    uint8_t diff = 0;
    for (unsigned i = 0; i < PROTO_TAG_BYTES; ++i) diff |= (uint8_t)(full[i] ^ tag[i]);
    return diff == 0;
}

int proto_dispatch(const proto_params_t *p, proto_replay_state_t *replay,
                   proto_counters_t *counters, const uint8_t *frame, size_t len,
                   proto_msg_t *out)
{
    if (len > PROTO_FRAME_MAX) return count_err(counters, PROTO_ERR_OVERSIZE);
    if (len < 1u + PROTO_CRC_BYTES) return count_err(counters, PROTO_ERR_RUNT);
    size_t crc_at = len - PROTO_CRC_BYTES;
    if (proto_crc32c(0, frame, crc_at) != load_le32(frame + crc_at)) {
        return count_err(counters, PROTO_ERR_CRC);
    }
    int ch = proto_channel_from_id(frame[0]);
    if (ch < 0) return count_err(counters, PROTO_ERR_UNKNOWN_CHANNEL);
    const proto_channel_info_t *info = &proto_channel_table[ch];
    if (info->direction != (uint8_t)p->rx_direction) {
        return count_err(counters, PROTO_ERR_DIRECTION);
    }
    size_t body_len = crc_at - 1u;
    uint64_t counter = 0;
    if (info->is_signed) {
        if (!p->key_valid || body_len < PROTO_AUTH_BYTES) {
            return count_err(counters, PROTO_ERR_AUTH);
        }
        size_t tag_at = crc_at - PROTO_TAG_BYTES;
        if (!tag_matches(p, frame, tag_at, frame + tag_at)) {
            return count_err(counters, PROTO_ERR_AUTH);
        }
        counter = load_le64(frame + tag_at - PROTO_COUNTER_BYTES);
        if (counter <= replay->last_counter) return count_err(counters, PROTO_ERR_REPLAY);
        body_len -= PROTO_AUTH_BYTES;
    }
    int rc = proto_lcm_decode((proto_channel_t)ch, frame + 1, body_len, out);
    if (rc == -1) return count_err(counters, PROTO_ERR_FINGERPRINT);
    if (rc != 0) return count_err(counters, PROTO_ERR_DECODE);
    if (info->is_signed) replay->last_counter = counter;
    counters->frames_ok++;
    return 0;
}

int proto_rx_step(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n,
                  size_t *consumed, proto_msg_t *out)
{
    for (size_t i = 0; i < n; ++i) {
        if (st->discarding) {
            /* nothing to decode up to the delimiter, which ends the discard */
            const uint8_t *z = memchr(in + i, 0, n - i);
            if (z == NULL) break;
            i = (size_t)(z - in);
        }
        int len = proto_deframe_byte(st, in[i]);
        if (st->skip_id != 0u && st->len > 0u && st->buf[0] == st->skip_id) {
            if (len > 0) { /* the frame ended before its head was complete */
                *consumed = i + 1;
                return PROTO_RX_CUT;
            }
            if (st->in_frame && !st->discarding && st->len >= st->skip_head) {
                st->discarding = 1;
                *consumed = i + 1;
                return PROTO_RX_CUT;
            }
            continue;
        }
        if (len > 0 &&
            proto_dispatch(p, &st->replay, &st->counters, st->buf, (size_t)len, out) == 0) {
            *consumed = i + 1;
            return 1;
        }
    }
    *consumed = n;
    return 0;
}

int proto_encode_frame(const proto_params_t *p, const proto_msg_t *msg, uint64_t counter,
                       uint8_t *out, size_t cap)
{
    if ((unsigned)msg->channel >= PROTO_CH_COUNT) return PROTO_RC_BADARG;
    const proto_channel_info_t *info = &proto_channel_table[msg->channel];
    if (info->is_signed && !p->key_valid) return PROTO_RC_NOKEY;
    size_t raw_len = 1u + info->lcm_bytes + (info->is_signed ? PROTO_AUTH_BYTES : 0u) +
                     PROTO_CRC_BYTES;
    /* The raw frame is built at out + off and COBS-encoded in place towards out[0]. */
    size_t off = proto_cobs_overhead(raw_len);
    if (cap < off + raw_len + 1u) return PROTO_RC_NOSPACE;
    uint8_t *raw = out + off;
    raw[0] = info->id;
    int n = proto_lcm_encode(msg, raw + 1, info->lcm_bytes);
    if (n != (int)info->lcm_bytes) return PROTO_RC_NOSPACE;
    size_t at = 1u + (size_t)n;
    if (info->is_signed) {
        for (unsigned i = 0; i < PROTO_COUNTER_BYTES; ++i) raw[at++] = (uint8_t)(counter >> (8u * i));
        uint8_t full[HMAC_SHA256_TAG_BYTES];
        frame_mac(p, raw, at, full);
        memcpy(raw + at, full, PROTO_TAG_BYTES);
        at += PROTO_TAG_BYTES;
    }
    store_le32(raw + at, proto_crc32c(0, raw, at));
    at += PROTO_CRC_BYTES;
    int enc = proto_cobs_encode(raw, at, out, cap - 1u);
    if (enc < 0) return PROTO_RC_NOSPACE;
    out[enc] = 0;
    return enc + 1;
}
