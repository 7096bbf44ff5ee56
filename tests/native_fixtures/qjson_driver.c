/* Test driver for native/common/qjson.c: parses stdin; prints "OK " and a canonical dump
 * (numbers as hex floats) or "ERR " and the message. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qjson.h"

static void dump(const qj_value *v) {
    switch (v->kind) {
        case QJ_NULL: printf("null"); break;
        case QJ_BOOL: printf(v->number ? "true" : "false"); break;
        case QJ_NUMBER: printf("%a", v->number); break;
        case QJ_STRING:
            putchar('"');
            for (const unsigned char *s = (const unsigned char *)v->string; *s; s++) printf("%02x", *s);
            putchar('"');
            break;
        case QJ_ARRAY:
            putchar('[');
            for (size_t i = 0; i < v->n; i++) { if (i) putchar(','); dump(&v->items[i]); }
            putchar(']');
            break;
        case QJ_OBJECT:
            putchar('{');
            for (size_t i = 0; i < v->n; i++) {
                if (i) putchar(',');
                putchar('"');
                for (const unsigned char *s = (const unsigned char *)v->keys[i]; *s; s++) printf("%02x", *s);
                printf("\":");
                dump(&v->items[i]);
            }
            putchar('}');
            break;
    }
}

int main(void) {
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap);
    size_t k;
    while ((k = fread(buf + n, 1, cap - n - 1, stdin)) > 0) {
        n += k;
        if (n + 1 >= cap) buf = realloc(buf, cap *= 2);
    }
    buf[n] = '\0';
    if (strlen(buf) != n) { printf("ERR embedded NUL\n"); return 0; }
    qj_value v;
    char err[256];
    if (qj_parse(buf, &v, err, sizeof err) != 0) {
        printf("ERR %s\n", err);
    } else {
        printf("OK ");
        dump(&v);
        printf("\n");
        qj_free(&v);
    }
    free(buf);
    return 0;
}
