/* COBS encoder: each block is a code byte c followed by c-1 non-zero bytes; c < 0xFF implies a
 * zero after the block unless it is the last one. */
#include "proto_cobs.h"

size_t proto_cobs_overhead(size_t n) { return n == 0 ? 1u : (n + 253u) / 254u; }

int proto_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t total = n + proto_cobs_overhead(n);
    if (total > cap || total > (size_t)0x7fffffff) return -1;
    size_t code_at = 0; /* where the open block's code byte goes */
    size_t w = 1;
    uint8_t code = 1;
    for (size_t r = 0; r < n; ++r) {
        uint8_t b = in[r]; /* read before any write at w: in-place safe */
        if (b == 0) {
            out[code_at] = code;
            code_at = w++;
            code = 1;
        } else {
            out[w++] = b;
            ++code;
            if (code == 0xffu && r + 1 < n) {
                out[code_at] = code;
                code_at = w++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return (int)w;
}
