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

/*
 * The frame encoder by words. COBS without a full block is the input shifted by one with each
 * zero replaced by the distance to the next one (a code byte): out[0] is the first block's
 * code, out[1 + i] = in[i] for a non-zero byte. So a word of input is stored as it is and each
 * zero byte in it becomes the code position of the next block, the closed block's code byte
 * written with its distance. The byte positions are those of proto_cobs_encode's, so the writes
 * trail the reads exactly as there (in-place safe). Near a full block (254 non-zero bytes) a
 * word goes byte by byte, which inserts the 0xFF block's extra code byte where it falls.
 */

/* One byte of COBS into the open block; `more`: further bytes follow (a full block then opens
 * the next one, as proto_cobs_encode does). */
static inline void cobs_byte(uint8_t **code_at_io, uint8_t **w_io, unsigned b, int more)
{
    uint8_t *code_at = *code_at_io, *w = *w_io;
    if (b != 0u) {
        *w++ = (uint8_t)b;
        if (w - code_at == 0xff && more) {
            *code_at = 0xffu;
            code_at = w++;
        }
    } else {
        *code_at = (uint8_t)(w - code_at);
        code_at = w++;
    }
    *code_at_io = code_at;
    *w_io = w;
}

void proto_cobs_crc_begin(proto_cobs_crc_t *e, uint8_t *out)
{
    e->code_at = out;
    e->w = out + 1;
    e->out = out;
    e->crc = 0xffffffffu;
}

void proto_cobs_crc_feed(proto_cobs_crc_t *e, const uint8_t *in, size_t n)
{
    const uint8_t *p = in;
    const uint8_t *const words_end = in + (n & ~(size_t)3u);
    const uint8_t *const end = in + n;
    uint8_t *code_at = e->code_at, *w = e->w;
    uint32_t crc = e->crc;
    /* below `room`, the open block holds at most 249 data bytes: none fills up in the next word */
    uint8_t *room = code_at + 251;
    while (p != words_end) {
        const uint32_t v = proto_load_le32(p);
        p += 4;
        crc = proto_crc32c_word(crc, v);
        if (w >= room) { /* a block may fill up in this word: byte by byte */
            for (unsigned k = 0; k < 4u; ++k) cobs_byte(&code_at, &w, (v >> (8u * k)) & 0xffu, 1);
            room = code_at + 251;
            continue;
        }
        w[0] = (uint8_t)v;
        w[1] = (uint8_t)(v >> 8);
        w[2] = (uint8_t)(v >> 16);
        w[3] = (uint8_t)(v >> 24);
        /* non-zero when a byte of v is zero (exact for the lowest one only) */
        if (v == 0u) { /* four zeros: four blocks closed, the last zero's opened */
            *code_at = (uint8_t)(w - code_at);
            w[0] = 1u;
            w[1] = 1u;
            w[2] = 1u;
            code_at = w + 3;
            room = code_at + 251;
        } else if (((v - 0x01010101u) & ~v & 0x80808080u) != 0u) {
            if ((v & 0x000000ffu) == 0u) {
                *code_at = (uint8_t)(w - code_at);
                code_at = w;
            }
            if ((v & 0x0000ff00u) == 0u) {
                *code_at = (uint8_t)(w + 1 - code_at);
                code_at = w + 1;
            }
            if ((v & 0x00ff0000u) == 0u) {
                *code_at = (uint8_t)(w + 2 - code_at);
                code_at = w + 2;
            }
            if ((v & 0xff000000u) == 0u) {
                *code_at = (uint8_t)(w + 3 - code_at);
                code_at = w + 3;
            }
            room = code_at + 251;
        }
        w += 4;
    }
    while (p != end) {
        const unsigned b = *p++;
        crc = proto_crc32c_byte(crc, b);
        cobs_byte(&code_at, &w, b, 1); /* the CRC's bytes follow */
    }
    e->code_at = code_at;
    e->w = w;
    e->crc = crc;
}

size_t proto_cobs_crc_end(proto_cobs_crc_t *e, uint32_t *crc_out)
{
    const uint32_t crc = ~e->crc;
    uint8_t *code_at = e->code_at, *w = e->w;
    for (unsigned k = 0; k < 4u; ++k) cobs_byte(&code_at, &w, (crc >> (8u * k)) & 0xffu, k < 3u);
    *code_at = (uint8_t)(w - code_at);
    if (crc_out != NULL) *crc_out = crc;
    e->code_at = code_at;
    e->w = w;
    return (size_t)(w - e->out);
}

int proto_cobs_encode_crc32c(const uint8_t *in, size_t n, uint8_t *out, size_t cap, uint32_t *crc_out)
{
    size_t total = n + 4u + proto_cobs_overhead(n + 4u);
    if (n > (size_t)0x7fffff00 || total > cap || total > (size_t)0x7fffffff) return -1;
    proto_cobs_crc_t e;
    proto_cobs_crc_begin(&e, out);
    proto_cobs_crc_feed(&e, in, n);
    return (int)proto_cobs_crc_end(&e, crc_out);
}
