/*
 * plim_bits.h - bit helpers shared by the core (private).
 *
 * Portable C with GCC/Clang builtins where they exist; every function is
 * exact on all 32-bit inputs unless stated.
 */
#ifndef PLIM_BITS_H
#define PLIM_BITS_H

#include <stdint.h>

/* Parity of a 32-bit word, 0 or 1. */
static inline uint32_t plim_parity32(uint32_t v)
{
#if defined(__GNUC__)
    return (uint32_t)__builtin_parity(v);
#else
    v ^= v >> 16;
    v ^= v >> 8;
    v ^= v >> 4;
    return (0x6996u >> (v & 0xFu)) & 1u;
#endif
}

/* Number of set bits. */
static inline uint32_t plim_popcount32(uint32_t v)
{
#if defined(__GNUC__)
    return (uint32_t)__builtin_popcount(v);
#else
    v = v - ((v >> 1) & 0x55555555u);
    v = (v & 0x33333333u) + ((v >> 2) & 0x33333333u);
    return (((v + (v >> 4)) & 0x0F0F0F0Fu) * 0x01010101u) >> 24;
#endif
}

/* The low `bits` bits of v in reverse order (bit i to bits - 1 - i; the
 * bits above them leave), 1 <= bits <= 32: the word's halves, quarters,
 * ... swapped (bit i to 31 - i), then shifted down. */
static inline uint32_t plim_reverse_bits(uint32_t v, uint32_t bits)
{
    v = ((v >> 1) & 0x55555555u) | ((v & 0x55555555u) << 1);
    v = ((v >> 2) & 0x33333333u) | ((v & 0x33333333u) << 2);
    v = ((v >> 4) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4);
    v = ((v >> 8) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8);
    v = (v >> 16) | (v << 16);
    return v >> (32u - bits);
}

/* Index of the highest set bit of x != 0. */
static inline uint32_t plim_msb64(uint64_t x)
{
#if defined(__GNUC__)
    return 63u - (uint32_t)__builtin_clzll(x);
#else
    uint32_t r = 0;
    while (x >>= 1)
        r++;
    return r;
#endif
}

/* Index of the lowest set bit of x != 0. */
static inline uint32_t plim_lsb32(uint32_t x)
{
#if defined(__GNUC__)
    return (uint32_t)__builtin_ctz(x);
#else
    uint32_t r = 0;
    while (!(x & 1u)) {
        x >>= 1;
        r++;
    }
    return r;
#endif
}

#endif /* PLIM_BITS_H */
