/* schedule - text helpers shared by the signal models (Setpoints, Disturbance) and the
 * testbed plant's messages, equal to their Python counterparts:
 *  - qf_repr_double (qf_repr.h, included here): Python's repr() of a float;
 *  - qf_ascii_repr: Python's ascii() of a str given as UTF-8 (quotes chosen as Python does);
 *  - qf_parse_rows: the row grammar of signals/schedule.py (_parse_rows), same messages;
 *  - qf_numeric_rows, qf_choice_from_code: the numeric forms of the String parameters
 *    (signals/numeric.py), same messages. */
#ifndef QF_SCHEDULE_H
#define QF_SCHEDULE_H
#include <stddef.h>
#include "qf_repr.h"

/* longest ascii() text of a row (a 4096-byte String, every byte escaped as \xNN, quotes) */
#define QF_ROW_REPR_MAX (4 * 4096 + 8)
/* a buffer that holds any message of qf_parse_rows (the row quoted twice, at most) */
#define QF_MESSAGE_MAX (2 * QF_ROW_REPR_MAX + 256)

/* Python ascii(s) of the len bytes at s, read as UTF-8 (an invalid byte is written \xNN). */
void qf_ascii_repr(const char *s, size_t len, char *out, size_t outlen);
/* Append printf-formatted text to a NUL-terminated buffer (truncating at outlen). */
void qf_appendf(char *out, size_t outlen, const char *fmt, ...);

/* Parse rows of `width` numbers (signals.schedule._parse_rows): rows separated by ';' or
 * '\n', items by runs of " \t\r\f\v,"; each item an ASCII decimal number or inf/infinity/nan.
 * Writes up to max_rows rows (row-major) to rows and their count to *nrows; returns 0, or -1
 * with Python's message in err ("<what> row N '<row>': expected 4 numbers, got 3", ...). */
int qf_parse_rows(const char *text, int width, const char *what, double *rows, int max_rows,
                  int *nrows, char *err, size_t errlen);

/* Rows 1..n of a numeric schedule (signals.numeric._rows): row i (0-based), column j is the double
 * at offsets[i * width + j] in data (the variable "<prefix>_<columns[j]>_<i + 1>"). Checks
 * 0 <= n <= n_max, then every value finite (row by row); copies them row-major to rows.
 * Returns 0, or -1 with Python's message in err. */
int qf_numeric_rows(const void *data, const size_t *offsets, int n, int n_max, int width, const char *prefix,
                    const char *const *columns, double *rows, char *err, size_t errlen);

/* signals.numeric.choice_from_code: -1 for code 0 (use the String), code - 1 for 1..nchoices,
 * else -2 with Python's message in err. */
int qf_choice_from_code(const char *name, int code, const char *const *choices, int nchoices,
                        const char *string_name, char *err, size_t errlen);

#endif
