/* Portable pseudo-random streams: see prng.h and prng/__init__.py (same algorithm, same order). */
#include <math.h>
#include "prng.h"

#define GOLDEN 0x9E3779B97F4A7C15ULL
#define TWO_PI 6.283185307179586
#define TWO_M53 (1.0 / 9007199254740992.0)

static uint64_t mix(uint64_t z) {
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

uint64_t qf_prng_derive_key(int nwords, const uint64_t *words) {
    uint64_t h = 0;
    for (int i = 0; i < nwords; i++) h = mix((h ^ words[i]) + GOLDEN);  /* h = mix(h ^ w + GOLDEN) */
    return h;
}

void qf_prng_init(qf_prng *g, int64_t seed, uint64_t purpose, uint64_t index) {
    uint64_t words[3] = {(uint64_t)seed, purpose, index};
    uint64_t sm = qf_prng_derive_key(3, words);
    for (int i = 0; i < 4; i++) {
        sm += GOLDEN;
        g->s[i] = mix(sm);
    }
    if (!(g->s[0] | g->s[1] | g->s[2] | g->s[3])) g->s[0] = 1;
}

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

uint64_t qf_prng_next(qf_prng *g) {
    uint64_t *s = g->s;
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

double qf_prng_uniform(qf_prng *g) { return (double)(qf_prng_next(g) >> 11) * TWO_M53; }

double qf_prng_normal(qf_prng *g) {
    double u1 = 1.0 - qf_prng_uniform(g);  /* (0, 1]: log is finite */
    double u2 = qf_prng_uniform(g);
    return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}
