/*
 * Minimal C host for one FMI 2.0 co-simulation FMU (extracted):
 *   c_host LIBRARY GUID RESOURCE_URI N_INSTANCES N_STEPS H [dlclose]
 * Instantiates N_INSTANCES instances one after another, steps each N_STEPS
 * times, frees it; with "dlclose" unloads the library before returning from
 * main. Used by run_exit_stress.py to reproduce the heap corruption at exit.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *C;
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*alloc)(size_t, size_t);
    void (*free)(void *);
    void *step_finished;
    void *env;
} Callbacks;

static void logger(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    (void)env; (void)cat;
    if (status >= 3) fprintf(stderr, "[%s %d] %s\n", name, status, msg);
}

#define SYM(var, name) \
    *(void **)(&var) = dlsym(lib, name); \
    if (!var) { fprintf(stderr, "no %s\n", name); return 2; }

int main(int argc, char **argv) {
    if (argc < 7) { fprintf(stderr, "usage: c_host LIB GUID URI N STEPS H [dlclose]\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    C (*inst)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    int (*setup)(C, int, double, double, int, double), (*enter)(C), (*exit_)(C), (*term)(C);
    int (*step)(C, double, double, int);
    void (*freei)(C);
    SYM(inst, "fmi2Instantiate"); SYM(setup, "fmi2SetupExperiment"); SYM(enter, "fmi2EnterInitializationMode");
    SYM(exit_, "fmi2ExitInitializationMode"); SYM(step, "fmi2DoStep"); SYM(term, "fmi2Terminate");
    SYM(freei, "fmi2FreeInstance");
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    int n = atoi(argv[4]), steps = atoi(argv[5]);
    double h = atof(argv[6]);
    for (int i = 0; i < n; i++) {
        char name[32];
        snprintf(name, sizeof name, "i%d", i);
        C c = inst(name, 1, argv[2], argv[3], &cb, 0, 0);
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 3; }
        if (setup(c, 0, 0, 0, 0, 0) > 1 || enter(c) > 1 || exit_(c) > 1) { fprintf(stderr, "init failed\n"); return 3; }
        for (int k = 0; k < steps; k++)
            if (step(c, k * h, h, 1) > 1) { fprintf(stderr, "step %d failed\n", k); return 3; }
        term(c);
        freei(c);
    }
    if (argc > 7 && strcmp(argv[7], "dlclose") == 0) dlclose(lib);
    printf("ok\n");
    return 0;
}
