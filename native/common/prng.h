/* Portable pseudo-random streams, bit-identical to prng/__init__.py (the reference).
 * SplitMix64 seeding over (seed, purpose, index), xoshiro256** 1.0, 53-bit uniforms,
 * Box-Muller normals (cosine branch only). */
#ifndef QF_PRNG_H
#define QF_PRNG_H
#include <stdint.h>

typedef struct { uint64_t s[4]; } qf_prng;

uint64_t qf_prng_derive_key(int nwords, const uint64_t *words);
/* seed is taken modulo 2^64 (two's complement for negative seeds, as Python's & MASK64) */
void qf_prng_init(qf_prng *g, int64_t seed, uint64_t purpose, uint64_t index);
uint64_t qf_prng_next(qf_prng *g);
double qf_prng_uniform(qf_prng *g);   /* [0, 1) */
double qf_prng_normal(qf_prng *g);    /* N(0, 1) */

#endif
