/* board_ring.c: SPSC byte ring (see board_ring.h); plain C11, built for the target and tested on the host. */
#include "board_ring.h"

int board_ring_init(board_ring_t *ring, uint8_t *storage, uint32_t size)
{
    if (ring == NULL || storage == NULL || size < 2u || (size & (size - 1u)) != 0u) {
        return -1;
    }
    ring->buf = storage;
    ring->mask = size - 1u;
    atomic_init(&ring->head, 0u);
    atomic_init(&ring->tail, 0u);
    return 0;
}

uint32_t board_ring_used(board_ring_t *ring)
{
    unsigned head = atomic_load_explicit(&ring->head, memory_order_acquire);
    unsigned tail = atomic_load_explicit(&ring->tail, memory_order_acquire);
    return (uint32_t)(head - tail);
}

uint32_t board_ring_free(board_ring_t *ring) { return ring->mask + 1u - board_ring_used(ring); }

size_t board_ring_put(board_ring_t *ring, const uint8_t *src, size_t len)
{
    unsigned head = atomic_load_explicit(&ring->head, memory_order_relaxed);
    unsigned tail = atomic_load_explicit(&ring->tail, memory_order_acquire);
    size_t room = (size_t)(ring->mask + 1u - (uint32_t)(head - tail));
    size_t n = len < room ? len : room;
    for (size_t i = 0; i < n; i++) {
        ring->buf[(head + (unsigned)i) & ring->mask] = src[i];
    }
    atomic_store_explicit(&ring->head, head + (unsigned)n, memory_order_release);
    return n;
}

bool board_ring_put_byte(board_ring_t *ring, uint8_t byte) { return board_ring_put(ring, &byte, 1u) == 1u; }

size_t board_ring_get(board_ring_t *ring, uint8_t *dst, size_t cap)
{
    unsigned tail = atomic_load_explicit(&ring->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&ring->head, memory_order_acquire);
    size_t avail = (size_t)(uint32_t)(head - tail);
    size_t n = cap < avail ? cap : avail;
    for (size_t i = 0; i < n; i++) {
        dst[i] = ring->buf[(tail + (unsigned)i) & ring->mask];
    }
    atomic_store_explicit(&ring->tail, tail + (unsigned)n, memory_order_release);
    return n;
}

bool board_ring_get_byte(board_ring_t *ring, uint8_t *byte) { return board_ring_get(ring, byte, 1u) == 1u; }

size_t board_ring_peek(board_ring_t *ring, const uint8_t **data)
{
    unsigned tail = atomic_load_explicit(&ring->tail, memory_order_relaxed);
    unsigned head = atomic_load_explicit(&ring->head, memory_order_acquire);
    uint32_t at = (uint32_t)tail & ring->mask;
    uint32_t avail = (uint32_t)(head - tail);
    uint32_t run = ring->mask + 1u - at;
    *data = ring->buf + at;
    return avail < run ? avail : run;
}

void board_ring_skip(board_ring_t *ring, size_t n)
{
    unsigned tail = atomic_load_explicit(&ring->tail, memory_order_relaxed);
    atomic_store_explicit(&ring->tail, tail + (unsigned)n, memory_order_release);
}
