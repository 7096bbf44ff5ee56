/* quad6_util - see quad6_util.h. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "quad6_util.h"
#include "qf_repr.h"
#include "qjson.h"

void qf6_fmt_g(double v, int prec, char *buf, size_t n) {
    if (isnan(v)) { snprintf(buf, n, "nan"); return; }
    if (isinf(v)) { snprintf(buf, n, v > 0 ? "inf" : "-inf"); return; }
    snprintf(buf, n, "%.*g", prec, v);
}

void qf6_repr_str(const char *s, char *buf, size_t n) {
    if (n == 0) return;
    int has_sq = strchr(s, '\'') != NULL, has_dq = strchr(s, '"') != NULL;
    char q = (has_sq && !has_dq) ? '"' : '\'';
    size_t k = 0;
#define PUT(ch) do { if (k + 1 < n) buf[k++] = (ch); } while (0)
    PUT(q);
    for (const unsigned char *c = (const unsigned char *)s; *c; c++) {
        char tmp[8];
        const char *esc = NULL;
        if (*c == '\\') esc = "\\\\";
        else if (*c == '\n') esc = "\\n";
        else if (*c == '\t') esc = "\\t";
        else if (*c == '\r') esc = "\\r";
        else if (*c == (unsigned char)q) esc = q == '\'' ? "\\'" : "\\\"";
        else if (*c < 0x20 || *c == 0x7f) { snprintf(tmp, sizeof tmp, "\\x%02x", *c); esc = tmp; }
        if (esc) for (; *esc; esc++) PUT(*esc);
        else PUT((char)*c);
    }
    PUT(q);
#undef PUT
    buf[k] = '\0';
}

void qf6_repr_list(const double *v, int len, char *buf, size_t n) {
    size_t k = 0;
    if (n == 0) return;
    buf[0] = '\0';
    k += (size_t)snprintf(buf + k, n - k, "[");
    for (int i = 0; i < len && k < n; i++) {
        char r[40];
        qf_repr_double(v[i], r, sizeof r);
        k += (size_t)snprintf(buf + k, n - k, "%s%s", i ? ", " : "", r);
    }
    if (k < n) snprintf(buf + k, n - k, "]");
}

/* ---------------------------------------------------------------- controller helpers */
static const int TRACKED[4] = {0, 1, 2, 8};  /* x, y, z, psi */

void qf6_embed_reference(const double r[4], double xr[12]) {
    for (int i = 0; i < 12; i++) xr[i] = 0.0;
    for (int k = 0; k < 4; k++) xr[TRACKED[k]] = r[k];
}

void qf6_ref_ff_init(qf6_ref_ff *f, double Ts, int enabled) {
    f->Ts = Ts;
    f->enabled = enabled ? 1 : 0;
    f->has_prev = 0;
    for (int k = 0; k < 4; k++) f->prev[k] = 0.0;
}

void qf6_ref_ff_call(qf6_ref_ff *f, const double r[4], double xr[12]) {
    qf6_embed_reference(r, xr);
    if (f->enabled && f->has_prev) {
        /* rate = (r - prev) / Ts; xr[xdot, ydot, zdot] = rate[:3]; xr[r] = rate[3] */
        xr[3] = (r[0] - f->prev[0]) / f->Ts;
        xr[4] = (r[1] - f->prev[1]) / f->Ts;
        xr[5] = (r[2] - f->prev[2]) / f->Ts;
        xr[11] = (r[3] - f->prev[3]) / f->Ts;
    }
    for (int k = 0; k < 4; k++) f->prev[k] = r[k];
    f->has_prev = 1;
}

void qf6_sampled_init(qf6_sampled *s, double Ts, const double u_start[4], double t_start) {
    s->Ts = Ts;
    for (int k = 0; k < 4; k++) s->u[k] = u_start[k];
    s->next_sample = t_start;
    s->started = 0;
}

int qf6_sampled_due(const qf6_sampled *s, double t) { return t + QF6_EPS_T >= s->next_sample; }

qf_status qf6_sampled_commit(qf6_sampled *s, double t, const double u[4], const qf_env *env) {
    for (int j = 0; j < 4; j++)
        if (!isfinite(u[j])) {
            char list[256];
            qf6_repr_list(u, 4, list, sizeof list);
            env->log(env, QF_ERROR, "control law returned a non-finite command %s", list);
            return QF_ERROR;
        }
    for (int k = 0; k < 4; k++) s->u[k] = u[k];
    s->next_sample += s->Ts;
    if (s->next_sample < t - QF6_EPS_T) s->next_sample = t + s->Ts;  /* keep the clock on the grid */
    return QF_OK;
}

void qf6_matvec(const double *M, int rows, int cols, const double *v, double *y) {
    /* controller_fmu.lqg.matvec: np.add.accumulate(M * v, axis=1)[:, -1], i.e. sequential sums
     * s = M[i,0] v[0]; s += M[i,j] v[j] for j = 1.. (cols >= 1) */
    for (int i = 0; i < rows; i++) {
        double s = M[i * cols] * v[0];
        for (int j = 1; j < cols; j++) s += M[i * cols + j] * v[j];
        y[i] = s;
    }
}

char *qf6_read_resource(const char *resource_dir, const char *name, char *err, size_t errlen) {
    if (!resource_dir) {
        snprintf(err, errlen, "resource '%s': the FMU instance has no resources folder", name);
        return NULL;
    }
    size_t len = strlen(resource_dir) + strlen(name) + 2;
    char *path = malloc(len);
    if (!path) { snprintf(err, errlen, "out of memory"); return NULL; }
    snprintf(path, len, "%s/%s", resource_dir, name);
    char e2[256];
    char *text = qj_read_file(path, e2, sizeof e2);
    free(path);
    if (!text) snprintf(err, errlen, "resource '%s' not found in %s", name, resource_dir);
    return text;
}
