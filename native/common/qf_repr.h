/* qf_repr.h - Python's repr() of a float: the shortest digits that read back equal, fixed
 * notation for decimal exponents -4 < decpt <= 16 ("0.1", "1000000000000000.0"), else
 * scientific with at least two exponent digits ("1e+16", "5e-324"), "nan", "inf", "-0.0".
 * Writes at most outlen bytes (32 always suffice) and returns out. */
#ifndef QF_REPR_H
#define QF_REPR_H
#include <stddef.h>

const char *qf_repr_double(double x, char *out, size_t outlen);

#endif
