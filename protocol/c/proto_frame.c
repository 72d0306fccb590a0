/* Frame codec: streaming COBS deframer with a bounded buffer, checks in the order of
 * protocol/framing.md (cheap integrity first, authenticate before parsing), encoder that
 * builds the frame in place in the caller's buffer. No allocation, no globals. */
#include "proto_frame.h"

#include <assert.h>
#include <stdbool.h>
#include <string.h>

#include "hmac_sha256.h"
#include "proto_cobs.h"
#include "proto_crc.h"
#include "siphash.h"

static const char *const proto_err_names[] = {
    "cobs",        "oversize", "runt", "crc",    "unknown_channel", "direction",
    "fingerprint", "decode",   "auth", "replay", "clock_ahead",
};
static_assert(sizeof proto_err_names / sizeof proto_err_names[0] == PROTO_ERR_COUNT, "one name per proto_err_t");
static_assert(PROTO_FRAME_MAX <= 0xffffu, "rx length is 16-bit");

const char *proto_err_name(proto_err_t e) { return ((unsigned)e < PROTO_ERR_COUNT) ? proto_err_names[e] : "?"; }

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

void proto_rx_init(proto_rx_state_t *st) { memset(st, 0, sizeof *st); }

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

static uint64_t load_le64(const uint8_t *p) { return (uint64_t)load_le32(p) | ((uint64_t)load_le32(p + 4) << 32); }

static void store_le32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4; ++i) p[i] = (uint8_t)(v >> (8u * i));
}

static void store_be32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4; ++i) p[i] = (uint8_t)(v >> (24u - 8u * i));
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
static void frame_mac(const proto_params_t *p, const uint8_t *data, size_t n, uint8_t full[HMAC_SHA256_TAG_BYTES])
{
    if (p->mac_ready && memcmp(p->mac_key, p->key, PROTO_KEY_BYTES) == 0) {
        hmac_sha256_pre(&p->mac, data, n, full);
    } else {
        hmac_sha256(p->key, PROTO_KEY_BYTES, data, n, full);
    }
}

static_assert(PROTO_DOWN_KEY_BYTES == SIPHASH_KEY_BYTES && PROTO_DOWN_TAG_BYTES == SIPHASH_TAG_BYTES,
              "the downlink tag is SipHash-2-4");

void proto_down_key(const uint8_t key[PROTO_KEY_BYTES], uint8_t out[PROTO_DOWN_KEY_BYTES])
{
    uint8_t full[HMAC_SHA256_TAG_BYTES];
    hmac_sha256(key, PROTO_KEY_BYTES, PROTO_DOWN_KEY_LABEL, sizeof PROTO_DOWN_KEY_LABEL - 1u, full);
    memcpy(out, full, PROTO_DOWN_KEY_BYTES);
    memset(full, 0, sizeof full);
}

void proto_down_tag(const uint8_t down_key[PROTO_DOWN_KEY_BYTES], const uint8_t *raw, size_t n,
                    uint8_t tag[PROTO_DOWN_TAG_BYTES])
{
    uint64_t t = siphash24(down_key, raw, n);
    for (unsigned i = 0; i < PROTO_DOWN_TAG_BYTES; ++i) tag[i] = (uint8_t)(t >> (8u * i));
}

int proto_frame_raw(uint8_t *raw, size_t len, uint8_t *out, size_t cap)
{
    size_t at = len + PROTO_CRC_BYTES;
    if (cap < proto_cobs_overhead(at) + at + 1u) return PROTO_RC_NOSPACE;
    uint32_t crc;
    int enc = proto_cobs_encode_crc32c(raw, len, out, cap - 1u, &crc);
    if (enc < 0) return PROTO_RC_NOSPACE;
    store_le32(raw + len, crc);
    out[enc] = 0;
    return enc + 1;
}

/* Truncated tag over signed_part; equal-time comparison so timing leaks no tag bytes. */
static int tag_matches(const proto_params_t *p, const uint8_t *signed_part, size_t n, const uint8_t *tag)
{
    uint8_t full[HMAC_SHA256_TAG_BYTES];
    frame_mac(p, signed_part, n, full);
    uint8_t diff = 0;
    for (unsigned i = 0; i < PROTO_TAG_BYTES; ++i) diff |= (uint8_t)(full[i] ^ tag[i]);
    return diff == 0;
}

/* The checks after the CRC and before the tag: channel, direction, room for an auth block.
 * Returns the channel (>= 0) or PROTO_RC(kind), counted. */
static int head_checks(const proto_params_t *p, proto_counters_t *counters, const uint8_t *frame, size_t len)
{
    int ch = proto_channel_from_id(frame[0]);
    if (ch < 0) return count_err(counters, PROTO_ERR_UNKNOWN_CHANNEL);
    const proto_channel_info_t *info = &proto_channel_table[ch];
    if (info->direction != (uint8_t)p->rx_direction) {
        return count_err(counters, PROTO_ERR_DIRECTION);
    }
    if (info->is_signed && (!p->key_valid || len - PROTO_CRC_BYTES - 1u < PROTO_AUTH_BYTES)) {
        return count_err(counters, PROTO_ERR_AUTH);
    }
    return ch;
}

static uint32_t load_be32(const uint8_t *b)
{
    return (uint32_t)b[0] << 24 | (uint32_t)b[1] << 16 | (uint32_t)b[2] << 8 | b[3];
}

static uint64_t load_be64(const uint8_t *b) { return (uint64_t)load_be32(b) << 32 | load_be32(b + 4); }

int proto_heartbeat_decode(const uint8_t *buf, size_t len, proto_msg_t *out)
{
    if (len < 8u || load_be64(buf) != proto_channel_fingerprint(PROTO_CH_GS_HEARTBEAT)) return -1;
    if (len != proto_channel_table[PROTO_CH_GS_HEARTBEAT].lcm_bytes) return -2;
    out->channel = PROTO_CH_GS_HEARTBEAT;
    out->u.gs_heartbeat.utime = (int64_t)load_be64(buf + 8);
    out->u.gs_heartbeat.seq = (int32_t)load_be32(buf + 16);
    out->u.gs_heartbeat.boot_id = (int32_t)load_be32(buf + 20);
    return 0;
}

/* After a good tag (signed channels): the replay check, then the LCM decode. With `held`
 * (a receiver that decides on a signed frame itself, proto_rx_state_t.hold_signed) an
 * authentic, fresh signed frame moves no window: its counter goes to *held and PROTO_RX_HELD
 * is returned. */
static int finish_frame(proto_replay_state_t *replay, proto_counters_t *counters, const uint8_t *frame, size_t len,
                        int ch, proto_msg_t *out, uint64_t *held)
{
    const proto_channel_info_t *info = &proto_channel_table[ch];
    size_t body_len = len - PROTO_CRC_BYTES - 1u;
    uint64_t counter = 0;
    if (info->is_signed) {
        size_t tag_at = len - PROTO_CRC_BYTES - PROTO_TAG_BYTES;
        counter = load_le64(frame + tag_at - PROTO_COUNTER_BYTES);
        const uint32_t sender = proto_counter_sender(counter);
        if (sender >= PROTO_SENDERS || counter <= replay->window[sender]) return count_err(counters, PROTO_ERR_REPLAY);
        for (unsigned i = 0; i < PROTO_AHEAD_MEMORY; ++i)
            if (replay->ahead[i] == counter) return count_err(counters, PROTO_ERR_REPLAY);
        body_len -= PROTO_AUTH_BYTES;
    }
    int rc = ch == PROTO_CH_GS_HEARTBEAT ? proto_heartbeat_decode(frame + 1, body_len, out)
                                         : proto_lcm_decode((proto_channel_t)ch, frame + 1, body_len, out);
    if (rc == -1) return count_err(counters, PROTO_ERR_FINGERPRINT);
    if (rc != 0) return count_err(counters, PROTO_ERR_DECODE);
    if (info->is_signed) {
        if (held != NULL) {
            *held = counter;
            return PROTO_RX_HELD;
        }
        proto_replay_advance(replay, counter);
    }
    counters->frames_ok++;
    return 0;
}

void proto_replay_advance(proto_replay_state_t *replay, uint64_t counter)
{
    const uint32_t sender = proto_counter_sender(counter);
    if (sender >= PROTO_SENDERS) return;
    if (counter > replay->window[sender]) replay->window[sender] = counter;
    if (proto_counter_time(counter) >= proto_counter_time(replay->last_counter)) replay->last_counter = counter;
}

void proto_rx_accept_held(proto_rx_state_t *st)
{
    proto_replay_advance(&st->replay, st->held_counter);
    st->counters.frames_ok++;
}

void proto_rx_refuse_held(proto_rx_state_t *st, proto_err_t why)
{
    (void)count_err(&st->counters, why);
    if (why != PROTO_ERR_CLOCK_AHEAD) return;
    st->replay.ahead[st->replay.ahead_next] = st->held_counter;
    st->replay.ahead_next = (uint8_t)((st->replay.ahead_next + 1u) % PROTO_AHEAD_MEMORY);
}

int proto_dispatch(const proto_params_t *p, proto_replay_state_t *replay, proto_counters_t *counters,
                   const uint8_t *frame, size_t len, proto_msg_t *out)
{
    if (len > PROTO_FRAME_MAX) return count_err(counters, PROTO_ERR_OVERSIZE);
    if (len < 1u + PROTO_CRC_BYTES) return count_err(counters, PROTO_ERR_RUNT);
    size_t crc_at = len - PROTO_CRC_BYTES;
    if (proto_crc32c(0, frame, crc_at) != load_le32(frame + crc_at)) {
        return count_err(counters, PROTO_ERR_CRC);
    }
    int ch = head_checks(p, counters, frame, len);
    if (ch < 0) return ch;
    if (proto_channel_table[ch].is_signed) {
        size_t tag_at = crc_at - PROTO_TAG_BYTES;
        if (!tag_matches(p, frame, tag_at, frame + tag_at)) {
            return count_err(counters, PROTO_ERR_AUTH);
        }
    }
    return finish_frame(replay, counters, frame, len, ch, out, NULL);
}

/* The sliced checks of the frame in st->buf (proto_rx_run). */
enum { JOB_CRC = 1, JOB_INNER, JOB_OUTER, JOB_FINISH };
#define JOB_BLOCK_UNITS  8u  /* building and loading a block: ~8 rounds' worth */
#define JOB_FINISH_UNITS 16u /* the tag compared, the LCM decoded, the window checked: a call of its own */

static bool mac_precomputed(const proto_params_t *p)
{
    return p->mac_ready && memcmp(p->mac_key, p->key, PROTO_KEY_BYTES) == 0;
}

/* Block j of the inner hash's padded message (the message is frame[0..mlen), after the key's
 * ipad block: the length field counts 64 + mlen bytes). */
static void inner_block(const uint8_t *m, size_t mlen, size_t j, uint8_t blk[SHA256_BLOCK_BYTES])
{
    size_t base = SHA256_BLOCK_BYTES * j;
    size_t have = base < mlen ? mlen - base : 0u;
    if (have > SHA256_BLOCK_BYTES) have = SHA256_BLOCK_BYTES;
    memcpy(blk, m + base, have);
    memset(blk + have, 0, SHA256_BLOCK_BYTES - have);
    if (base + have == mlen && have < SHA256_BLOCK_BYTES && mlen >= base) blk[have] = 0x80u;
    size_t nb = (mlen + 9u + SHA256_BLOCK_BYTES - 1u) / SHA256_BLOCK_BYTES;
    if (j == nb - 1u) {
        uint64_t bits = (uint64_t)(SHA256_BLOCK_BYTES + mlen) * 8u;
        for (unsigned i = 0; i < 8; ++i) blk[SHA256_BLOCK_BYTES - 1u - i] = (uint8_t)(bits >> (8u * i));
    }
}

static int finished(int rc) { return rc == 0 ? 1 : rc; }

static uint64_t *held_at(proto_rx_state_t *st) { return st->hold_signed ? &st->held_counter : NULL; }

/* Whether the job may take a step of `need` units now: with that much left (spent), or, once
 * a call could not, in the next call whatever its budget (so any budget makes progress, and a
 * budget of at least `need` is never overspent). */
static int job_afford(proto_job_t *j, uint32_t *units, uint32_t need)
{
    if (*units >= need) {
        *units -= need;
        j->wait = 0;
        return 1;
    }
    if (!j->wait) {
        j->wait = 1;
        return 0;
    }
    *units = 0;
    j->wait = 0;
    return 1;
}

/* Runs the job as far as *units allow. Returns 1 (out filled), PROTO_RC(kind) (counted), or
 * 0 when the budget ran out first. */
static int job_run(proto_rx_state_t *st, const proto_params_t *p, proto_msg_t *out, uint32_t *units)
{
    proto_job_t *j = &st->job;
    const uint8_t *frame = st->buf;
    const size_t len = j->len;
    const size_t crc_at = len - PROTO_CRC_BYTES;
    const size_t tag_at = crc_at - PROTO_TAG_BYTES;
    if (j->stage == JOB_CRC) {
        while (j->pos < crc_at) {
            if (*units == 0u) return 0;
            size_t k = crc_at - j->pos;
            if (*units < (k + 3u) / 4u) k = 4u * (size_t)*units; /* no overflow: *units < 400 here */
            j->crc = proto_crc32c(j->crc, frame + j->pos, k);
            j->pos = (uint16_t)(j->pos + k);
            *units -= (uint32_t)((k + 3u) / 4u);
        }
        if (j->crc != load_le32(frame + crc_at)) return count_err(&st->counters, PROTO_ERR_CRC);
        int ch = head_checks(p, &st->counters, frame, len);
        if (ch < 0) return ch;
        j->ch = (uint8_t)ch;
        if (!proto_channel_table[ch].is_signed) {
            return finished(finish_frame(&st->replay, &st->counters, frame, len, ch, out, held_at(st)));
        }
        if (!mac_precomputed(p)) { /* no precomputed key blocks: the tag check runs whole */
            if (!tag_matches(p, frame, tag_at, frame + tag_at)) return count_err(&st->counters, PROTO_ERR_AUTH);
            return finished(finish_frame(&st->replay, &st->counters, frame, len, ch, out, held_at(st)));
        }
        j->stage = JOB_INNER;
        j->pos = 0;
        j->in_block = 0;
        memcpy(j->h, p->mac.inner, sizeof j->h);
    }
    uint8_t blk[SHA256_BLOCK_BYTES];
    const size_t nb = (tag_at + 9u + SHA256_BLOCK_BYTES - 1u) / SHA256_BLOCK_BYTES;
    while (j->stage == JOB_INNER || j->stage == JOB_OUTER) {
        if (*units == 0u) return 0;
        if (!j->in_block) {
            if (j->stage == JOB_INNER) {
                inner_block(frame, tag_at, j->pos, blk);
            } else { /* outer: the inner digest, padded; 64 + 32 bytes = 768 bits */
                memset(blk, 0, sizeof blk);
                for (unsigned i = 0; i < 8; ++i) store_be32(blk + 4u * i, j->inner_digest[i]);
                blk[SHA256_DIGEST_BYTES] = 0x80u;
                blk[62] = 0x03u;
            }
            if (!job_afford(j, units, JOB_BLOCK_UNITS)) return 0;
            sha256_rounds_begin(&j->r, j->h, blk);
            j->in_block = 1;
            continue;
        }
        if (!job_afford(j, units, 8u)) return 0;
        (void)sha256_rounds_run(&j->r, 8u); /* eight rounds */
        if (j->r.t < 64u) continue;
        sha256_rounds_end(&j->r, j->h);
        j->in_block = 0;
        if (j->stage == JOB_INNER) {
            if (++j->pos < nb) continue;
            memcpy(j->inner_digest, j->h, sizeof j->inner_digest);
            memcpy(j->h, p->mac.outer, sizeof j->h);
            j->stage = JOB_OUTER;
            continue;
        }
        j->stage = JOB_FINISH;
    }
    if (j->stage == JOB_FINISH) {
        if (!job_afford(j, units, JOB_FINISH_UNITS)) return 0;
        uint8_t tag[8];
        store_be32(tag, j->h[0]);
        store_be32(tag + 4, j->h[1]);
        uint8_t diff = 0;
        for (unsigned i = 0; i < PROTO_TAG_BYTES; ++i) diff |= (uint8_t)(tag[i] ^ frame[tag_at + i]);
        j->stage = 0;
        if (diff != 0) return count_err(&st->counters, PROTO_ERR_AUTH);
        return finished(finish_frame(&st->replay, &st->counters, frame, len, j->ch, out, held_at(st)));
    }
    return -1; /* unreachable: every stage returns above */
}

/* A complete frame of len bytes is in st->buf: the cheap size checks, then its job. */
static int job_start(proto_rx_state_t *st, size_t len)
{
    if (len > PROTO_FRAME_MAX) return count_err(&st->counters, PROTO_ERR_OVERSIZE);
    if (len < 1u + PROTO_CRC_BYTES) return count_err(&st->counters, PROTO_ERR_RUNT);
    memset(&st->job, 0, sizeof st->job);
    st->job.active = 1;
    st->job.stage = JOB_CRC;
    st->job.len = (uint16_t)len;
    return 0;
}

/* A cut frame's head is handed out for PROTO_CUT_UNITS: now if that much is left, else at the
 * start of the next call (st->buf keeps it: no byte is taken meanwhile). */
static int cut_out(proto_rx_state_t *st, uint32_t *units, size_t *consumed, size_t i)
{
    *consumed = i;
    if (*units >= PROTO_CUT_UNITS) {
        *units -= PROTO_CUT_UNITS;
        return PROTO_RX_CUT;
    }
    st->cut_held = 1;
    return 0;
}

int proto_rx_run(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, size_t *consumed,
                 proto_msg_t *out, uint32_t *units)
{
    size_t i = 0;
    if (st->cut_held) {
        st->cut_held = 0;
        *units -= *units < PROTO_CUT_UNITS ? *units : PROTO_CUT_UNITS;
        *consumed = 0;
        return PROTO_RX_CUT;
    }
    for (;;) {
        if (st->job.active) {
            int rc = job_run(st, p, out, units);
            if (rc == 0) break; /* the budget is spent; the frame stays in buf */
            st->job.active = 0;
            if (rc == 1) {
                *consumed = i;
                return 1;
            }
            if (rc == PROTO_RX_HELD) {
                *consumed = i;
                return PROTO_RX_HELD;
            }
        }
        if (i >= n) break;
        if (st->discarding) {
            /* nothing to decode up to the delimiter, which ends the discard: a unit per
             * PROTO_SKIP_BYTES_PER_UNIT bytes scanned */
            size_t span = n - i;
            if ((span + PROTO_SKIP_BYTES_PER_UNIT - 1u) / PROTO_SKIP_BYTES_PER_UNIT > *units)
                span = (size_t)*units * PROTO_SKIP_BYTES_PER_UNIT;
            const uint8_t *z = memchr(in + i, 0, span);
            const size_t scanned = z != NULL ? (size_t)(z - in) + 1u - i : span;
            const uint32_t cost = (uint32_t)((scanned + PROTO_SKIP_BYTES_PER_UNIT - 1u) / PROTO_SKIP_BYTES_PER_UNIT);
            *units -= cost < *units ? cost : *units;
            if (z == NULL) {
                i += span; /* all of it, or the budget is spent */
                break;
            }
            i = (size_t)(z - in);
        } else if (*units == 0u) {
            break;
        } else if (st->block_left != 0u && in[i] != 0u && st->len < PROTO_FRAME_MAX) {
            /* inside a block: its data bytes as a run (what proto_deframe_byte does one by one),
             * a unit each, up to a zero, the block's end, the frame's room, the budget, and for
             * a frame that may be cut, its head */
            size_t k = n - i;
            if (k > st->block_left) k = st->block_left;
            if (k > *units) k = *units;
            if (k > (size_t)(PROTO_FRAME_MAX - st->len)) k = (size_t)(PROTO_FRAME_MAX - st->len);
            const int may_cut = st->skip_id != 0u && (st->len == 0u || st->buf[0] == st->skip_id);
            if (may_cut && st->len < st->skip_head && k > (size_t)(st->skip_head - st->len))
                k = (size_t)(st->skip_head - st->len);
            size_t c = 0;
            while (c < k && in[i + c] != 0u) {
                st->buf[st->len + c] = in[i + c];
                c++;
            }
            st->len = (uint16_t)(st->len + c);
            st->block_left = (uint8_t)(st->block_left - c);
            *units -= (uint32_t)c;
            i += c;
            if (st->skip_id != 0u && st->buf[0] == st->skip_id && st->len >= st->skip_head) {
                st->discarding = 1;
                return cut_out(st, units, consumed, i);
            }
            continue;
        } else {
            (*units)--; /* one byte through the deframer */
        }
        int len = proto_deframe_byte(st, in[i++]);
        if (st->skip_id != 0u && st->len > 0u && st->buf[0] == st->skip_id) {
            if (len > 0 || (st->in_frame && !st->discarding && st->len >= st->skip_head)) {
                if (len <= 0) st->discarding = 1; /* else the frame ended before its head did */
                return cut_out(st, units, consumed, i);
            }
            continue;
        }
        if (len > 0) (void)job_start(st, (size_t)len);
    }
    *consumed = i;
    return 0;
}

int proto_rx_step(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, size_t *consumed,
                  proto_msg_t *out)
{
    uint32_t units = UINT32_MAX;
    return proto_rx_run(st, p, in, n, consumed, out, &units);
}

int proto_encode_frame(const proto_params_t *p, const proto_msg_t *msg, uint64_t counter, uint8_t *out, size_t cap)
{
    if ((unsigned)msg->channel >= PROTO_CH_COUNT) return PROTO_RC_BADARG;
    const proto_channel_info_t *info = &proto_channel_table[msg->channel];
    if (info->is_signed && !p->key_valid) return PROTO_RC_NOKEY;
    size_t raw_len = 1u + info->lcm_bytes + (info->is_signed ? PROTO_AUTH_BYTES : 0u) + PROTO_CRC_BYTES;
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
    /* CRC and COBS in one pass; the CRC's bytes go from a register into the encoding (raw's
     * CRC slot is never written: the encoding overwrites it) */
    int enc = proto_cobs_encode_crc32c(raw, at, out, cap - 1u, NULL);
    if (enc < 0) return PROTO_RC_NOSPACE;
    out[enc] = 0;
    return enc + 1;
}
