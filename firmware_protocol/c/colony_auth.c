/* Keyed BLAKE2s-32 after RFC 7693 (section 3 and appendix C); see colony_auth.h. */

#include "colony_auth.h"

#include <string.h>

#define BLOCK_BYTES 64u

static const uint32_t IV[8] = {
    0x6A09E667u, 0xBB67AE85u, 0x3C6EF372u, 0xA54FF53Au, 0x510E527Fu, 0x9B05688Cu, 0x1F83D9ABu, 0x5BE0CD19u,
};

/* RFC 7693 section 2.7: the message word schedule of each of the 10 rounds, two indices a byte. */
static const uint8_t SIGMA[10][8] = {
    {0x01u, 0x23u, 0x45u, 0x67u, 0x89u, 0xABu, 0xCDu, 0xEFu},
    {0xEAu, 0x48u, 0x9Fu, 0xD6u, 0x1Cu, 0x02u, 0xB7u, 0x53u},
    {0xB8u, 0xC0u, 0x52u, 0xFDu, 0xAEu, 0x36u, 0x71u, 0x94u},
    {0x79u, 0x31u, 0xDCu, 0xBEu, 0x26u, 0x5Au, 0x40u, 0xF8u},
    {0x90u, 0x57u, 0x24u, 0xAFu, 0xE1u, 0xBCu, 0x68u, 0x3Du},
    {0x2Cu, 0x6Au, 0x0Bu, 0x83u, 0x4Du, 0x75u, 0xFEu, 0x19u},
    {0xC5u, 0x1Fu, 0xEDu, 0x4Au, 0x07u, 0x63u, 0x92u, 0x8Bu},
    {0xDBu, 0x7Eu, 0xC1u, 0x39u, 0x50u, 0xF4u, 0x86u, 0x2Au},
    {0x6Fu, 0xE9u, 0xB3u, 0x08u, 0xC2u, 0xD7u, 0x14u, 0xA5u},
    {0xA2u, 0x84u, 0x76u, 0x15u, 0xFBu, 0x9Eu, 0x3Cu, 0xD0u},
};

static uint32_t rotr(uint32_t x, unsigned n)
{
    return (x >> n) | (x << (32u - n));
}

static uint32_t load32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* RFC 7693 section 3.1, G with R1..R4 = 16, 12, 8, 7. */
static void mix(uint32_t v[16], unsigned a, unsigned b, unsigned c, unsigned d, uint32_t x, uint32_t y)
{
    v[a] = v[a] + v[b] + x;
    v[d] = rotr(v[d] ^ v[a], 16u);
    v[c] = v[c] + v[d];
    v[b] = rotr(v[b] ^ v[c], 12u);
    v[a] = v[a] + v[b] + y;
    v[d] = rotr(v[d] ^ v[a], 8u);
    v[c] = v[c] + v[d];
    v[b] = rotr(v[b] ^ v[c], 7u);
}

/* RFC 7693 section 3.2, F; `counted` is the byte count t (below 2^32 here), `last` the final-block flag. */
static void compress(uint32_t h[8], const uint8_t block[BLOCK_BYTES], uint32_t counted, int last)
{
    uint32_t v[16];
    uint32_t m[16];
    unsigned i, round;
    for (i = 0u; i < 16u; ++i) {
        m[i] = load32(block + 4u * i);
    }
    for (i = 0u; i < 8u; ++i) {
        v[i] = h[i];
        v[i + 8u] = IV[i];
    }
    v[12] ^= counted;
    if (last) {
        v[14] = ~v[14];
    }
    for (round = 0u; round < 10u; ++round) {
        const uint8_t *s = SIGMA[round];
        mix(v, 0u, 4u, 8u, 12u, m[s[0] >> 4], m[s[0] & 15u]);
        mix(v, 1u, 5u, 9u, 13u, m[s[1] >> 4], m[s[1] & 15u]);
        mix(v, 2u, 6u, 10u, 14u, m[s[2] >> 4], m[s[2] & 15u]);
        mix(v, 3u, 7u, 11u, 15u, m[s[3] >> 4], m[s[3] & 15u]);
        mix(v, 0u, 5u, 10u, 15u, m[s[4] >> 4], m[s[4] & 15u]);
        mix(v, 1u, 6u, 11u, 12u, m[s[5] >> 4], m[s[5] & 15u]);
        mix(v, 2u, 7u, 8u, 13u, m[s[6] >> 4], m[s[6] & 15u]);
        mix(v, 3u, 4u, 9u, 14u, m[s[7] >> 4], m[s[7] & 15u]);
    }
    for (i = 0u; i < 8u; ++i) {
        h[i] ^= v[i] ^ v[i + 8u];
    }
}

uint32_t colony_auth_tag(const uint8_t key[COLONY_AUTH_KEY_BYTES], const uint8_t *data, size_t length)
{
    uint32_t h[8];
    uint8_t block[BLOCK_BYTES];
    uint32_t counted = BLOCK_BYTES;
    memcpy(h, IV, sizeof h);
    /* Parameter block: digest length 4, key length 16, fanout 1, depth 1. */
    h[0] ^= 0x01010000u ^ ((uint32_t)COLONY_AUTH_KEY_BYTES << 8) ^ COLONY_AUTH_TAG_BYTES;
    /* The key, zero-padded, is the first block; it is the last one only when there is no data. */
    memset(block, 0, sizeof block);
    memcpy(block, key, COLONY_AUTH_KEY_BYTES);
    compress(h, block, counted, length == 0u);
    while (length > BLOCK_BYTES) {
        counted += BLOCK_BYTES;
        compress(h, data, counted, 0);
        data += BLOCK_BYTES;
        length -= BLOCK_BYTES;
    }
    if (length > 0u) {
        memset(block, 0, sizeof block);
        memcpy(block, data, length);
        counted += (uint32_t)length;
        compress(h, block, counted, 1);
    }
    return h[0]; /* the first 4 output bytes, little-endian */
}
