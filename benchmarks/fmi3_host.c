/* fmi3_host.c - a minimal FMI 3.0 co-simulation host with no Python in the process.
 *
 * benchmarks/fmi2_host.c with the FMI 3.0 Co-Simulation calls: load each FMU's binary
 * (fmi3InstantiateCoSimulation, fmi3EnterInitializationMode, fmi3SetFloat64/GetFloat64,
 * fmi3SetInt32, fmi3SetBoolean, fmi3SetString, fmi3DoStep, ...), and step the components one
 * after another (Gauss-Seidel) in the order given, exchanging Float64 values through a
 * table of slots. benchmarks/c_host.py writes the plan from a system file with cosim's reader.
 *
 * The platform folder is chosen at compile time from the target: binaries/x86_64-windows
 * (_WIN32, LoadLibrary, <id>.dll), binaries/aarch64-linux (__aarch64__, dlopen, <id>.so),
 * binaries/x86_64-linux (__x86_64__). Builds with any C99 compiler (cc ... -ldl;
 * x86_64-w64-mingw32-gcc ... -static; aarch64-linux-gnu-gcc ... -static -ldl).
 *
 * Plan (text, one directive per line; the same as fmi2_host.c):
 *   step H | steps N | slots S
 *   component NAME UNZIPDIR MODELIDENTIFIER INSTANTIATIONTOKEN
 *   param r|i|b VR VALUE        param s VR rest-of-line   (r Float64, i Int32, b Boolean, s String)
 *   in VR SLOT                   (Float64 input VR <- slot)
 *   out VR SLOT                  (Float64 output VR -> slot)
 * UNZIPDIR is a path of the host's platform (on Windows "Z:\\tmp\\x" or "C:/x"; no spaces);
 * the FMU gets resourcePath UNZIPDIR/resources/ with the platform's separator.
 * Output: CSV "time,slot0,..." (%.17g, '\n' line ends on every platform) after initialization
 * and after every macro step; with --time instead, no rows but one line "init_s A step_s B"
 * (wall clock, monotonic).
 * Exit status: 0 on success, 1 on a bad plan, 2 on an FMU call that failed.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1 /* C99 printf/strtod: "%.17g" round-trips as on glibc */
#include <fcntl.h>
#include <io.h>
#include <windows.h>
#define PLATFORM "x86_64-windows"
#define LIBEXT ".dll"
#else
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#if defined(__aarch64__)
#define PLATFORM "aarch64-linux"
#elif defined(__x86_64__)
#define PLATFORM "x86_64-linux"
#else
#error "fmi3_host.c: no FMI 3.0 platform folder for this target (add one)"
#endif
#define LIBEXT ".so"
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi3Functions.h"

#define MAXC 16
#define MAXV 128
#define MAXP 64

/* ------------------------------------------------------------------ platform */
#include "host_platform.h"

/* FMI 3.0 resourcePath: an absolute path ending in the platform's separator. */
static void resource_path(char *out, size_t n, const char *dir) {
#ifdef _WIN32
    snprintf(out, n, "%s\\resources\\", dir);
    for (char *c = out; *c; c++) if (*c == '/') *c = '\\';
#else
    snprintf(out, n, "%s/resources/", dir);
#endif
}

/* ------------------------------------------------------------------ host */
typedef struct {
    char name[128], dir[1024], id[128], token[256];
    lib_t lib;
    fmi3Instance c;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3EnterInitializationModeTYPE *enterInit;
    fmi3ExitInitializationModeTYPE *exitInit;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3SetInt32TYPE *setInt32;
    fmi3SetBooleanTYPE *setBoolean;
    fmi3SetStringTYPE *setString;
    fmi3DoStepTYPE *doStep;
    int n_in, n_out, n_par;
    fmi3ValueReference in_vr[MAXV], out_vr[MAXV];
    int in_slot[MAXV], out_slot[MAXV];
    char par_kind[MAXP];
    fmi3ValueReference par_vr[MAXP];
    char *par_val[MAXP];
} Comp;

static Comp comps[MAXC];
static int ncomp;
static double *slots;
static int nslots;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    const Comp *k = (const Comp *)env;
    fprintf(stderr, "[%s %d %s] %s\n", k ? k->name : "?", (int)status, category ? category : "",
            message ? message : "");
}

static void *sym(Comp *k, const char *fn) {
    void *p = lib_sym(k->lib, fn);
    if (!p) { fprintf(stderr, "%s: no symbol %s\n", k->name, fn); exit(2); }
    return p;
}

static void check(fmi3Status st, Comp *k, const char *call, double t) {
    if (st > fmi3Warning) { fprintf(stderr, "%s: %s failed with status %d at t=%g\n", k->name, call, (int)st, t); exit(2); }
}

static void exchange_inputs(Comp *k, double t) {
    fmi3Float64 v[MAXV];
    for (int i = 0; i < k->n_in; i++) v[i] = slots[k->in_slot[i]];
    if (k->n_in) check(k->setFloat64(k->c, k->in_vr, (size_t)k->n_in, v, (size_t)k->n_in), k, "fmi3SetFloat64", t);
}

static void read_outputs(Comp *k, double t) {
    fmi3Float64 v[MAXV];
    if (!k->n_out) return;
    check(k->getFloat64(k->c, k->out_vr, (size_t)k->n_out, v, (size_t)k->n_out), k, "fmi3GetFloat64", t);
    for (int i = 0; i < k->n_out; i++) slots[k->out_slot[i]] = v[i];
}

static int quiet;

static void print_row(double t) {
    if (quiet) return;
    printf("%.17g", t);
    for (int i = 0; i < nslots; i++) printf(",%.17g", slots[i]);
    putchar('\n');
}

int main(int argc, char **argv) {
    platform_init();
    if (argc == 3 && !strcmp(argv[2], "--time")) quiet = 1;
    else if (argc != 2) { fprintf(stderr, "usage: %s PLAN [--time]\n", argv[0]); return 1; }
    FILE *f = fopen(argv[1], "r");
    if (!f) { fprintf(stderr, "cannot open %s\n", argv[1]); return 1; }
    double h = 0; long nsteps = 0;
    char line[8192];
    Comp *cur = NULL;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        char kw[32];
        if (sscanf(line, "%31s", kw) != 1) continue;
        if (!strcmp(kw, "step")) h = strtod(line + 5, NULL);
        else if (!strcmp(kw, "steps")) nsteps = strtol(line + 6, NULL, 10);
        else if (!strcmp(kw, "slots")) { nslots = atoi(line + 6); slots = calloc((size_t)nslots + 1, sizeof *slots); }
        else if (!strcmp(kw, "component")) {
            if (ncomp == MAXC) { fprintf(stderr, "too many components\n"); return 1; }
            cur = &comps[ncomp++];
            if (sscanf(line, "component %127s %1023s %127s %255s", cur->name, cur->dir, cur->id, cur->token) != 4) {
                fprintf(stderr, "bad component line: %s\n", line); return 1; }
        } else if (!strcmp(kw, "param") && cur) {
            char kind; unsigned vr; int off = 0;
            if (sscanf(line, "param %c %u %n", &kind, &vr, &off) < 2 || cur->n_par == MAXP) {
                fprintf(stderr, "bad param line: %s\n", line); return 1; }
            cur->par_kind[cur->n_par] = kind;
            cur->par_vr[cur->n_par] = vr;
            cur->par_val[cur->n_par] = strdup(line + off);
            cur->n_par++;
        } else if (!strcmp(kw, "in") && cur) {
            unsigned vr; int s;
            if (sscanf(line, "in %u %d", &vr, &s) != 2 || cur->n_in == MAXV || s < 0 || s >= nslots) { fprintf(stderr, "bad in line\n"); return 1; }
            cur->in_vr[cur->n_in] = vr; cur->in_slot[cur->n_in++] = s;
        } else if (!strcmp(kw, "out") && cur) {
            unsigned vr; int s;
            if (sscanf(line, "out %u %d", &vr, &s) != 2 || cur->n_out == MAXV || s < 0 || s >= nslots) { fprintf(stderr, "bad out line\n"); return 1; }
            cur->out_vr[cur->n_out] = vr; cur->out_slot[cur->n_out++] = s;
        } else { fprintf(stderr, "bad plan line: %s\n", line); return 1; }
    }
    fclose(f);
    if (h <= 0 || nsteps <= 0 || !slots || !ncomp) { fprintf(stderr, "plan needs step, steps, slots, components\n"); return 1; }

    double t_start = now();
    for (int i = 0; i < ncomp; i++) {
        Comp *k = &comps[i];
        char path[2048], res[2048];
        snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" LIBEXT, k->dir, k->id);
        k->lib = lib_open(path);
        if (!k->lib) { fprintf(stderr, "%s: cannot load %s: %s\n", k->name, path, lib_error()); return 2; }
        k->instantiate = (fmi3InstantiateCoSimulationTYPE *)sym(k, "fmi3InstantiateCoSimulation");
        k->freeInstance = (fmi3FreeInstanceTYPE *)sym(k, "fmi3FreeInstance");
        k->enterInit = (fmi3EnterInitializationModeTYPE *)sym(k, "fmi3EnterInitializationMode");
        k->exitInit = (fmi3ExitInitializationModeTYPE *)sym(k, "fmi3ExitInitializationMode");
        k->terminate = (fmi3TerminateTYPE *)sym(k, "fmi3Terminate");
        k->setFloat64 = (fmi3SetFloat64TYPE *)sym(k, "fmi3SetFloat64");
        k->getFloat64 = (fmi3GetFloat64TYPE *)sym(k, "fmi3GetFloat64");
        k->setInt32 = (fmi3SetInt32TYPE *)sym(k, "fmi3SetInt32");
        k->setBoolean = (fmi3SetBooleanTYPE *)sym(k, "fmi3SetBoolean");
        k->setString = (fmi3SetStringTYPE *)sym(k, "fmi3SetString");
        k->doStep = (fmi3DoStepTYPE *)sym(k, "fmi3DoStep");
        resource_path(res, sizeof res, k->dir);
        k->c = k->instantiate(k->name, k->token, res, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                              (fmi3InstanceEnvironment)k, logger, NULL);
        if (!k->c) { fprintf(stderr, "%s: fmi3InstantiateCoSimulation returned NULL\n", k->name); return 2; }
    }
    /* FMI 3.0: parameters (causality parameter, variability tunable/fixed) and start values
     * are set in Instantiated state or Initialization Mode; as the FMI 2.0 host, before. */
    for (int i = 0; i < ncomp; i++) {
        Comp *k = &comps[i];
        for (int p = 0; p < k->n_par; p++) {
            fmi3ValueReference vr = k->par_vr[p];
            const char *v = k->par_val[p];
            fmi3Status st = fmi3Error;
            if (k->par_kind[p] == 'r') { fmi3Float64 x = strtod(v, NULL); st = k->setFloat64(k->c, &vr, 1, &x, 1); }
            else if (k->par_kind[p] == 'i') { fmi3Int32 x = (fmi3Int32)strtol(v, NULL, 10); st = k->setInt32(k->c, &vr, 1, &x, 1); }
            else if (k->par_kind[p] == 'b') { fmi3Boolean x = atoi(v) ? fmi3True : fmi3False; st = k->setBoolean(k->c, &vr, 1, &x, 1); }
            else if (k->par_kind[p] == 's') { fmi3String x = v; st = k->setString(k->c, &vr, 1, &x, 1); }
            else { fprintf(stderr, "%s: parameter kind %c unknown\n", k->name, k->par_kind[p]); return 1; }
            check(st, k, "fmi3SetXXX (parameter)", 0.0);
        }
    }
    for (int i = 0; i < ncomp; i++)
        check(comps[i].enterInit(comps[i].c, fmi3False, 0.0, 0.0, fmi3False, 0.0), &comps[i], "fmi3EnterInitializationMode", 0.0);
    /* initial values: propagate outputs to inputs until nothing changes (bounded by the number of components) */
    for (int sweep = 0; sweep <= ncomp; sweep++) {
        for (int i = 0; i < ncomp; i++) read_outputs(&comps[i], 0.0);
        for (int i = 0; i < ncomp; i++) exchange_inputs(&comps[i], 0.0);
    }
    for (int i = 0; i < ncomp; i++) check(comps[i].exitInit(comps[i].c), &comps[i], "fmi3ExitInitializationMode", 0.0);
    for (int sweep = 0; sweep <= ncomp; sweep++) {
        for (int i = 0; i < ncomp; i++) read_outputs(&comps[i], 0.0);
        for (int i = 0; i < ncomp; i++) exchange_inputs(&comps[i], 0.0);
    }
    print_row(0.0);
    double t_init = now();
    for (long n = 0; n < nsteps; n++) {
        double t = (double)n * h;  /* communication points t0 + k h, never accumulated */
        for (int i = 0; i < ncomp; i++) {  /* Gauss-Seidel: one after another */
            Comp *k = &comps[i];
            fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
            fmi3Float64 last = t;
            exchange_inputs(k, t);
            check(k->doStep(k->c, t, h, fmi3True, &event, &terminate, &early, &last), k, "fmi3DoStep", t);
            if (terminate) { fprintf(stderr, "%s: fmi3DoStep asked to terminate at t=%g\n", k->name, t); return 2; }
            if (early) { fprintf(stderr, "%s: fmi3DoStep returned early at t=%g (not allowed)\n", k->name, last); return 2; }
            read_outputs(k, t);
        }
        print_row((double)(n + 1) * h);
    }
    if (quiet) printf("init_s %.9f step_s %.9f\n", t_init - t_start, now() - t_init);
    for (int i = 0; i < ncomp; i++) {
        comps[i].terminate(comps[i].c);
        comps[i].freeInstance(comps[i].c);
        lib_close(comps[i].lib);
    }
    free(slots);
    for (int i = 0; i < ncomp; i++) for (int p = 0; p < comps[i].n_par; p++) free(comps[i].par_val[p]);
    return 0;
}
