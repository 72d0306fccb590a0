/* COBS encoder: each block is a code byte c followed by c-1 non-zero bytes; c < 0xFF implies a
 * zero after the block unless it is the last one. */
#include "proto_cobs.h"

#include "proto_crc.h"

size_t proto_cobs_overhead(size_t n) { return n == 0 ? 1u : (n + 253u) / 254u; }

/* One pass with pointers: a non-zero byte is copied and counted in the open block's code, a
 * zero closes the block (its code byte written in front of it) and opens the next; a block of
 * 254 non-zero bytes closes with code 0xFF, which implies no zero. Each input byte is read
 * before anything is written at its address (writes trail reads by the code bytes so far):
 * in-place safe with out + overhead = in. */
int proto_cobs_encode(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t total = n + proto_cobs_overhead(n);
    if (total > cap || total > (size_t)0x7fffffff) return -1;
    const uint8_t *p = in;
    const uint8_t *const end = in + n;
    uint8_t *code_at = out; /* the open block's code byte */
    uint8_t *w = out + 1;
    unsigned code = 1;
    while (p != end) {
        unsigned b = *p++;
        if (b != 0u) {
            *w++ = (uint8_t)b;
            if (++code == 0xffu && p != end) {
                *code_at = 0xffu;
                code_at = w++;
                code = 1;
            }
        } else {
            *code_at = (uint8_t)code;
            code_at = w++;
            code = 1;
        }
    }
    *code_at = (uint8_t)code;
    return (int)(w - out);
}

int proto_cobs_encode_crc32c(const uint8_t *in, size_t n, uint8_t *out, size_t cap, uint32_t *crc_out)
{
    size_t total = n + 4u + proto_cobs_overhead(n + 4u);
    if (n > (size_t)0x7fffff00 || total > cap || total > (size_t)0x7fffffff) return -1;
    const uint8_t *p = in;
    const uint8_t *const end = in + n;
    uint8_t *code_at = out;
    uint8_t *w = out + 1;
    unsigned code = 1;
    uint32_t crc = 0xffffffffu;
    /* the CRC's bytes follow, so a full block here always opens the next one */
    while (p != end) {
        unsigned b = *p++;
        crc = (crc >> 8) ^ proto_crc32c_table[(crc ^ b) & 0xffu];
        if (b != 0u) {
            *w++ = (uint8_t)b;
            if (++code == 0xffu) {
                *code_at = 0xffu;
                code_at = w++;
                code = 1;
            }
        } else {
            *code_at = (uint8_t)code;
            code_at = w++;
            code = 1;
        }
    }
    crc = ~crc;
    for (unsigned k = 0; k < 4u; ++k) {
        unsigned b = (crc >> (8u * k)) & 0xffu;
        if (b != 0u) {
            *w++ = (uint8_t)b;
            if (++code == 0xffu && k < 3u) {
                *code_at = 0xffu;
                code_at = w++;
                code = 1;
            }
        } else {
            *code_at = (uint8_t)code;
            code_at = w++;
            code = 1;
        }
    }
    *code_at = (uint8_t)code;
    if (crc_out != NULL) *crc_out = crc;
    return (int)(w - out);
}
