/* Replay store: counter-floor records appended to one raw storage region, scanned at boot (format and policy: replay_store.h). */
#include "replay_store.h"

#include <string.h>

#include "proto_crc.h"

#define REC REPLAY_STORE_RECORD_BYTES

static void put_u32(uint8_t *b, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++) b[i] = (uint8_t)(v >> (8u * i));
}

static uint32_t get_u32(const uint8_t *b)
{
    uint32_t v = 0;
    for (unsigned i = 0; i < 4u; i++) v |= (uint32_t)b[i] << (8u * i);
    return v;
}

static uint64_t get_u64(const uint8_t *b)
{
    uint64_t v = 0;
    for (unsigned i = 0; i < 8u; i++) v |= (uint64_t)b[i] << (8u * i);
    return v;
}

void replay_store_encode(uint64_t counter, uint8_t rec[REPLAY_STORE_RECORD_BYTES])
{
    put_u32(rec, REPLAY_STORE_MAGIC);
    for (unsigned i = 0; i < 8u; i++) rec[4u + i] = (uint8_t)(counter >> (8u * i));
    put_u32(rec + 12, proto_crc32c(0u, rec, 12u));
}

static bool rec_erased(const uint8_t *rec)
{
    for (unsigned i = 0; i < REC; i++)
        if (rec[i] != 0xFFu) return false;
    return true;
}

static bool rec_valid(const uint8_t *rec)
{
    return get_u32(rec) == REPLAY_STORE_MAGIC && get_u32(rec + 12) == proto_crc32c(0u, rec, 12u);
}

static uint32_t region_end(const replay_storage_t *io) { return (io->region_bytes / REC) * REC; }

static uint64_t sat_add(uint64_t a, uint64_t b) { return a > UINT64_MAX - b ? UINT64_MAX : a + b; }

static int fail(replay_store_state_t *st, int err)
{
    st->errors++;
    st->last_error = err;
    return err;
}

int replay_store_init(replay_store_state_t *st, const replay_store_params_t *p, const replay_storage_t *io,
                      uint64_t *floor_out)
{
    if (floor_out) *floor_out = 0;
    if (!st) return REPLAY_STORE_ERR_ARG;
    memset(st, 0, sizeof *st);
    if (!p || !io || !io->read || !io->write || !io->erase || io->region_bytes < REC || !floor_out) {
        st->last_error = REPLAY_STORE_ERR_ARG;
        st->next_offset = UINT32_MAX; /* nothing usable: note() never writes */
        return REPLAY_STORE_ERR_ARG;
    }
    uint32_t end = region_end(io);
    int rc = 0;
    for (uint32_t off = 0; off < end; off += REC) {
        uint8_t rec[REC];
        if (io->read(io->ctx, off, rec, REC) != 0) {
            /* unknown from here on: treat the rest as used, so a write never lands on it */
            rc = fail(st, REPLAY_STORE_ERR_READ);
            st->next_offset = end;
            break;
        }
        if (rec_erased(rec)) continue;
        st->next_offset = off + REC; /* append after the last slot that is not erased */
        uint64_t c = get_u64(rec + 4);
        if (rec_valid(rec) && (c >> REPLAY_STORE_SENDER_SHIFT) < REPLAY_STORE_SENDERS) {
            st->valid_records++;
            if (c > st->floor && (c >> REPLAY_STORE_SENDER_SHIFT) != REPLAY_STORE_BOOT_SENDER) st->floor = c;
            uint64_t *f = &st->floors[c >> REPLAY_STORE_SENDER_SHIFT];
            if (c > *f) *f = c;
        } else {
            st->skipped_records++;
        }
    }
    *floor_out = st->floor;
    return rc;
}

/* Write one record at the next slot, read it back; the floor moves on success. */
static int append(replay_store_state_t *st, const replay_storage_t *io, uint64_t counter)
{
    uint8_t rec[REC];
    replay_store_encode(counter, rec);
    uint32_t off = st->next_offset;
    st->next_offset = off + REC; /* a failed write may have left bytes: never write there again */
    uint8_t back[REC];
    if (io->write(io->ctx, off, rec, REC) != 0 || io->read(io->ctx, off, back, REC) != 0 || memcmp(back, rec, REC) != 0)
        return fail(st, REPLAY_STORE_ERR_WRITE);
    st->writes++;
    uint64_t *f = &st->floors[counter >> REPLAY_STORE_SENDER_SHIFT];
    if (counter > *f) *f = counter;
    if (counter > st->floor && (counter >> REPLAY_STORE_SENDER_SHIFT) != REPLAY_STORE_BOOT_SENDER) st->floor = counter;
    return 0;
}

/* Erase the full region and write back every other sender's floor (the caller writes the
 * newest counter next), so a wrap keeps them all. */
static int wrap(replay_store_state_t *st, const replay_storage_t *io, uint32_t sender)
{
    if (io->erase(io->ctx) != 0) return fail(st, REPLAY_STORE_ERR_ERASE);
    st->erases++;
    st->next_offset = 0;
    for (uint32_t i = 0; i < REPLAY_STORE_SENDERS; i++) {
        if (i == sender || st->floors[i] == 0u) continue;
        int rc = append(st, io, st->floors[i]);
        if (rc != 0) return rc;
    }
    return 0;
}

int replay_store_note(replay_store_state_t *st, const replay_store_params_t *p, const replay_storage_t *io,
                      uint64_t accepted_counter, bool armed)
{
    if (!st || !p || !io || io->region_bytes < REC || st->next_offset == UINT32_MAX) return REPLAY_STORE_ERR_ARG;
    const uint64_t sender = accepted_counter >> REPLAY_STORE_SENDER_SHIFT;
    if (sender >= REPLAY_STORE_SENDERS) return 0; /* the link accepts no such sender */
    const uint64_t floor = st->floors[sender];
    if (accepted_counter <= floor || accepted_counter - floor < p->persist_step) return 0;
    if (accepted_counter < st->retry_after[sender]) return 0;
    if (armed) { /* no flash erase or program while armed: the record waits for the disarm */
        if (!st->deferring) st->deferrals++;
        st->deferring = true;
        return 0;
    }
    /* room for this record and, should the region wrap, every sender's floor besides */
    if (st->next_offset + REC > region_end(io)) {
        int rc = wrap(st, io, (uint32_t)sender);
        if (rc != 0) {
            st->retry_after[sender] = sat_add(accepted_counter, p->persist_step);
            return rc;
        }
    }
    st->deferring = false;
    int rc = append(st, io, accepted_counter);
    if (rc != 0) st->retry_after[sender] = sat_add(accepted_counter, p->persist_step);
    return rc;
}

uint32_t replay_store_boot(replay_store_state_t *st, const replay_storage_t *io)
{
    if (!st) return 1u;
    const uint64_t base = (uint64_t)REPLAY_STORE_BOOT_SENDER << REPLAY_STORE_SENDER_SHIFT;
    const uint64_t last = st->floors[REPLAY_STORE_BOOT_SENDER];
    uint32_t id = (uint32_t)((last > base ? last - base : 0u) + 1u);
    if (id == 0u) id = 1u; /* 2^32 boots: the ids start again (nothing else to do) */
    st->boot_id = id;
    if (!io || io->region_bytes < REC || st->next_offset == UINT32_MAX) return id;
    if (st->next_offset + REC > region_end(io) && wrap(st, io, REPLAY_STORE_BOOT_SENDER) != 0) return id;
    (void)append(st, io, base | id); /* a failure is counted: the next boot may repeat this id */
    return id;
}
