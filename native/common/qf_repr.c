/* qf_repr.c - Python's repr() of a float, the one C copy every message of every native FMU
 * uses (the layer, the common helpers and the models), so the flavours' messages are equal. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qf_repr.h"

const char *qf_repr_double(double x, char *out, size_t outlen) {
    if (isnan(x)) { snprintf(out, outlen, "nan"); return out; }
    if (isinf(x)) { snprintf(out, outlen, x > 0 ? "inf" : "-inf"); return out; }
    if (x == 0.0) { snprintf(out, outlen, signbit(x) ? "-0.0" : "0.0"); return out; }
    char buf[48];
    for (int p = 1; p <= 17; p++) {  /* shortest precision that reads back as x */
        snprintf(buf, sizeof buf, "%.*e", p - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    /* buf = [-]d[.ddd]e[+-]XX: split into sign, digits, decimal exponent */
    const char *s = buf;
    int neg = 0;
    if (*s == '-') { neg = 1; s++; }
    char digits[24];
    int nd = 0;
    while (*s && *s != 'e') { if (*s != '.') digits[nd++] = *s; s++; }
    digits[nd] = '\0';
    int e = atoi(s + 1);
    int decpt = e + 1;  /* value = 0.digits * 10^decpt */
    char res[64];
    size_t k = 0;
    if (neg) res[k++] = '-';
    if (decpt > -4 && decpt <= 16) {  /* Python's float_repr_style 'r': fixed notation */
        if (decpt <= 0) {
            res[k++] = '0'; res[k++] = '.';
            for (int i = 0; i < -decpt; i++) res[k++] = '0';
            for (int i = 0; i < nd; i++) res[k++] = digits[i];
        } else if (decpt >= nd) {
            for (int i = 0; i < nd; i++) res[k++] = digits[i];
            for (int i = nd; i < decpt; i++) res[k++] = '0';
            res[k++] = '.'; res[k++] = '0';
        } else {
            for (int i = 0; i < decpt; i++) res[k++] = digits[i];
            res[k++] = '.';
            for (int i = decpt; i < nd; i++) res[k++] = digits[i];
        }
        res[k] = '\0';
    } else {
        res[k++] = digits[0];
        if (nd > 1) { res[k++] = '.'; for (int i = 1; i < nd; i++) res[k++] = digits[i]; }
        res[k] = '\0';
        snprintf(res + k, sizeof res - k, "e%c%02d", e < 0 ? '-' : '+', e < 0 ? -e : e);
    }
    snprintf(out, outlen, "%s", res);
    return out;
}
