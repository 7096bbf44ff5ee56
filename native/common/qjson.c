/* qjson - see qjson.h. Recursive descent over RFC 8259 JSON, depth-limited. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "qjson.h"

#define QJ_MAX_DEPTH 64

typedef struct { const char *s; size_t pos; char *err; size_t errlen; int failed; } qj_parser;

static void fail(qj_parser *p, const char *what) {
    if (!p->failed) snprintf(p->err, p->errlen, "JSON: %s at byte %zu", what, p->pos);
    p->failed = 1;
}

static void skip_ws(qj_parser *p) {
    while (p->s[p->pos] == ' ' || p->s[p->pos] == '\t' || p->s[p->pos] == '\n' || p->s[p->pos] == '\r') p->pos++;
}

static int parse_value(qj_parser *p, qj_value *v, int depth);

static int push(qj_value *v, size_t *cap, const qj_value *item, char *key) {
    if (v->n == *cap) {
        size_t nc = *cap ? 2 * *cap : 8;
        qj_value *ni = realloc(v->items, nc * sizeof *ni);
        if (!ni) return -1;
        v->items = ni;
        if (v->kind == QJ_OBJECT) {
            char **nk = realloc(v->keys, nc * sizeof *nk);
            if (!nk) return -1;
            v->keys = nk;
        }
        *cap = nc;
    }
    v->items[v->n] = *item;
    if (v->kind == QJ_OBJECT) v->keys[v->n] = key;
    v->n++;
    return 0;
}

static char *parse_string_raw(qj_parser *p) {
    /* p->s[p->pos] == '"' */
    size_t start = ++p->pos, cap = 16, len = 0;
    char *out = malloc(cap);
    if (!out) { fail(p, "out of memory"); return NULL; }
    (void)start;
    for (;;) {
        unsigned char c = (unsigned char)p->s[p->pos];
        if (c == '\0') { fail(p, "unterminated string"); free(out); return NULL; }
        if (c < 0x20) { fail(p, "control character in string"); free(out); return NULL; }
        if (len + 8 >= cap) {
            cap *= 2;
            char *n = realloc(out, cap);
            if (!n) { free(out); fail(p, "out of memory"); return NULL; }
            out = n;
        }
        if (c == '"') { p->pos++; break; }
        if (c == '\\') {
            char e = p->s[p->pos + 1];
            p->pos += 2;
            switch (e) {
            case '"': out[len++] = '"'; break;
            case '\\': out[len++] = '\\'; break;
            case '/': out[len++] = '/'; break;
            case 'b': out[len++] = '\b'; break;
            case 'f': out[len++] = '\f'; break;
            case 'n': out[len++] = '\n'; break;
            case 'r': out[len++] = '\r'; break;
            case 't': out[len++] = '\t'; break;
            case 'u': {
                unsigned cp = 0;
                for (int i = 0; i < 4; i++) {
                    char h = p->s[p->pos + i];
                    cp <<= 4;
                    if (h >= '0' && h <= '9') cp |= (unsigned)(h - '0');
                    else if (h >= 'a' && h <= 'f') cp |= (unsigned)(h - 'a' + 10);
                    else if (h >= 'A' && h <= 'F') cp |= (unsigned)(h - 'A' + 10);
                    else { fail(p, "bad \\u escape"); free(out); return NULL; }
                }
                p->pos += 4;
                /* a surrogate pair \uD8xx\uDCxx is one code point (as Python's json reads it) */
                if (cp >= 0xD800 && cp <= 0xDBFF && p->s[p->pos] == '\\' && p->s[p->pos + 1] == 'u') {
                    unsigned lo = 0;
                    int ok = 1;
                    for (int i = 0; i < 4 && ok; i++) {
                        char h = p->s[p->pos + 2 + i];
                        lo <<= 4;
                        if (h >= '0' && h <= '9') lo |= (unsigned)(h - '0');
                        else if (h >= 'a' && h <= 'f') lo |= (unsigned)(h - 'a' + 10);
                        else if (h >= 'A' && h <= 'F') lo |= (unsigned)(h - 'A' + 10);
                        else ok = 0;
                    }
                    if (ok && lo >= 0xDC00 && lo <= 0xDFFF) {
                        cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
                        p->pos += 6;
                        out[len++] = (char)(0xF0 | (cp >> 18)); out[len++] = (char)(0x80 | ((cp >> 12) & 0x3F));
                        out[len++] = (char)(0x80 | ((cp >> 6) & 0x3F)); out[len++] = (char)(0x80 | (cp & 0x3F));
                        break;
                    }
                }
                /* UTF-8 encode (a lone surrogate stays a 3-byte sequence) */
                if (cp < 0x80) out[len++] = (char)cp;
                else if (cp < 0x800) { out[len++] = (char)(0xC0 | (cp >> 6)); out[len++] = (char)(0x80 | (cp & 0x3F)); }
                else { out[len++] = (char)(0xE0 | (cp >> 12)); out[len++] = (char)(0x80 | ((cp >> 6) & 0x3F));
                       out[len++] = (char)(0x80 | (cp & 0x3F)); }
                break;
            }
            default: fail(p, "bad escape in string"); free(out); return NULL;
            }
            continue;
        }
        out[len++] = (char)c;
        p->pos++;
    }
    out[len] = '\0';
    return out;
}

static int parse_number(qj_parser *p, qj_value *v) {
    const char *s = p->s + p->pos;
    size_t i = 0;
    /* validate the JSON number grammar before strtod (which accepts more: hex, inf, nan) */
    if (s[i] == '-') i++;
    if (s[i] == '0') i++;
    else if (s[i] >= '1' && s[i] <= '9') while (s[i] >= '0' && s[i] <= '9') i++;
    else { fail(p, "bad number"); return -1; }
    if (s[i] == '.') { i++; if (!(s[i] >= '0' && s[i] <= '9')) { fail(p, "bad number"); return -1; }
                       while (s[i] >= '0' && s[i] <= '9') i++; }
    if (s[i] == 'e' || s[i] == 'E') { i++; if (s[i] == '+' || s[i] == '-') i++;
        if (!(s[i] >= '0' && s[i] <= '9')) { fail(p, "bad number"); return -1; }
        while (s[i] >= '0' && s[i] <= '9') i++; }
    char buf[64];
    char *heap = NULL, *txt = buf;
    if (i >= sizeof buf) { heap = malloc(i + 1); if (!heap) { fail(p, "out of memory"); return -1; } txt = heap; }
    memcpy(txt, s, i);
    txt[i] = '\0';
    errno = 0;
    v->kind = QJ_NUMBER;
    v->number = strtod(txt, NULL);
    free(heap);
    p->pos += i;
    return 0;
}

static int parse_value(qj_parser *p, qj_value *v, int depth) {
    memset(v, 0, sizeof *v);
    if (depth > QJ_MAX_DEPTH) { fail(p, "nesting too deep"); return -1; }
    skip_ws(p);
    char c = p->s[p->pos];
    if (c == '{' || c == '[') {
        int obj = c == '{';
        char close = obj ? '}' : ']';
        size_t cap = 0;
        v->kind = obj ? QJ_OBJECT : QJ_ARRAY;
        p->pos++;
        skip_ws(p);
        if (p->s[p->pos] == close) { p->pos++; return 0; }
        for (;;) {
            char *key = NULL;
            qj_value item;
            skip_ws(p);
            if (obj) {
                if (p->s[p->pos] != '"') { fail(p, "expected a key string"); return -1; }
                key = parse_string_raw(p);
                if (!key) return -1;
                skip_ws(p);
                if (p->s[p->pos] != ':') { free(key); fail(p, "expected ':'"); return -1; }
                p->pos++;
            }
            if (parse_value(p, &item, depth + 1) != 0) { free(key); qj_free(&item); return -1; }
            if (push(v, &cap, &item, key) != 0) { free(key); qj_free(&item); fail(p, "out of memory"); return -1; }
            skip_ws(p);
            if (p->s[p->pos] == ',') { p->pos++; continue; }
            if (p->s[p->pos] == close) { p->pos++; return 0; }
            fail(p, obj ? "expected ',' or '}'" : "expected ',' or ']'");
            return -1;
        }
    }
    if (c == '"') {
        v->kind = QJ_STRING;
        v->string = parse_string_raw(p);
        return v->string ? 0 : -1;
    }
    if (strncmp(p->s + p->pos, "true", 4) == 0) { v->kind = QJ_BOOL; v->number = 1; p->pos += 4; return 0; }
    if (strncmp(p->s + p->pos, "false", 5) == 0) { v->kind = QJ_BOOL; v->number = 0; p->pos += 5; return 0; }
    if (strncmp(p->s + p->pos, "null", 4) == 0) { v->kind = QJ_NULL; p->pos += 4; return 0; }
    if (c == '-' || (c >= '0' && c <= '9')) return parse_number(p, v);
    fail(p, c ? "unexpected character" : "unexpected end of text");
    return -1;
}

int qj_parse(const char *text, qj_value *out, char *err, size_t errlen) {
    qj_parser p = {text, 0, err, errlen, 0};
    if (errlen) err[0] = '\0';
    if (parse_value(&p, out, 0) != 0) { qj_free(out); return -1; }
    skip_ws(&p);
    if (text[p.pos] != '\0') { fail(&p, "text after the JSON value"); qj_free(out); return -1; }
    return 0;
}

void qj_free(qj_value *v) {
    if (!v) return;
    for (size_t i = 0; i < v->n; i++) {
        qj_free(&v->items[i]);
        if (v->keys) free(v->keys[i]);
    }
    free(v->items);
    free(v->keys);
    free(v->string);
    memset(v, 0, sizeof *v);
}

const qj_value *qj_get(const qj_value *obj, const char *key) {
    if (!obj || obj->kind != QJ_OBJECT) return NULL;
    for (size_t i = 0; i < obj->n; i++)
        if (strcmp(obj->keys[i], key) == 0) return &obj->items[i];
    return NULL;
}

long qj_count_numbers(const qj_value *v) {
    if (!v) return -1;
    if (v->kind == QJ_NUMBER) return 1;
    if (v->kind != QJ_ARRAY) return -1;
    long total = 0;
    for (size_t i = 0; i < v->n; i++) {
        long c = qj_count_numbers(&v->items[i]);
        if (c < 0) return -1;
        total += c;
    }
    return total;
}

static void flatten(const qj_value *v, double *out, size_t *k) {
    if (v->kind == QJ_NUMBER) { out[(*k)++] = v->number; return; }
    for (size_t i = 0; i < v->n; i++) flatten(&v->items[i], out, k);
}

int qj_read_doubles(const qj_value *v, double *out, size_t n, char *err, size_t errlen) {
    long c = qj_count_numbers(v);
    if (c < 0) { snprintf(err, errlen, "expected a number or a nested array of numbers"); return -1; }
    if ((size_t)c != n) { snprintf(err, errlen, "expected %zu numbers, found %ld", n, c); return -1; }
    size_t k = 0;
    flatten(v, out, &k);
    return 0;
}

char *qj_read_file(const char *path, char *err, size_t errlen) {
    FILE *f = fopen(path, "rb");
    if (!f) { snprintf(err, errlen, "cannot open %s", path); return NULL; }
    if (fseek(f, 0, SEEK_END) != 0) { fclose(f); snprintf(err, errlen, "cannot read %s", path); return NULL; }
    long size = ftell(f);
    if (size < 0 || fseek(f, 0, SEEK_SET) != 0) { fclose(f); snprintf(err, errlen, "cannot read %s", path); return NULL; }
    char *buf = malloc((size_t)size + 1);
    if (!buf) { fclose(f); snprintf(err, errlen, "out of memory reading %s", path); return NULL; }
    size_t got = fread(buf, 1, (size_t)size, f);
    fclose(f);
    if (got != (size_t)size) { free(buf); snprintf(err, errlen, "short read of %s", path); return NULL; }
    buf[size] = '\0';
    return buf;
}
