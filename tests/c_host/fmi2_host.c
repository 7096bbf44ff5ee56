/* fmi2_host.c - a minimal FMI 2.0 co-simulation host with no Python in the process.
 *
 * What a user's own C importer does: dlopen each FMU's binaries/linux64/<id>.so, call the
 * FMI 2.0 functions, and step the components one after another (Gauss-Seidel) in the order
 * given, exchanging Real values through a table of slots. The test (tests/test_native_hosts.py)
 * writes the plan from a system file with cosim's reader, so the stepping order, parameters and
 * connections are those of our master; the host's result must equal the master's.
 *
 * Plan (text, one directive per line):
 *   step H | steps N | slots S
 *   component NAME UNZIPDIR MODELIDENTIFIER GUID
 *   param r|i|b VR VALUE        param s VR rest-of-line
 *   in VR SLOT                   (input VR <- slot)
 *   out VR SLOT                  (output VR -> slot)
 * Output: CSV "time,slot0,..." after initialization and after every macro step.
 * Exit status: 0 on success, 1 on a bad plan, 2 on an FMU call that failed.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

#define MAXC 16
#define MAXV 128
#define MAXP 64

typedef struct {
    char name[128], dir[1024], id[128], guid[256];
    void *lib;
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
    void *p = dlsym(k->lib, fn);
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

static void print_row(double t) {
    printf("%.17g", t);
    for (int i = 0; i < nslots; i++) printf(",%.17g", slots[i]);
    putchar('\n');
}

int main(int argc, char **argv) {
    if (argc != 2) { fprintf(stderr, "usage: %s PLAN\n", argv[0]); return 1; }
    FILE *f = fopen(argv[1], "r");
    if (!f) { fprintf(stderr, "cannot open %s\n", argv[1]); return 1; }
    double h = 0; long nsteps = 0;
    char line[8192];
    Comp *cur = NULL;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\n")] = '\0';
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

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < ncomp; i++) {
        Comp *k = &comps[i];
        char path[2048], res[2048];
        snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", k->dir, k->id);
        k->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
        if (!k->lib) { fprintf(stderr, "%s: dlopen: %s\n", k->name, dlerror()); return 2; }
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
        snprintf(res, sizeof res, "file://%s/resources", k->dir);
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
    for (int i = 0; i < ncomp; i++) {
        comps[i].terminate(comps[i].c);
        comps[i].freeInstance(comps[i].c);
        dlclose(comps[i].lib);
    }
    free(slots);
    for (int i = 0; i < ncomp; i++) for (int p = 0; p < comps[i].n_par; p++) free(comps[i].par_val[p]);
    return 0;
}
