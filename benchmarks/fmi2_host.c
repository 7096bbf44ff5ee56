/* fmi2_host.c - a minimal FMI 2.0 co-simulation host with no Python in the process.
 *
 * What a user's own C importer does: load each FMU's binary (Linux: dlopen
 * binaries/linux64/<id>.so; Windows: LoadLibrary binaries/win64/<id>.dll), call the FMI 2.0
 * functions, and step the components one after another (Gauss-Seidel) in the order given,
 * exchanging Real values through a table of slots. benchmarks/c_host.py writes the plan from
 * a system file with cosim's reader, so the stepping order, parameters and connections are
 * those of our master; the host's result must equal the master's. benchmarks/fmi3_host.c is
 * the same host for FMI 3.0.
 *
 * Builds with any C99 compiler for Linux (cc ... -ldl) and for Windows (mingw-w64:
 * x86_64-w64-mingw32-gcc ... -static); the platform folder is chosen at compile time.
 * FMI 2.0 names no ARM platform (linux64 is "64-bit Linux" whatever the machine), so an
 * aarch64 build of this host loads binaries/linux64 too; ours carry x86-64 code there.
 *
 * Plan (text, one directive per line):
 *   step H | steps N | slots S
 *   component NAME UNZIPDIR MODELIDENTIFIER GUID
 *   param r|i|b VR VALUE        param s VR rest-of-line
 *   in VR SLOT                   (input VR <- slot)
 *   out VR SLOT                  (output VR -> slot)
 * UNZIPDIR is a path of the host's platform (on Windows "Z:\\tmp\\x" or "C:/x"; no spaces).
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
#define PLATFORM "win64"
#define LIBEXT ".dll"
#else
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#define PLATFORM "linux64"
#define LIBEXT ".so"
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"

#define MAXC 16
#define MAXV 128
#define MAXP 64

/* ------------------------------------------------------------------ platform */
#include "host_platform.h"

/* "file:" URI of a local folder: file:///C:/x on Windows, file:///tmp/x elsewhere;
 * backslashes become '/', anything but unreserved characters, '/' and ':' is %-encoded. */
static void file_uri(char *out, size_t n, const char *dir, const char *sub) {
    char path[2048];
    snprintf(path, sizeof path, "%s/%s", dir, sub);
    size_t o = (size_t)snprintf(out, n, "file://%s", path[0] == '/' ? "" : "/");
    for (const char *c = path; *c && o + 4 < n; c++) {
        unsigned char ch = (unsigned char)(*c == '\\' ? '/' : *c);
        if ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') ||
            strchr("-._~/:", ch))
            out[o++] = (char)ch;
        else
            o += (size_t)snprintf(out + o, n - o, "%%%02X", ch);
    }
    out[o] = '\0';
}

/* ------------------------------------------------------------------ host */
typedef struct {
    char name[128], dir[1024], id[128], guid[256];
    lib_t lib;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    fmi2DoStepTYPE *doStep;
    int n_in, n_out, n_par;
    fmi2ValueReference in_vr[MAXV], out_vr[MAXV];
    int in_slot[MAXV], out_slot[MAXV];
    char par_kind[MAXP];
    fmi2ValueReference par_vr[MAXP];
    char *par_val[MAXP];
} Comp;

static Comp comps[MAXC];
static int ncomp;
static double *slots;
static int nslots;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name ? name : "?", (int)status, category ? category : "");
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *sym(Comp *k, const char *fn) {
    void *p = lib_sym(k->lib, fn);
    if (!p) { fprintf(stderr, "%s: no symbol %s\n", k->name, fn); exit(2); }
    return p;
}

static void check(fmi2Status st, Comp *k, const char *call, double t) {
    if (st > fmi2Warning) { fprintf(stderr, "%s: %s failed with status %d at t=%g\n", k->name, call, (int)st, t); exit(2); }
}

static void exchange_inputs(Comp *k, double t) {
    double v[MAXV];
    for (int i = 0; i < k->n_in; i++) v[i] = slots[k->in_slot[i]];
    if (k->n_in) check(k->setReal(k->c, k->in_vr, (size_t)k->n_in, v), k, "fmi2SetReal", t);
}

static void read_outputs(Comp *k, double t) {
    double v[MAXV];
    if (!k->n_out) return;
    check(k->getReal(k->c, k->out_vr, (size_t)k->n_out, v), k, "fmi2GetReal", t);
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
            if (sscanf(line, "component %127s %1023s %127s %255s", cur->name, cur->dir, cur->id, cur->guid) != 4) {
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
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < ncomp; i++) {
        Comp *k = &comps[i];
        char path[2048], res[4096];
        snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" LIBEXT, k->dir, k->id);
        k->lib = lib_open(path);
        if (!k->lib) { fprintf(stderr, "%s: cannot load %s: %s\n", k->name, path, lib_error()); return 2; }
        k->instantiate = (fmi2InstantiateTYPE *)sym(k, "fmi2Instantiate");
        k->freeInstance = (fmi2FreeInstanceTYPE *)sym(k, "fmi2FreeInstance");
        k->setupExperiment = (fmi2SetupExperimentTYPE *)sym(k, "fmi2SetupExperiment");
        k->enterInit = (fmi2EnterInitializationModeTYPE *)sym(k, "fmi2EnterInitializationMode");
        k->exitInit = (fmi2ExitInitializationModeTYPE *)sym(k, "fmi2ExitInitializationMode");
        k->terminate = (fmi2TerminateTYPE *)sym(k, "fmi2Terminate");
        k->setReal = (fmi2SetRealTYPE *)sym(k, "fmi2SetReal");
        k->getReal = (fmi2GetRealTYPE *)sym(k, "fmi2GetReal");
        k->setInteger = (fmi2SetIntegerTYPE *)sym(k, "fmi2SetInteger");
        k->setBoolean = (fmi2SetBooleanTYPE *)sym(k, "fmi2SetBoolean");
        k->setString = (fmi2SetStringTYPE *)sym(k, "fmi2SetString");
        k->doStep = (fmi2DoStepTYPE *)sym(k, "fmi2DoStep");
        file_uri(res, sizeof res, k->dir, "resources");
        k->c = k->instantiate(k->name, fmi2CoSimulation, k->guid, res, &cb, fmi2False, fmi2False);
        if (!k->c) { fprintf(stderr, "%s: fmi2Instantiate returned NULL\n", k->name); return 2; }
        for (int p = 0; p < k->n_par; p++) {
            fmi2ValueReference vr = k->par_vr[p];
            const char *v = k->par_val[p];
            fmi2Status st = fmi2Error;
            if (k->par_kind[p] == 'r') { fmi2Real x = strtod(v, NULL); st = k->setReal(k->c, &vr, 1, &x); }
            else if (k->par_kind[p] == 'i') { fmi2Integer x = (fmi2Integer)strtol(v, NULL, 10); st = k->setInteger(k->c, &vr, 1, &x); }
            else if (k->par_kind[p] == 'b') { fmi2Boolean x = atoi(v) ? fmi2True : fmi2False; st = k->setBoolean(k->c, &vr, 1, &x); }
            else if (k->par_kind[p] == 's') { fmi2String x = v; st = k->setString(k->c, &vr, 1, &x); }
            check(st, k, "fmi2SetXXX (parameter)", 0.0);
        }
    }
    for (int i = 0; i < ncomp; i++) {
        check(comps[i].setupExperiment(comps[i].c, fmi2False, 0.0, 0.0, fmi2False, 0.0), &comps[i], "fmi2SetupExperiment", 0.0);
        check(comps[i].enterInit(comps[i].c), &comps[i], "fmi2EnterInitializationMode", 0.0);
    }
    /* initial values: propagate outputs to inputs until nothing changes (bounded by the number of components) */
    for (int sweep = 0; sweep <= ncomp; sweep++) {
        for (int i = 0; i < ncomp; i++) read_outputs(&comps[i], 0.0);
        for (int i = 0; i < ncomp; i++) exchange_inputs(&comps[i], 0.0);
    }
    for (int i = 0; i < ncomp; i++) check(comps[i].exitInit(comps[i].c), &comps[i], "fmi2ExitInitializationMode", 0.0);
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
            exchange_inputs(k, t);
            check(k->doStep(k->c, t, h, fmi2True), k, "fmi2DoStep", t);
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
