/* qjson - a small, strict JSON reader for design data (JSON resource files) and params_json.
 * Numbers are parsed with strtod (correctly rounded, as Python's json), so the doubles
 * equal those the Python flavour reads. Heap memory is used only while parsing at
 * initialization; a model copies what it needs into its ModelData and frees the tree. */
#ifndef QF_QJSON_H
#define QF_QJSON_H
#include <stddef.h>

typedef enum { QJ_NULL, QJ_BOOL, QJ_NUMBER, QJ_STRING, QJ_ARRAY, QJ_OBJECT } qj_kind;

typedef struct qj_value {
    qj_kind kind;
    double number;            /* QJ_NUMBER, QJ_BOOL (0/1) */
    char *string;             /* QJ_STRING */
    size_t n;                 /* QJ_ARRAY / QJ_OBJECT: number of items */
    struct qj_value *items;   /* QJ_ARRAY / QJ_OBJECT */
    char **keys;              /* QJ_OBJECT: keys[i] names items[i] */
} qj_value;

/* Parse text into *out (0 on success; else -1 and a message with the byte offset in err). */
int qj_parse(const char *text, qj_value *out, char *err, size_t errlen);
void qj_free(qj_value *v);
/* Member of an object, or NULL. */
const qj_value *qj_get(const qj_value *obj, const char *key);
/* Flatten a number or a nested array of numbers (row-major) into exactly n doubles;
 * 0 on success, -1 with a message naming what (shape, non-number) otherwise. */
int qj_read_doubles(const qj_value *v, double *out, size_t n, char *err, size_t errlen);
/* Count the numbers in a nested array (for checking shapes), -1 if not all numbers. */
long qj_count_numbers(const qj_value *v);
/* Read a whole file (malloc'd, NUL-terminated) or NULL with a message. */
char *qj_read_file(const char *path, char *err, size_t errlen);

#endif
