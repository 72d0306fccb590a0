/* Replay store: an append-only log of signed-frame counter floors in one raw storage region, so a reboot does not reopen the replay window. */
#ifndef AEROCTL_REPLAY_STORE_H
#define AEROCTL_REPLAY_STORE_H

#include <stdbool.h>
#include <stdint.h>

/*
 * Why: the link's replay state (proto_replay_state_t.last_counter) is RAM. After a reboot it
 * would start at 0 and accept any correctly signed frame recorded earlier and written straight
 * onto the serial line. The tools sign with counter = wall-clock microseconds (strictly
 * increasing across their restarts), so a floor kept in storage costs them nothing: at boot the
 * board loads the floor (replay_store_init) into the link (link_set_replay_floor) before the
 * first frame is decoded, and every tick hands the link's last accepted counter to
 * replay_store_note(), which appends a record now and then.
 *
 * Record (16 bytes, little-endian, at offsets 0, 16, 32, ... of the region):
 *     u32 magic REPLAY_STORE_MAGIC | u64 counter | u32 crc32c(first 12 bytes)   (proto_crc.h)
 * A slot of sixteen 0xFF bytes is erased (free). A slot that is neither erased nor a valid
 * record (a write cut by a power loss, a flipped bit) is skipped and counted in
 * `skipped_records`, never trusted; the log continues after it. The floor is the largest
 * counter of any valid record (records are written in increasing order, but the scan does not
 * rely on it).
 *
 * Policy (replay_store_note, once per tick, cheap when nothing is due):
 * - A record is due when the accepted counter is at least persist_step above the floor last
 *   written (or loaded). The first accepted frame after boot is always due (counters are
 *   microseconds since 1970, far above any floor step). Every write failure is counted, kept
 *   in last_error and retried only after the counter moved another persist_step: never fatal,
 *   and a broken flash is not hammered every tick.
 * - Nothing is written while ARMED (or in fault: `armed` means "not disarmed"): on the STM32F4
 *   a record program stalls the flash, hence the CPU and the link's receive interrupt, for
 *   64-400 us, and a sector erase for ~0.25 s. Each such spell is counted once in
 *   `deferrals`; the due record is written at the first note after the disarm. The boards call
 *   note() once after the link has decoded a tick's frames and before app_step runs them, with
 *   the mode the tick started in, so the frame that arms the rig is persisted in the tick that
 *   carries it, while still disarmed.
 * - The region is append-only. When it is full (disarmed) the region is erased and the newest
 *   counter written first into slot 0.
 *
 * Residual window (what this does NOT close):
 * - Frames accepted in the last persist_step of counter (5 s of the tools' signing clock on
 *   the boards) before a power cut or reset can be replayed, each once, after the reboot: the
 *   floor on storage is up to persist_step behind the counter the link had reached.
 * - While armed nothing is persisted: the frames accepted during an armed run (heartbeats,
 *   airspeed, disarm; not the ARM frame, see above) can be replayed, each once, after a reset
 *   during that run. The board boots disarmed, so none of them moves the flap.
 * - A power cut between the erase of a full region and the rewrite of slot 0 loses the floor
 *   (the board boots with 0, as before this store). That happens only at a wrap, once per
 *   (region bytes / 16) records (1024 records, >= 85 min of continuous signed traffic at 5 s
 *   per record, on the STM32F4's 16 KiB sector).
 * - A frame signed far in the future is refused by the link (PROTO_ERR_CLOCK_AHEAD: more than
 *   LINK_CLOCK_AHEAD_US ahead of the firmware's time) and never reaches this store; until the
 *   firmware has a time (a heartbeat echoing this boot's id) it accepts no signed frame but
 *   that heartbeat, so nothing persisted can come from a clock it could not check.
 */

#define REPLAY_STORE_MAGIC        0x31504C52u /* "RLP1" little-endian; no byte is 0xFF */
#define REPLAY_STORE_RECORD_BYTES 16u
#define REPLAY_STORE_STEP_DEFAULT 5000000u /* 5 s of the tools' microsecond counter */
/* One floor per sender (the counter's top byte, protocol/c/proto_frame.h PROTO_SENDERS): the
 * record format is unchanged, a record's counter names its sender. Records of a sender id at
 * or above this are skipped (counted). */
#define REPLAY_STORE_SENDERS      16u
#define REPLAY_STORE_SENDER_SHIFT 56u
/* The boot counter's records (no frame sender uses this id): replay_store_boot(). */
#define REPLAY_STORE_BOOT_SENDER 15u

/* Error codes (returned negative; last_error holds the latest). */
typedef enum {
    REPLAY_STORE_OK = 0,
    REPLAY_STORE_ERR_ARG = -1,   /* NULL pointers, or a region smaller than one record */
    REPLAY_STORE_ERR_READ = -2,  /* storage read callback failed */
    REPLAY_STORE_ERR_WRITE = -3, /* storage write failed, or the record read back differs */
    REPLAY_STORE_ERR_ERASE = -4, /* storage erase callback failed */
    REPLAY_STORE_ERR_COUNT = 5   /* number of codes (error k is -k) */
} replay_store_err_t;

/* Raw storage: one region of region_bytes; erased bytes read 0xFF; a write may only go to
 * erased bytes. Callbacks return 0 or < 0 (the same shape as gains_storage_t, one region). */
typedef struct {
    void *ctx;
    uint32_t region_bytes;
    int (*read)(void *ctx, uint32_t offset, void *buf, uint32_t len);
    int (*erase)(void *ctx);
    int (*write)(void *ctx, uint32_t offset, const void *buf, uint32_t len);
} replay_storage_t;

typedef struct {
    uint64_t persist_step; /* counter units between records; REPLAY_STORE_STEP_DEFAULT on boards */
} replay_store_params_t;

typedef struct {
    uint64_t floor;                        /* largest counter known to be on storage (loaded or written), any sender */
    uint64_t floors[REPLAY_STORE_SENDERS]; /* per sender: its largest counter on storage */
    uint64_t retry_after[REPLAY_STORE_SENDERS]; /* per sender, after a failure: no new attempt below this counter */
    uint32_t next_offset;                       /* first free record slot; >= slots * 16 when the region is full */
    uint32_t valid_records;                     /* valid records found by replay_store_init */
    uint32_t skipped_records;                   /* torn or corrupt records found by replay_store_init */
    uint32_t writes;                            /* records written */
    uint32_t erases;                            /* region erases (wraps) */
    uint32_t deferrals;                         /* spells of "full while armed, not persisting" */
    uint32_t errors;                            /* failed storage calls (read, write, erase) */
    int last_error;                             /* the latest replay_store_err_t, 0 = none */
    bool deferring;                             /* inside a deferral spell */
    uint32_t boot_id;                           /* this boot's id (replay_store_boot), 0 before it */
} replay_store_state_t;

/* Scan the region: st->floors[] = each sender's largest counter of a valid record (what the
 * link's windows start at: link_set_replay_floor for each), *floor_out = the largest of all,
 * 0 when none. Returns 0,
 * or REPLAY_STORE_ERR_ARG / _READ (then *floor_out holds the largest counter read before the
 * failure, st is usable and note() appends after the last slot read). Not fatal either way: a
 * board boots with whatever floor came back. */
int replay_store_init(replay_store_state_t *st, const replay_store_params_t *p, const replay_storage_t *io,
                      uint64_t *floor_out);

/* With a sender's last accepted counter (its window; the sender is the counter's top byte) and
 * whether the rig is not disarmed: each tick for every sender whose window moved, and while
 * `deferring`, again.
 * Returns 0 (nothing due, written, or deferred) or the negative error of a failed storage call
 * (counted; the tick goes on). */
int replay_store_note(replay_store_state_t *st, const replay_store_params_t *p, const replay_storage_t *io,
                      uint64_t accepted_counter, bool armed);

/* Boot, after replay_store_init: this boot's id, the stored boot counter + 1 (1 on an empty
 * region), written back at once as a record of sender REPLAY_STORE_BOOT_SENDER (the board is
 * disarmed at boot; a full region wraps first, keeping every sender's floor). The link
 * publishes it in status_t.boot_id and takes its time only from a heartbeat echoing it
 * (link.h, "The firmware's time"), so a frame recorded in an earlier boot cannot set the time
 * of this one. A failed write is counted (errors, last_error): the next boot may then get the
 * same id again. Also in st->boot_id. */
uint32_t replay_store_boot(replay_store_state_t *st, const replay_storage_t *io);

/* Encode one record (for tests and tools): 16 bytes into rec. */
void replay_store_encode(uint64_t counter, uint8_t rec[REPLAY_STORE_RECORD_BYTES]);

#endif
