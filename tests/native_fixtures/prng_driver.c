/* Test driver for native/common/prng.c: reads "seed purpose index n" lines, prints the n
 * next 64-bit outputs, then n uniforms and n normals of a fresh stream, as hex floats.
 * "state s0 s1 s2 s3 n" prints n outputs from that raw xoshiro256** state. */
#include <inttypes.h>
#include <stdio.h>
#include <string.h>
#include "prng.h"

int main(void) {
    char word[64];
    while (scanf("%63s", word) == 1) {
        qf_prng g;
        int n;
        if (strcmp(word, "state") == 0) {
            if (scanf("%" SCNu64 " %" SCNu64 " %" SCNu64 " %" SCNu64 " %d", &g.s[0], &g.s[1], &g.s[2], &g.s[3], &n) != 5)
                return 2;
            if (n < 0 || n > 100000) return 3;
            for (int i = 0; i < n; i++) printf("%" PRIu64 "\n", qf_prng_next(&g));
            continue;
        }
        long long seed;
        unsigned long long purpose, index;
        if (sscanf(word, "%lld", &seed) != 1 || scanf("%llu %llu %d", &purpose, &index, &n) != 3) return 2;
        if (n < 0 || n > 100000) return 3;
        qf_prng_init(&g, (int64_t)seed, purpose, index);
        for (int i = 0; i < n; i++) printf("%" PRIu64 "\n", qf_prng_next(&g));
        qf_prng_init(&g, (int64_t)seed, purpose, index);
        for (int i = 0; i < n; i++) printf("%a\n", qf_prng_uniform(&g));
        qf_prng_init(&g, (int64_t)seed, purpose, index);
        for (int i = 0; i < n; i++) printf("%a\n", qf_prng_normal(&g));
    }
    return 0;
}
