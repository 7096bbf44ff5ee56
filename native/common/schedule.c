/* schedule - see schedule.h; the Python reference is signals/schedule.py. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "schedule.h"

void qf_appendf(char *out, size_t outlen, const char *fmt, ...) {
    size_t used = strlen(out);
    if (used + 1 >= outlen) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(out + used, outlen - used, fmt, ap);
    va_end(ap);
}


/* Decode one UTF-8 sequence at s (n bytes left): code point and its length, or -1 if invalid. */
static long utf8_next(const unsigned char *s, size_t n, int *len) {
    unsigned c = s[0];
    long cp;
    int need;
    if (c < 0x80) { *len = 1; return c; }
    if (c >= 0xC2 && c <= 0xDF) { cp = c & 0x1F; need = 1; }
    else if (c >= 0xE0 && c <= 0xEF) { cp = c & 0x0F; need = 2; }
    else if (c >= 0xF0 && c <= 0xF4) { cp = c & 0x07; need = 3; }
    else return -1;
    if ((size_t)need >= n) return -1;
    for (int i = 1; i <= need; i++) {
        if ((s[i] & 0xC0) != 0x80) return -1;
        cp = (cp << 6) | (s[i] & 0x3F);
    }
    if ((need == 2 && cp < 0x800) || (need == 3 && (cp < 0x10000 || cp > 0x10FFFF))) return -1;
    *len = need + 1;
    return cp;
}

void qf_ascii_repr(const char *s, size_t len, char *out, size_t outlen) {
    /* Python: single quotes, unless the text has ' and no " */
    int has_sq = memchr(s, '\'', len) != NULL, has_dq = memchr(s, '"', len) != NULL;
    char q = (has_sq && !has_dq) ? '"' : '\'';
    if (outlen == 0) return;
    out[0] = '\0';
    qf_appendf(out, outlen, "%c", q);
    const unsigned char *u = (const unsigned char *)s;
    size_t i = 0;
    while (i < len) {
        int l = 1;
        long cp = utf8_next(u + i, len - i, &l);
        if (cp < 0) { qf_appendf(out, outlen, "\\x%02x", u[i]); i++; continue; }
        i += (size_t)l;
        if (cp >= 0xD800 && cp < 0xDC00 && i < len) {  /* a surrogate pair written as two 3-byte
                                                         * sequences (qjson's \u escapes): one code point */
            int l2 = 1;
            long lo = utf8_next(u + i, len - i, &l2);
            if (lo >= 0xDC00 && lo < 0xE000) { cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00); i += (size_t)l2; }
        }
        if (cp == q || cp == '\\') qf_appendf(out, outlen, "\\%c", (char)cp);
        else if (cp == '\t') qf_appendf(out, outlen, "\\t");
        else if (cp == '\n') qf_appendf(out, outlen, "\\n");
        else if (cp == '\r') qf_appendf(out, outlen, "\\r");
        else if (cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp < 0x100)) qf_appendf(out, outlen, "\\x%02lx", cp);
        else if (cp < 0x7F) qf_appendf(out, outlen, "%c", (char)cp);
        else if (cp < 0x10000) qf_appendf(out, outlen, "\\u%04lx", cp);
        else qf_appendf(out, outlen, "\\U%08lx", cp);
    }
    qf_appendf(out, outlen, "%c", q);
}

static int is_ws(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
static int is_sep(char c) { return is_ws(c) || c == ','; }
static int is_digit(char c) { return c >= '0' && c <= '9'; }

static int ieq(const char *a, size_t n, const char *word) {
    size_t m = strlen(word);
    if (n != m) return 0;
    for (size_t i = 0; i < n; i++) {
        char c = a[i];
        if (c >= 'A' && c <= 'Z') c = (char)(c - 'A' + 'a');
        if (c != word[i]) return 0;
    }
    return 1;
}

/* [+-]?((digits(.digits?)?|.digits)([eE][+-]?digits)?|inf|infinity|nan), the whole item */
static int is_number(const char *s, size_t n) {
    size_t i = 0;
    if (i < n && (s[i] == '+' || s[i] == '-')) i++;
    if (ieq(s + i, n - i, "inf") || ieq(s + i, n - i, "infinity") || ieq(s + i, n - i, "nan")) return 1;
    size_t d0 = i;
    while (i < n && is_digit(s[i])) i++;
    int int_digits = i > d0;
    if (i < n && s[i] == '.') {
        i++;
        size_t f0 = i;
        while (i < n && is_digit(s[i])) i++;
        if (!int_digits && i == f0) return 0;
    } else if (!int_digits) return 0;
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        i++;
        if (i < n && (s[i] == '+' || s[i] == '-')) i++;
        size_t e0 = i;
        while (i < n && is_digit(s[i])) i++;
        if (i == e0) return 0;
    }
    return i == n;
}

int qf_parse_rows(const char *text, int width, const char *what, double *rows, int max_rows,
                  int *nrows, char *err, size_t errlen) {
    char rowtxt[QF_ROW_REPR_MAX], itemtxt[QF_ROW_REPR_MAX];
    int count = 0;
    size_t pos = 0, total = strlen(text);
    err[0] = '\0';
    for (int chunk = 0; ; chunk++) {
        size_t end = pos;
        while (end < total && text[end] != ';' && text[end] != '\n') end++;
        size_t a = pos, b = end;  /* strip " \t\r\f\v" */
        while (a < b && is_ws(text[a])) a++;
        while (b > a && is_ws(text[b - 1])) b--;
        if (b > a) {
            const char *body = text + a;
            size_t blen = b - a;
            size_t starts[64], lens[64];
            int n = 0;
            size_t i = 0;
            while (i < blen) {
                while (i < blen && is_sep(body[i])) i++;
                if (i >= blen) break;
                size_t s0 = i;
                while (i < blen && !is_sep(body[i])) i++;
                if (n < 64) { starts[n] = s0; lens[n] = i - s0; }
                n++;
            }
            qf_ascii_repr(body, blen, rowtxt, sizeof rowtxt);
            if (n != width) {
                snprintf(err, errlen, "%s row %d %s: expected %d numbers, got %d", what, chunk + 1, rowtxt, width, n);
                return -1;
            }
            for (int j = 0; j < n; j++) {
                if (!is_number(body + starts[j], lens[j])) {
                    qf_ascii_repr(body + starts[j], lens[j], itemtxt, sizeof itemtxt);
                    snprintf(err, errlen, "%s row %d %s: could not convert string to float: %s", what, chunk + 1,
                             rowtxt, itemtxt);
                    return -1;
                }
            }
            double vals[64];
            int finite = 1;
            for (int j = 0; j < n; j++) {
                char num[512];
                size_t l = lens[j] < sizeof num - 1 ? lens[j] : sizeof num - 1;
                if (lens[j] >= sizeof num - 1) {  /* long digit strings: strtod on a heap copy */
                    char *heap = malloc(lens[j] + 1);
                    if (!heap) { snprintf(err, errlen, "%s: out of memory", what); return -1; }
                    memcpy(heap, body + starts[j], lens[j]);
                    heap[lens[j]] = '\0';
                    vals[j] = strtod(heap, NULL);
                    free(heap);
                } else {
                    memcpy(num, body + starts[j], l);
                    num[l] = '\0';
                    vals[j] = strtod(num, NULL);
                }
                if (!isfinite(vals[j])) finite = 0;
            }
            if (!finite) {
                snprintf(err, errlen, "%s row %d %s: values must be finite", what, chunk + 1, rowtxt);
                return -1;
            }
            if (count >= max_rows) {
                snprintf(err, errlen, "%s: more than %d rows", what, max_rows);
                return -1;
            }
            for (int j = 0; j < n; j++) rows[count * width + j] = vals[j];
            count++;
        }
        if (end >= total) break;
        pos = end + 1;
    }
    *nrows = count;
    return 0;
}

int qf_numeric_rows(const void *data, const size_t *offsets, int n, int n_max, int width, const char *prefix,
                    const char *const *columns, double *rows, char *err, size_t errlen) {
    err[0] = '\0';
    if (n < 0 || n > n_max) {
        snprintf(err, errlen, "parameter %s_rows = %d: expected 0 (use the String parameter %s) to %d rows", prefix,
                 n, prefix, n_max);
        return -1;
    }
    for (int i = 0; i < n; i++) {
        for (int j = 0; j < width; j++) {
            double v = *(const double *)((const char *)data + offsets[i * width + j]);
            if (!isfinite(v)) {
                char r[40];
                qf_repr_double(v, r, sizeof r);
                snprintf(err, errlen, "parameter %s_%s_%d = %s: must be finite", prefix, columns[j], i + 1, r);
                return -1;
            }
            rows[i * width + j] = v;
        }
    }
    return 0;
}

int qf_choice_from_code(const char *name, int code, const char *const *choices, int nchoices,
                        const char *string_name, char *err, size_t errlen) {
    err[0] = '\0';
    if (code == 0) return -1;
    if (code >= 1 && code <= nchoices) return code - 1;
    snprintf(err, errlen, "parameter %s = %d: expected 0 (use the String parameter %s)", name, code, string_name);
    for (int k = 0; k < nchoices; k++) {
        char r[256];
        qf_ascii_repr(choices[k], strlen(choices[k]), r, sizeof r);
        qf_appendf(err, errlen, ", %d (%s)", k + 1, r);
    }
    return -2;
}
