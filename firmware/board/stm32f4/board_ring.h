/* board_ring.h: single-producer single-consumer byte ring shared between an ISR and the tick loop. */
#ifndef AEROCTL_BOARD_RING_H
#define AEROCTL_BOARD_RING_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* One side only ever writes `head` (producer), the other only `tail` (consumer); indices
 * run free and wrap at 2^32, so used = head - tail needs no extra full/empty flag. The size
 * is a power of two so the index maps to the storage with a mask. Release/acquire order
 * makes the byte visible before the index that publishes it (ISR vs thread on Cortex-M,
 * thread vs thread in the host tests). */
typedef struct {
    uint8_t *buf;
    uint32_t mask;
    atomic_uint head;
    atomic_uint tail;
} board_ring_t;

/* Returns 0, or -1 when size is not a power of two >= 2 or storage is NULL. */
int board_ring_init(board_ring_t *ring, uint8_t *storage, uint32_t size);
uint32_t board_ring_used(board_ring_t *ring);
uint32_t board_ring_free(board_ring_t *ring);
/* Producer side: copies up to len bytes, returns how many fit. */
size_t board_ring_put(board_ring_t *ring, const uint8_t *src, size_t len);
bool board_ring_put_byte(board_ring_t *ring, uint8_t byte);
/* Consumer side: copies up to cap bytes, returns how many were taken. */
size_t board_ring_get(board_ring_t *ring, uint8_t *dst, size_t cap);
bool board_ring_get_byte(board_ring_t *ring, uint8_t *byte);
/* Consumer side without a copy: *data points at the oldest bytes, the returned count is the
 * contiguous run of them (up to the end of the storage; the rest, if any, follows from the
 * start on the next call). board_ring_skip(n <= that count) then frees n of them. */
size_t board_ring_peek(board_ring_t *ring, const uint8_t **data);
void board_ring_skip(board_ring_t *ring, size_t n);

#endif /* AEROCTL_BOARD_RING_H */
