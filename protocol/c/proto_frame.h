/* Serial frame codec of the firmware: streaming COBS deframer, dispatcher (CRC, channel,
 * auth, replay, LCM decode) and frame encoder. Spec: protocol/framing.md. */
#ifndef AEROCTL_PROTO_FRAME_H
#define AEROCTL_PROTO_FRAME_H

#include <stddef.h>
#include <stdint.h>

#include "hmac_sha256.h"
#include "proto_channels.h" /* generated: build/gen/proto/ */

/* Why a received frame was dropped. Order is the wire-visible counter order; the Python
 * twin is aeroctl.link.framing.ErrorKind. */
typedef enum {
    PROTO_ERR_COBS,            /* delimiter inside a COBS block */
    PROTO_ERR_OVERSIZE,        /* more than PROTO_FRAME_MAX decoded bytes */
    PROTO_ERR_RUNT,            /* shorter than id + CRC */
    PROTO_ERR_CRC,             /* CRC-32C mismatch */
    PROTO_ERR_UNKNOWN_CHANNEL, /* id not in the channel table */
    PROTO_ERR_DIRECTION,       /* channel not meant for this receiver */
    PROTO_ERR_FINGERPRINT,     /* LCM fingerprint is not the channel's type */
    PROTO_ERR_DECODE,          /* LCM payload of the wrong length */
    PROTO_ERR_AUTH,            /* signed channel: no auth block, no key, or bad tag */
    PROTO_ERR_REPLAY,          /* signed channel: counter not above its sender's last accepted */
    PROTO_ERR_CLOCK_AHEAD,     /* signed channel: signed later than the receiver's time allows */
    PROTO_ERR_COUNT
} proto_err_t;

/* Name of an error kind ("crc", ...), "?" when out of range. */
const char *proto_err_name(proto_err_t e);

/* Return code of a function that failed with error kind e: -(1 + e). */
#define PROTO_RC(e) (-1 - (int)(e))
/* Encoder-side failures (not counted). */
#define PROTO_RC_NOSPACE (-100) /* output buffer too small */
#define PROTO_RC_NOKEY   (-101) /* signed channel but the params hold no key */
#define PROTO_RC_BADARG  (-102) /* channel out of range */

/* Per-kind counters; the caller owns them (telemetry reports them). Wrap at 2^32. */
typedef struct {
    uint32_t frames_ok;
    uint32_t err[PROTO_ERR_COUNT];
} proto_counters_t;

/* Replay protection of signed channels, one window per sender (as MAVLink 2 signing keeps a
 * timestamp per link id). A counter is `sender << PROTO_SENDER_SHIFT | time`: the top byte
 * names the sender (a clock: the tools of one PC, the bridge's heartbeat), the low 56 bits are
 * its signing time in microseconds. A frame is accepted only above its sender's window, so
 * one sender's clock never refuses another's frames; a sender id >= PROTO_SENDERS has no
 * window (PROTO_ERR_REPLAY). Windows are zero after boot, so counter 0 is never accepted;
 * persist them (firmware/core/replay_store.h) if reboot replays matter. The top byte 15 is
 * no sender's (the replay store keeps the boot counter under it).
 *
 * The receiver's own time (how far ahead of it a counter may be) is the receiver's policy: with
 * proto_rx_state_t.hold_signed an authentic fresh signed frame is returned as PROTO_RX_HELD
 * and moves no window until the receiver accepts it (proto_rx_accept_held) or refuses it
 * (proto_rx_refuse_held). A counter refused as PROTO_ERR_CLOCK_AHEAD is remembered in `ahead`,
 * and a frame with a remembered counter is refused as a replay for good: once the receiver's
 * time has passed it, a recorded copy of the refused frame is not accepted late. */
#define PROTO_SENDERS           15u
#define PROTO_SENDER_SHIFT      56u
#define PROTO_COUNTER_TIME_MASK ((UINT64_C(1) << PROTO_SENDER_SHIFT) - 1u)
#define PROTO_AHEAD_MEMORY      8u
typedef struct {
    uint64_t last_counter;              /* the accepted counter of the latest signing time, any sender */
    uint64_t window[PROTO_SENDERS];     /* per sender: its last accepted counter */
    uint64_t ahead[PROTO_AHEAD_MEMORY]; /* counters refused as PROTO_ERR_CLOCK_AHEAD */
    uint8_t ahead_next;
} proto_replay_state_t;

/* The sender id and the time part of a counter. */
static inline uint32_t proto_counter_sender(uint64_t counter) { return (uint32_t)(counter >> PROTO_SENDER_SHIFT); }
static inline uint64_t proto_counter_time(uint64_t counter) { return counter & PROTO_COUNTER_TIME_MASK; }

/* Link configuration (const, from the board config / key record). */
typedef struct {
    proto_direction_t rx_direction; /* channels accepted: PROTO_DIR_UP on the firmware */
    uint8_t key_valid;              /* 0: every signed frame is refused (PROTO_ERR_AUTH) */
    uint8_t key[PROTO_KEY_BYTES];   /* per-rig HMAC key */
    /* proto_params_set_key: the key's HMAC blocks precomputed (half the cost of a short
     * frame's tag), used only while `key` still equals mac_key; else the plain HMAC */
    uint8_t mac_ready;
    uint8_t mac_key[PROTO_KEY_BYTES];
    hmac_sha256_pre_t mac;
} proto_params_t;

/* Sets the key (key_valid = 1) and precomputes its HMAC blocks (two SHA-256 compressions). */
void proto_params_set_key(proto_params_t *p, const uint8_t key[PROTO_KEY_BYTES]);

/* The checks of one complete frame in slices (proto_rx_run): CRC, then (signed channels,
 * precomputed key blocks) the HMAC's inner blocks and its outer block, round by round. */
typedef struct {
    uint8_t active;   /* buf holds a complete frame whose checks are under way */
    uint8_t stage;    /* CRC, inner blocks, outer block */
    uint8_t ch;       /* the channel, once the head checks passed */
    uint8_t in_block; /* r holds a block whose rounds are under way */
    uint8_t wait;     /* the next step did not fit the last call's budget: the next call takes it */
    uint16_t len;     /* frame length */
    uint16_t pos;     /* CRC: bytes summed; inner: next block */
    uint32_t crc;     /* running CRC-32C */
    uint32_t h[8];    /* chaining value of the hash under way */
    uint32_t inner_digest[8];
    sha256_rounds_t r;
} proto_job_t;

/* Receiver state: deframer buffer and position, replay state, counters. */
typedef struct {
    uint8_t buf[PROTO_FRAME_MAX]; /* decoded bytes of the frame being received */
    uint16_t len;                 /* bytes in buf */
    uint8_t block_left;           /* data bytes left in the current COBS block */
    uint8_t block_code;           /* code byte of the current block, 0 = none yet */
    uint8_t in_frame;             /* a byte other than a delimiter since the last one */
    uint8_t discarding;           /* after an error: drop bytes up to the next delimiter */
    uint8_t skip_id;              /* frames of this channel id are cut short unverified (0: none) */
    uint16_t skip_head;           /* decoded bytes kept of such a frame, id included (1..PROTO_FRAME_MAX) */
    uint8_t hold_signed;          /* 1: an accepted signed frame is returned as PROTO_RX_HELD */
    uint8_t cut_held;             /* a cut head waits in buf for the next call (PROTO_CUT_UNITS) */
    uint64_t held_counter;        /* the counter of the frame PROTO_RX_HELD returned */
    proto_replay_state_t replay;
    proto_counters_t counters;
    proto_job_t job;
} proto_rx_state_t;

void proto_rx_init(proto_rx_state_t *st);

/* Feed one received byte to the deframer. Returns the length (> 0) of a complete de-COBSed
 * frame now in st->buf (valid until the next byte is fed), 0 when no frame is complete, or
 * PROTO_RC(kind) after a framing error, which is counted (COBS, OVERSIZE, or RUNT for an
 * empty frame). */
int proto_deframe_byte(proto_rx_state_t *st, uint8_t byte);

/* Check and decode one complete de-COBSed frame: length, CRC, channel, direction, auth tag
 * and replay counter (signed channels: above its sender's window, not a remembered clock-ahead
 * one), LCM fingerprint and length. On success fills out and returns 0 (and advances the
 * sender's window and replay->last_counter for signed channels); otherwise counts the error
 * kind in counters and returns PROTO_RC(kind). out is unspecified on error. */
int proto_dispatch(const proto_params_t *p, proto_replay_state_t *replay, proto_counters_t *counters,
                   const uint8_t *frame, size_t len, proto_msg_t *out);

/* proto_lcm_decode(PROTO_CH_GS_HEARTBEAT, ...) by the type's fixed layout (fingerprint, then
 * utime, seq, boot_id big-endian): the same return codes and the same *out, without the
 * generated decoder's per-field calls and second fingerprint check (~200 ARM instructions a
 * heartbeat, the largest piece of a heartbeat's finishing tick). The frame checks use it;
 * test_proto_frame.c compares it with the generated decoder over random bytes and lengths. */
int proto_heartbeat_decode(const uint8_t *buf, size_t len, proto_msg_t *out);

/* Consume bytes in[0..n) until one message is accepted. Returns 1 with *out filled and
 * *consumed = bytes used (call again with the rest), or 0 when all n bytes are used and no
 * message completed. This is what the app calls each tick with the received bytes.
 *
 * Early cut (st->skip_id != 0): a frame whose channel id is skip_id is neither checked (CRC)
 * nor authenticated nor decoded. Once its first skip_head decoded bytes are in (or the frame
 * ends before that), proto_rx_step returns PROTO_RX_CUT with *consumed set; st->buf[0..
 * st->len) then holds those unverified bytes (until the next call), and the rest of the frame
 * up to its delimiter is dropped as it arrives. Bytes dropped after an error or a cut are
 * skipped with memchr, not decoded one by one. Nothing of the receiver's state but the
 * deframer position changes (no counter, no replay state). */
#define PROTO_RX_CUT 2
/* With st->hold_signed: a signed frame that passed every check (tag, window, decode) is
 * returned as PROTO_RX_HELD with *out decoded and st->held_counter its counter; nothing is
 * counted and no window moves until the caller, before the next call, either accepts it
 * (proto_rx_accept_held: the window moves, frames_ok counts it) or refuses it
 * (proto_rx_refuse_held: counted under `why`; PROTO_ERR_CLOCK_AHEAD also remembers the
 * counter in replay.ahead). */
#define PROTO_RX_HELD 3
void proto_rx_accept_held(proto_rx_state_t *st);
void proto_rx_refuse_held(proto_rx_state_t *st, proto_err_t why);
/* Raise `counter`'s sender window to it (never lowers; no sender: ignored), and last_counter
 * when its time part is not below last_counter's. */
void proto_replay_advance(proto_replay_state_t *replay, uint64_t counter);

/* proto_rx_step with a work budget: *units is what this call may spend, decremented by what
 * it spent. A unit is about one SHA-256 round (~40 Cortex-M4 instructions): one byte through
 * the deframer, 4 bytes of CRC, one round (8 rounds a step), 8 to set up a block, 16 to finish
 * a signed frame (tag compare, decode, window); bytes skipped after an error or a cut (memchr)
 * cost one per PROTO_SKIP_BYTES_PER_UNIT; a cut head PROTO_CUT_UNITS. A step that does not fit what is left waits for the
 * next call, which takes it whatever its budget: a budget of 16 or more is never overspent,
 * and any budget makes progress. A complete frame's checks (CRC, then for a signed
 * channel the HMAC from the key's precomputed blocks, proto_params_set_key) run in slices
 * across calls: when the budget runs out, it returns 0 with *consumed = the bytes used so far
 * (< n, or n with a frame still being checked); call again with the rest, e.g. next tick. The
 * results are those of proto_rx_step for any budget. Without precomputed blocks a tag is
 * checked whole once its CRC passed. */
#define PROTO_SKIP_BYTES_PER_UNIT 24u
#define PROTO_CUT_UNITS           16u /* a cut frame's head handed out (the caller's answer to it) */
int proto_rx_run(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, size_t *consumed,
                 proto_msg_t *out, uint32_t *units);
int proto_rx_step(proto_rx_state_t *st, const proto_params_t *p, const uint8_t *in, size_t n, size_t *consumed,
                  proto_msg_t *out);

/* Build the wire frame of msg into out: COBS(id | LCM | [counter | tag] | CRC) + 0x00.
 * `counter` is used only on signed channels and must be strictly increasing per key.
 * Returns the byte count written (delimiter included), or PROTO_RC_NOSPACE / _NOKEY /
 * _BADARG. cap >= PROTO_WIRE_MAX always suffices. */
int proto_encode_frame(const proto_params_t *p, const proto_msg_t *msg, uint64_t counter, uint8_t *out, size_t cap);

/* Downlink authentication (protocol/framing.md): ack_t and status_t end in an 8-byte tag,
 * SipHash-2-4 under a 128-bit downlink key over the frame's channel id and every LCM byte
 * before the tag. The downlink key is derived from the rig key once, at boot (an HMAC: ~4
 * SHA-256 compressions, too heavy for an armed tick); the per-message SipHash is cheap and the
 * link spreads it over ticks (firmware/core/link.h, "Downlink tags"). */
#define PROTO_DOWN_KEY_BYTES 16u
#define PROTO_DOWN_TAG_BYTES 8u
/* HMAC-SHA256(rig key, PROTO_DOWN_KEY_LABEL)[0:16]. */
#define PROTO_DOWN_KEY_LABEL "aeroctl downlink tag key v1"
void proto_down_key(const uint8_t key[PROTO_KEY_BYTES], uint8_t out[PROTO_DOWN_KEY_BYTES]);
/* The tag of raw[0..n) = id | LCM bytes before the tag, as 8 bytes little endian. */
void proto_down_tag(const uint8_t down_key[PROTO_DOWN_KEY_BYTES], const uint8_t *raw, size_t n,
                    uint8_t tag[PROTO_DOWN_TAG_BYTES]);
/* The wire frame of an already built raw frame `id | body` (len bytes): CRC appended in
 * raw[len..len+4) (the caller leaves room), COBS, delimiter. Returns the bytes written to out or
 * PROTO_RC_NOSPACE. */
int proto_frame_raw(uint8_t *raw, size_t len, uint8_t *out, size_t cap);

/* Worst-case wire bytes of one frame: COBS overhead and the delimiter included. */
#define PROTO_WIRE_MAX (PROTO_FRAME_MAX + (PROTO_FRAME_MAX + 253u) / 254u + 1u)

#endif
