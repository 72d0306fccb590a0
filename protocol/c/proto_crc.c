/* CRC-32C, nibble-table version: 64 bytes of const table, two lookups per byte. */
#include "proto_crc.h"

/* Table of the reflected CRC of each 4-bit value, poly 0x82F63B78. */
static const uint32_t crc32c_nibble[16] = {
    0x00000000u, 0x105ec76fu, 0x20bd8edeu, 0x30e349b1u, 0x417b1dbcu, 0x5125dad3u, 0x61c69362u, 0x7198540du,
    0x82f63b78u, 0x92a8fc17u, 0xa24bb5a6u, 0xb21572c9u, 0xc38d26c4u, 0xd3d3e1abu, 0xe330a81au, 0xf36e6f75u,
};

uint32_t proto_crc32c(uint32_t crc, const uint8_t *data, size_t len)
{
    crc = ~crc;
    for (size_t i = 0; i < len; ++i) {
        crc ^= data[i];
        crc = (crc >> 4) ^ crc32c_nibble[crc & 0x0fu];
        crc = (crc >> 4) ^ crc32c_nibble[crc & 0x0fu];
    }
    return ~crc;
}
