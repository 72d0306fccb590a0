/* board_storage.c: gains_storage_t and replay_storage_t onto the board's raw slots and region (the core owns the record formats). */
#include "board_storage.h"

#include "board.h"

static int gain_read(void *ctx, unsigned slot, uint32_t offset, void *buf, uint32_t len)
{
    (void)ctx;
    return board_read_gain_slot((board_gain_slot_t)slot, offset, buf, len);
}

static int gain_erase(void *ctx, unsigned slot)
{
    (void)ctx;
    return board_erase_gain_slot((board_gain_slot_t)slot);
}

static int gain_write(void *ctx, unsigned slot, uint32_t offset, const void *buf, uint32_t len)
{
    (void)ctx;
    return board_write_gain_slot((board_gain_slot_t)slot, offset, buf, len);
}

static int replay_read(void *ctx, uint32_t offset, void *buf, uint32_t len)
{
    (void)ctx;
    return board_read_replay_region(offset, buf, len);
}

static int replay_erase(void *ctx)
{
    (void)ctx;
    return board_erase_replay_region();
}

static int replay_write(void *ctx, uint32_t offset, const void *buf, uint32_t len)
{
    (void)ctx;
    return board_write_replay_region(offset, buf, len);
}

gains_storage_t board_gain_storage(void)
{
    gains_storage_t s = {.ctx = NULL,
                         .slot_size = board_get_gain_slot_bytes(),
                         .read = gain_read,
                         .erase = gain_erase,
                         .write = gain_write};
    return s;
}

replay_storage_t board_replay_storage(void)
{
    replay_storage_t s = {.ctx = NULL,
                          .region_bytes = board_get_replay_region_bytes(),
                          .read = replay_read,
                          .erase = replay_erase,
                          .write = replay_write};
    return s;
}
