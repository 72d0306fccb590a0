/* Link layer: received frames -> app_cmd_t for the next app_step(), app_out_t -> framed acks/status/telemetry. */
#ifndef AEROCTL_LINK_H
#define AEROCTL_LINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "app.h"
#include "proto_cobs.h"
#include "proto_frame.h"
#include "siphash.h"

/*
 * Tick protocol (board glue; the same on every board):
 *
 *     n = board_read_link_bytes(buf, link_rx_space(&ls));   // never more than the link can hold
 *     link_rx(&ls, &lp, buf, n);                            // also call with n = 0 every tick
 *     link_fill_in(&ls, &in);                               // in.cmds / in.n_cmds
 *     app_step(&app, &ap, &in, &out);
 *     link_tx(&ls, &lp, &app, &ap, &out, in.tick, time_us);         // acks, status, telemetry -> outbox
 *     n = link_tx_peek(&ls, &bytes);
 *     link_tx_consume(&ls, board_write_link_bytes(bytes, n));
 *     if (link_test_end(&ls, &code)) board_exit(code);
 *
 * Received bytes land in an inbox (LINK_RX_BUF bytes). While the rig is not disarmed and
 * rx_units is set, link_rx does at most that much work per call (proto_rx_run: bytes through
 * the deframer, CRC, HMAC rounds); the rest waits in the inbox and a frame's checks go on in
 * the next call, so no armed tick pays for a whole frame's HMAC. Decoding stops for the tick once
 * APP_MAX_CMDS_PER_TICK requests are queued, a gain entry is queued (one per tick: the entry
 * buffer is the link's) or a HIL sensor frame waits to be taken; the rest stays in the inbox
 * for the next tick, so nothing is dropped by the link itself (the board ring may).
 *
 * Wire -> app mapping (protocol/command_t.lcm):
 *   OP_ARM -> APP_CMD_ARM, but only if expect_gain_set_hash is the active set (else
 *   NACK_HASH_MISMATCH without reaching the app) and expect_rig_model_hash is all zero or the
 *   board's rig model (else NACK_RIG_MISMATCH); OP_DISARM -> APP_CMD_DISARM;
 *   OP_SELECT_AIRSPEED -> APP_CMD_SET_AIRSPEED; OP_EXCITE_START -> APP_CMD_EXC_START
 *   (EXCITE_STEP/CHIRP/SINE; SINE is a chirp with f1 = f0); OP_EXCITE_STOP; OP_SET_DECIMATION;
 *   OP_SAVE_GAINS; OP_COMMIT_GAINS -> APP_CMD_COMMIT_GAINS, but only if expect_rig_model_hash
 *   is the board's rig model (else NACK_RIG_MISMATCH, all zero included: the staged set stays
 *   staged and inactive); OP_STATUS: a status_t now (acked by the link); OP_TEST_END: only
 *   with emulator_ops (else NACK_UNKNOWN_OP) and never while armed (NACK_BAD_STATE, also when
 *   an ARM of the same tick armed), acked, then link_test_end() reports entry_index as the
 *   exit code; OP_SELECT_ENTRY: NACK_UNKNOWN_OP (the schedule entry follows the airspeed only).
 *   gain_entry_t while not disarmed (or after an ARM queued in the same tick): cut after its
 *   head, before CRC, HMAC or decoding, and answered NACK_BAD_STATE with the head's seq (a
 *   head that is not a gain_entry_t is dropped; entries_cut_*); the ack is not remembered.
 *   gain_entry_t while disarmed: wire digest checked (NACK_DIGEST_MISMATCH), sizes/formats checked
 *   (NACK_INVALID_GAINS), copied into a gains_entry_t, gains_entry_finalize(), then
 *   APP_CMD_UPLOAD_ENTRY; staging completes with a separate OP_COMMIT_GAINS.
 *   gs_heartbeat_t -> APP_CMD_HEARTBEAT (not acked). Every command_t / gain_entry_t gets
 *   exactly one ack_t echoing seq, request channel id and op.
 *
 * Retries (the ground station resends a request it got no ack for with a fresh counter and
 * the SAME seq): per request channel (command, gain entry) the link remembers the last
 * request it executed (seq, op) and the ack it sent for it. A valid signed frame (auth and
 * replay checks unchanged) whose seq and op are those of the last request on its channel is
 * not executed again: the remembered ack is queued again, byte for byte (same tick, result,
 * active hash and state as the first time), and counted in retries_answered. So an executed
 * COMMIT_GAINS or ARM whose ack was late or lost is answered OK on retry, not NACKed for
 * "nothing staged" / "already armed". Exception: OP_STATUS has no effect and is executed
 * again (a fresh status_t with a fresh ack). Only the last request per channel is kept: an
 * older seq, or the same seq with another op, is a new request.
 *
 * Tx priorities: the outbox (LINK_TX_BUF bytes) takes acks first; status and telemetry are
 * queued only if LINK_ACK_RESERVE bytes stay free after them, so acks of the next tick always
 * fit while the board drains; a status or telemetry frame that does not fit is dropped and
 * counted. An ack is dropped (and counted) only when the outbox is full of acks, i.e. the
 * link has been dead for several ticks.
 *
 * Downlink tags (protocol/framing.md, "Downlink authentication"): every ack_t and status_t
 * carries tag = SipHash-2-4(downlink key, channel id | LCM bytes before the tag). ack_t echoes
 * the signing counter of the request frame it answers (request_counter; a retry answered with
 * the remembered ack keeps the counter of the try that was executed), status_t the last signed
 * counter accepted (rx_counter), so a tool accepts only an answer to a request it signed and a
 * status sent after it. The downlink key (HMAC-SHA256 of the rig key) is derived in the first
 * link_tx() after link_init(), the boot tick, disarmed. A tagged frame is first built in a
 * tag queue (LINK_TAG_SLOTS) and its SipHash advanced by LINK_TAG_ROUNDS_PER_TICK rounds per
 * link_tx() (2 per 8-byte word, 6 for the last word and the finalisation), so no tick pays for
 * more than that whatever arrives: an ack reaches the outbox LINK_ACK_TAG_TICKS ticks after
 * its request, a status LINK_STATUS_TAG_TICKS. Requests are decoded only while the tag queue
 * has a slot for each of their acks (one slot stays free for the status); the rest waits in the
 * inbox. An accepted TEST_END (never while armed) ends the program: that tick finishes every
 * pending tag at once, so its ack leaves before link_test_end() reports the exit.
 *
 * One link job per armed tick (link_params_t.tick_jobs, the STM32 image in encoder mode): while
 * the rig is not disarmed at a tick's link_rx and the telemetry decimation is at least
 * LINK_JOB_MIN_DECIMATION, the tick does at most one piece of link work,
 * each bounded by a fixed count of units, bytes or rounds, chosen there by a fixed rule:
 *   - a telemetry tick (app_telemetry_due at its link_rx, not right after another) does only
 *     its frame's fields and LCM encoding, into one of LINK_TLM_SLOTS slots;
 *   - otherwise receiving (RX) and sending take turns while both have work, else the one that
 *     has it; receiving goes first while a command's bytes or checks are under way (a DISARM
 *     among them) or a cut entry's bytes are skipped, as long as a telemetry slot stays free
 *     and at most LINK_JOB_URGENT_BACKLOG bytes wait to be handed over. RX: link_rx decodes rx_units units (proto_rx_run, which
 *     never overspends a budget of 16 or more) and ends with the first frame it completes or
 *     cuts (16 units of their own: its answer is built in that tick). Sending hands over first
 *     when more than LINK_JOB_URGENT_BACKLOG bytes wait, else: FRAME, CRC-32C and COBS of
 *     LINK_JOB_FRAME_BYTES raw bytes of the oldest frame waiting (tagged acks and status
 *     first, then telemetry) into the outbox; TAG, LINK_JOB_TAG_ROUNDS SipRounds (a slot's LCM
 *     encoding counts LINK_TAG_ENCODE_ROUNDS), or the staging of one status that fell due
 *     (periodic or requested, it waits for a TAG tick); SEND, link_tx_peek offers at most
 *     LINK_JOB_SEND_BYTES of whole frames.
 * In any other tick link_rx only copies its bytes into the inbox and link_tx_peek offers
 * nothing. A frame goes out whole and in order after its job is done; its wire bytes are those
 * of a frame framed at once. No telemetry frame is lost to the jobs: one whose slot is not free
 * (the queue behind by LINK_TLM_SLOTS frames: a board that takes nothing) frames the oldest at
 * once, and more than half the outbox waiting is offered at once, both over the tick's share
 * (counted: jobs_over). A tick that is disarmed, below LINK_JOB_MIN_DECIMATION, or without
 * tick_jobs (host, HIL), does everything at once as before, first what jobs left waiting.
 *
 * telemetry_t.error_bits / status_t.error_bits: bits 0..7 app_status_bit_t, bits 16..23
 * the safety conditions present (bit 16 + safety_trip_t), bit 30 LINK_BIT_TX_DROPPED
 * (telemetry or status frames were dropped since the last telemetry frame was queued).
 * Counters in telemetry: frames_dropped_count = every rx error kind; crc_error_count;
 * auth_failure_count = auth + replay errors; tick_overrun_count from the app.
 */

#define LINK_RX_BUF         4096u
#define LINK_TX_BUF         4096u
#define LINK_ACK_WIRE_MAX   112u /* an ack_t frame is 98 bytes on the wire (test_link checks) */
#define LINK_ACK_RESERVE    (APP_MAX_CMDS_PER_TICK * LINK_ACK_WIRE_MAX)
#define LINK_STATUS_SHIFT   0
#define LINK_COND_SHIFT     16
#define LINK_BIT_TX_DROPPED (1u << 30)
/* Decoded bytes of a gain-entry frame the link reads when it refuses the entry unverified
 * (not disarmed): channel id, LCM fingerprint, utime, seq (gain_entry_t.lcm field order). */
#define LINK_ENTRY_HEAD (1u + 8u + 8u + 4u)
/* The STM32 firmware's rx_units: at most ~900 Cortex-M4 instructions of receiving per armed
 * tick (make tick-cost: 16 SHA-256 rounds ~704 and the call). A 133-byte command is checked in
 * ~30 ticks of receiving (a DISARM armed acts 42 ticks after its last byte with the link's
 * jobs at telemetry decimation 10, test_link.c), a heartbeat in ~10; the bytes of a gain entry
 * cut while armed cost a unit per PROTO_SKIP_BYTES_PER_UNIT (24: ~550 a tick of skipping). */
#define LINK_RX_UNITS_ARMED 16u
/* One link job per armed tick (link.h): the bytes of each job, from the measured costs
 * (make tick-cost, float, QEMU: framing ~8.6 Cortex-M4 instructions a raw byte of telemetry,
 * the hand-over ~6.6 a byte, receiving's inbox bytes cost a unit each or ~2.8 when skipped). */
#define LINK_JOB_FRAME_BYTES   88u  /* raw bytes framed (CRC-32C + COBS) per FRAME tick */
#define LINK_JOB_TAG_ROUNDS    12u  /* SipRounds per TAG tick ... */
#define LINK_TAG_ENCODE_ROUNDS 8u   /* ... of which a slot's LCM encoding takes this many */
#define LINK_JOB_SEND_BYTES    112u /* wire bytes offered to the board per SEND tick */
#define LINK_TLM_SLOTS         3u   /* telemetry frames (id | LCM) waiting for their frame job */
/* The least telemetry decimation the jobs keep up with: a telemetry frame takes ~5 ticks of
 * jobs (its own, two framing, two hand-overs) and receiving needs about as many. Below it the
 * link does everything at once, as without jobs (over the budget: board README). */
#define LINK_JOB_MIN_DECIMATION 8u
/* unsent bytes from which handing over goes first (and a command's receiving no longer does) */
#define LINK_JOB_URGENT_BACKLOG (3u * LINK_JOB_SEND_BYTES)
#define LINK_TLM_RAW            (1u + PROTO_LCM_BYTES_TELEMETRY)
/* link_state_t.job and .fj */
enum { LINK_JOB_NONE, LINK_JOB_RX, LINK_JOB_SEND, LINK_JOB_FRAME, LINK_JOB_TAG };
enum { LINK_FJ_NONE, LINK_FJ_TAG, LINK_FJ_TLM };
#define LINK_PRBS_SEED           0xACE1u /* EXCITE_PRBS: the LFSR seed (fixed: the input is repeatable) */
#define LINK_TAG_SLOTS           (APP_MAX_CMDS_PER_TICK + 2u) /* tagged frames waiting for their tag */
#define LINK_TAG_ROUNDS_PER_TICK 8u                           /* SipRounds of downlink tagging per link_tx() */
#define LINK_TAG_FINAL_ROUNDS    6u                           /* the last word and the finalisation */
/* SipRounds of one tagged frame of `lcm` bytes: the id and the LCM bytes before the tag. */
#define LINK_TAG_ROUNDS(lcm)  (2u * ((1u + (lcm)-PROTO_DOWN_TAG_BYTES) / 8u) + LINK_TAG_FINAL_ROUNDS)
#define LINK_TAG_TICKS(lcm)   ((LINK_TAG_ROUNDS(lcm) + LINK_TAG_ROUNDS_PER_TICK - 1u) / LINK_TAG_ROUNDS_PER_TICK)
#define LINK_ACK_TAG_TICKS    LINK_TAG_TICKS(PROTO_LCM_BYTES_ACK)
#define LINK_STATUS_TAG_TICKS LINK_TAG_TICKS(PROTO_LCM_BYTES_STATUS)
#define LINK_TAG_RAW_MAX      (1u + PROTO_LCM_BYTES_STATUS + PROTO_CRC_BYTES)
/* Replay windows, the boot id and the firmware's time.
 * Windows (protocol/c/proto_frame.h): one per sender (the counter's top byte), so one sender's
 * clock never makes another's frames replays.
 * Boot id: a number no earlier boot had (replay_store_boot: the stored boot counter + 1; 1 on
 * a board without a replay store), published in every status_t (boot_id, under the downlink
 * tag) before any frame is taken.
 * The firmware's time: the board has no clock across a reboot, so after boot it has no time
 * and accepts no signed frame but a gs_heartbeat_t echoing this boot's id (boot_id): a frame
 * recorded in an earlier boot cannot carry it, so no replayed frame sets the time. That
 * heartbeat sets the time to its signing time; later ones echoing the id move it forward only
 * (by any amount: they are the time source, so a PC clock stepped forward moves the time
 * instead of locking the heartbeats out, and a replayed one is below its window). In between
 * the time is that signing time plus the board time since (link_tx's time_us). Before the
 * time is known a command or gain entry is refused NACK_NO_TIME (a heartbeat is counted:
 * refused_no_time); after, any other signed frame more than LINK_CLOCK_AHEAD_US ahead of the
 * time is refused (PROTO_ERR_CLOCK_AHEAD, its counter remembered against a late replay), a
 * command or entry answered NACK_CLOCK_AHEAD with limit_value = how far ahead [s]. Either way
 * it moves no window, so it is never persisted, and the refusal is never remembered for
 * retries (the same seq signed again executes). A frame behind the time is accepted (only its
 * own window limits it). */
#define LINK_CLOCK_AHEAD_US 5000000u

typedef struct {
    proto_params_t proto;         /* rx_direction PROTO_DIR_UP, the per-rig key */
    float tick_hz;                /* control tick (excitation duration s -> ticks) */
    uint32_t status_period_ticks; /* periodic status_t; 0 = only on OP_STATUS */
    char fw_version[16];          /* status_t.fw_version, NUL padded */
    bool hil_input;               /* hand hil_sensor_t frames out (link_take_hil_sensor);
                                        false: ignore and count them (hil_ignored) */
    uint8_t rig_model_hash[32];   /* app_rig_t.model_sha256: reported in status_t; an
                                        OP_ARM naming another rig model is refused, and so is an
                                        OP_COMMIT_GAINS not naming this one */
    uint32_t rx_units;            /* while not disarmed: link_rx's work per call, in
                                        proto_rx_run units (~one SHA-256 round each); a frame's
                                        checks continue in the next calls. 0: unbounded */
    bool emulator_ops;            /* accept emulator-only ops (OP_TEST_END): host build and
                                        the STM32 image in QEMU only; false: NACK_UNKNOWN_OP */
    bool tick_jobs;               /* while not disarmed, one link job per tick ("One link job
                                        per armed tick"); false: host and HIL, whose bytes and
                                        timing stay as they were */
} link_params_t;

/* Counters of the link (besides the proto_counters_t of the receiver). Wrap at 2^32. */
typedef struct {
    uint32_t tlm_sent, tlm_dropped; /* telemetry frames queued / dropped (outbox full) */
    uint32_t status_sent, status_dropped;
    uint32_t acks_sent, acks_dropped;
    uint32_t refused_by_link;     /* requests nacked before the app (hash, digest, op) */
    uint32_t hil_ignored;         /* hil_sensor_t frames on a board without HIL input */
    uint32_t retries_answered;    /* retried requests answered with the remembered ack */
    uint32_t entries_cut_refused; /* gain entries cut unverified while not disarmed, NACKed */
    uint32_t entries_cut_dropped; /* cut frames of the gain-entry channel with no valid head */
    uint32_t tag_queue_full;      /* acks or status frames dropped: the tag queue was full */
    uint32_t refused_no_time;     /* signed frames refused before the firmware had a time */
    uint32_t jobs_over;           /* armed ticks with jobs that framed a telemetry frame at once */
} link_counters_t;

/* Request channels whose last executed request is remembered (retries). */
typedef enum { LINK_RETRY_COMMAND, LINK_RETRY_GAIN_ENTRY, LINK_RETRY_COUNT } link_retry_ch_t;

/* The last executed request of one channel and the ack it got. */
typedef struct {
    bool valid;             /* an ack has been sent on this channel since link_init */
    aeroctl_msgs_ack_t ack; /* as queued: seq, request_channel, request_op, result, ... */
} link_last_req_t;

/* What one queued request came as on the wire, to answer it. */
typedef struct {
    uint32_t seq;
    uint8_t channel_id; /* request_channel of the ack */
    int8_t op;          /* command_t.op, 0 for a gain entry */
    int16_t app_index;  /* index into the tick's app_cmd_t / app_ack_t, -1 = link answers */
    int8_t result;      /* link answers: ack_t result */
    uint8_t acked;      /* 0 for heartbeats (never answered) */
    uint64_t counter;   /* the request frame's signing counter (ack_t.request_counter) */
    uint8_t retry;      /* 1: a retry of the last request: re-send its remembered ack */
    uint8_t unverified; /* 1: answered from an unauthenticated head, or not executed (clock
                           ahead): never remembered, never a retry's original */
    float limit;        /* link answers: ack_t.limit_value (NACK_CLOCK_AHEAD: seconds ahead) */
} link_req_t;

/* One tagged frame (ack_t or status_t) in the tag queue. */
typedef struct {
    uint8_t raw[LINK_TAG_RAW_MAX]; /* id | LCM bytes (tag last), room for the CRC */
    uint16_t len;                  /* id + LCM bytes */
    uint16_t words_done;           /* 8-byte words absorbed */
    uint8_t is_ack;                /* 1: outbox reserve 0 (an ack), 0: LINK_ACK_RESERVE (status) */
    uint8_t encoded;               /* raw holds the LCM bytes and mac is started; else msg waits */
    union {
        aeroctl_msgs_ack_t ack;
        aeroctl_msgs_status_t status;
    } msg;
    siphash_state_t mac;
} link_tag_slot_t;

typedef struct {
    proto_rx_state_t rx;
    uint8_t inbox[LINK_RX_BUF]; /* a ring: inbox_len bytes from inbox_head */
    size_t inbox_head, inbox_len;
    /* this tick's requests */
    app_cmd_t cmds[APP_MAX_CMDS_PER_TICK];
    uint16_t n_cmds;
    link_req_t req[APP_MAX_CMDS_PER_TICK];
    uint16_t n_req;
    bool upload_queued;
    gains_entry_t upload; /* the entry an APP_CMD_UPLOAD_ENTRY points at */
    bool status_requested;
    /* HIL */
    bool hil_pending;
    aeroctl_msgs_hil_sensor_t hil;
    /* test end */
    bool test_end;
    int test_end_code;
    /* tx */
    uint8_t outbox[LINK_TX_BUF];
    size_t out_start, out_len; /* outbox[out_start, out_len): whole frames to hand over */
    size_t offer;              /* the most link_tx_peek offers until the next link_tx */
    uint32_t status_countdown;
    uint32_t last_error_bits;
    bool tx_dropped_since_tlm;
    link_counters_t counters;
    link_last_req_t last[LINK_RETRY_COUNT]; /* per request channel, for retries */
    /* downlink tags */
    bool down_key_ready;
    uint8_t down_key[PROTO_DOWN_KEY_BYTES];
    link_tag_slot_t tag_q[LINK_TAG_SLOTS]; /* FIFO ring */
    uint8_t tag_head, tag_count;
    proto_msg_t scratch; /* decode/encode buffer (too big for an MCU stack) */
    /* the firmware's time (LINK_CLOCK_AHEAD_US) */
    uint64_t now_us; /* board time of the last link_tx */
    bool time_known;
    uint64_t time_ref;        /* signing time [us] of the heartbeat that last set the time ... */
    uint64_t time_ref_at_us;  /* ... and the board time it was accepted at */
    uint32_t replay_advanced; /* bit per sender whose window moved since link_take_replay_advanced */
    uint32_t boot_id;         /* status_t.boot_id; a heartbeat echoing it sets the time */
    /* "One link job per armed tick" */
    bool jobs_tick;                              /* this tick runs one job (link_rx -> link_tx) ... */
    uint8_t job;                                 /* ... this one (LINK_JOB_*) */
    bool tlm_tick_last;                          /* the last tick with jobs was a telemetry tick */
    bool rx_turn;                                /* receiving's turn, while sending has work too */
    uint8_t status_due;                          /* status frames waiting for a tag job to stage them */
    uint8_t tag_done;                            /* tagged frames at the tag queue's head waiting for their frame job */
    uint8_t tlm_q[LINK_TLM_SLOTS][LINK_TLM_RAW]; /* telemetry frames waiting (id | LCM), a ring */
    uint8_t tlm_head, tlm_count;
    uint8_t fj; /* the frame being framed (LINK_FJ_*): the tag queue's or tlm_q's head */
    uint16_t fj_len, fj_done;
    proto_cobs_crc_t fj_enc; /* its encoder, writing at outbox + out_len */
} link_state_t;

void link_init(link_state_t *s);
/* Boot: raise the replay window of `floor`'s sender (its top byte) to `floor`, a value
 * replay_store_init() found in storage (once per sender: replay_store_state_t.floors); call
 * after link_init() and before the first link_rx(), so a frame recorded before the reboot is
 * refused as a replay. Never lowers it. */
void link_set_replay_floor(link_state_t *s, uint64_t floor);
/* Boot: this boot's id (replay_store_boot(); 0 is taken as 1, link_init() sets 1). Call
 * before the first link_rx(). */
void link_set_boot_id(link_state_t *s, uint32_t boot_id);
uint32_t link_boot_id(const link_state_t *s);
/* Whether the firmware has a time (a heartbeat echoing the boot id was accepted). */
bool link_time_known(const link_state_t *s);
/* The accepted signed counter with the latest signing time, any sender (0 until one is
 * accepted): status_t.rx_counter. */
uint64_t link_replay_counter(const link_state_t *s);
/* The replay window of each sender (PROTO_SENDERS counters): what replay_store_note() persists. */
const uint64_t *link_replay_windows(const link_state_t *s);
/* The senders whose window moved since the last call (bit i = sender i), cleared. */
uint32_t link_take_replay_advanced(link_state_t *s);
/* Free bytes in the inbox: read at most this many from the board. */
size_t link_rx_space(const link_state_t *s);
/* Append up to link_rx_space() bytes, decode queued bytes into this tick's requests. Returns
 * the bytes taken (n unless n > link_rx_space()). `app` (const) gives the active gain hash
 * for OP_ARM. Call every tick, with n = 0 when nothing arrived. */
size_t link_rx(link_state_t *s, const link_params_t *p, const app_state_t *app, const uint8_t *bytes, size_t n);
/* Point in->cmds / in->n_cmds at this tick's commands. */
void link_fill_in(link_state_t *s, app_in_t *in);
/* After app_step: queue acks, status (periodic or requested) and telemetry; clears the
 * tick's requests. time_us = board time since boot. */
void link_tx(link_state_t *s, const link_params_t *p, const app_state_t *app, const app_params_t *ap,
             const app_out_t *out, uint32_t tick, uint64_t time_us);
/* Queue a hil_actuator_t (HIL mode, after app_step). Returns 0, or -1 when the outbox is full
 * (counted as a dropped telemetry frame: the plant server notices the missing reply). */
int link_tx_hil_actuator(link_state_t *s, const link_params_t *p, int64_t tick, float pulse_us);
/* Advance the downlink tags by up to max_rounds SipRounds (link_tx() calls it with
 * LINK_TAG_ROUNDS_PER_TICK), moving each finished frame to the outbox. Returns the rounds used. */
uint32_t link_tx_tag(link_state_t *s, uint32_t max_rounds);
/* Tagged frames waiting for their tag. */
unsigned link_tx_tags_pending(const link_state_t *s);
/* Bytes waiting for the board: *bytes points into the outbox. With jobs, only in a SEND tick
 * and at most LINK_JOB_SEND_BYTES ("One link job per armed tick"). */
size_t link_tx_peek(const link_state_t *s, const uint8_t **bytes);
/* The board took n bytes (what board_write_link_bytes() returned). */
void link_tx_consume(link_state_t *s, size_t n);
/* A HIL sensor frame arrived: copies it out and frees the slot (decoding resumes). */
bool link_take_hil_sensor(link_state_t *s, aeroctl_msgs_hil_sensor_t *out);
/* An OP_TEST_END was accepted: true with its exit code (after its ack was queued). */
bool link_test_end(const link_state_t *s, int *code);
const link_counters_t *link_counters(const link_state_t *s);
const proto_counters_t *link_rx_counters(const link_state_t *s);

/* The ack_t result for an app ack (RESULT_OK or NACK_*). */
int8_t link_ack_result(const app_ack_t *a);

#endif
