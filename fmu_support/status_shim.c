/*
 * fmi2Error status shim for pythonfmu 0.7 FMUs (linux64).
 *
 * pythonfmu's binary can return only fmi2OK, fmi2Discard (do_step returned
 * False) and fmi2Fatal (any Python exception, which also destroys the Python
 * instance). This library becomes binaries/linux64/<modelIdentifier>.so and
 * forwards every FMI 2.0 co-simulation function to pythonfmu's library,
 * renamed <modelIdentifier>_pythonfmu.so in the same folder, loaded with
 * dlopen(RTLD_NOW | RTLD_LOCAL) from the shim's own location (dladdr).
 *
 * The logger callback given to fmi2Instantiate is wrapped per instance, so
 * the shim sees the status of every message. If the inner FMU logged a
 * message with status fmi2Error during a call, the call returns fmi2Error
 * (unless it already returned fmi2Error or fmi2Fatal). A plain fmi2Discard
 * without an error message stays fmi2Discard (a master's step rejection).
 *
 * Serialized FMU states carry a 32-byte header written and checked here:
 * magic "QFMUST01", a hash of the FMU's GUID, the payload length and an
 * FNV-1a checksum of the payload (all 64-bit little-endian). Bytes that are
 * not such a state of this FMU are refused with fmi2Error and a message
 * before pythonfmu sees them (pythonfmu decodes them as UTF-8 and JSON in
 * C++, and any failure there is fmi2Fatal).
 *
 * Exit of a C host (pythonfmu 0.7 bug, worked around here): pythonfmu keeps
 * its interpreter state in a global std::shared_ptr that is released twice at
 * process exit, first by its C++ static destructor (an exit handler), then by
 * its destructor function finalizePythonInterpreter (run by _dl_fini), which
 * decrements the reference count inside the already freed block: heap
 * corruption ("free(): corrupted unsorted chunks", "corrupted double-linked
 * list"), seen when the FMU imported numpy. The library cannot be unloaded
 * before (GNU unique symbols make it NODELETE). So the shim registers an exit
 * handler, after loading pythonfmu's library, that runs first and calls
 * finalizePythonInterpreter itself (found in the library's symbol table):
 * the pointer is then reset while still valid and both later releases see
 * an empty pointer. The shim makes itself NODELETE too (pythonfmu's library
 * stays loaded anyway), so a host's dlclose keeps that handler for the exit.
 * See tests/fmu_fixtures/heap_exit/.
 *
 * Messages are forwarded with every '%' doubled and no arguments, so a host
 * that treats the message as a printf format (as FMI intends) prints it
 * unchanged, and a host that does not prints it unchanged unless it has '%'.
 *
 * Self-contained: the FMI 2.0 types are declared here (no headers needed).
 * Build: cc -shared -fPIC -O2 -fvisibility=hidden -o X.so status_shim.c -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <elf.h>
#include <fcntl.h>
#include <link.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#define EXPORT __attribute__((visibility("default")))

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

/* ------------------------------------------------------------------ inner library */

typedef struct {
    const char *(*GetTypesPlatform)(void);
    const char *(*GetVersion)(void);
    fmi2Status (*SetDebugLogging)(fmi2Component, fmi2Boolean, size_t, const fmi2String[]);
    fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                 fmi2Boolean, fmi2Boolean);
    void (*FreeInstance)(fmi2Component);
    fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
    fmi2Status (*EnterInitializationMode)(fmi2Component);
    fmi2Status (*ExitInitializationMode)(fmi2Component);
    fmi2Status (*Terminate)(fmi2Component);
    fmi2Status (*Reset)(fmi2Component);
    fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
    fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
    fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
    fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference[], size_t, fmi2String[]);
    fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
    fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Integer[]);
    fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Boolean[]);
    fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2String[]);
    fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
    fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate *);
    fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t *);
    fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, fmi2Byte[], size_t);
    fmi2Status (*DeSerializeFMUstate)(fmi2Component, const fmi2Byte[], size_t, fmi2FMUstate *);
    fmi2Status (*GetDirectionalDerivative)(fmi2Component, const fmi2ValueReference[], size_t,
                                           const fmi2ValueReference[], size_t, const fmi2Real[], fmi2Real[]);
    fmi2Status (*SetRealInputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t,
                                          const fmi2Integer[], const fmi2Real[]);
    fmi2Status (*GetRealOutputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t,
                                           const fmi2Integer[], fmi2Real[]);
    fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
    fmi2Status (*CancelStep)(fmi2Component);
    fmi2Status (*GetStatus)(fmi2Component, const fmi2StatusKind, fmi2Status *);
    fmi2Status (*GetRealStatus)(fmi2Component, const fmi2StatusKind, fmi2Real *);
    fmi2Status (*GetIntegerStatus)(fmi2Component, const fmi2StatusKind, fmi2Integer *);
    fmi2Status (*GetBooleanStatus)(fmi2Component, const fmi2StatusKind, fmi2Boolean *);
    fmi2Status (*GetStringStatus)(fmi2Component, const fmi2StatusKind, fmi2String *);
} InnerApi;

static InnerApi inner;
static void *inner_handle = NULL;
static int inner_loaded = 0; /* 1 ok, -1 failed */
static char inner_error[4400];
static pthread_mutex_t inner_mutex = PTHREAD_MUTEX_INITIALIZER;

#define LOAD(name)                                                                                 \
    do {                                                                                           \
        *(void **)(&inner.name) = dlsym(inner_handle, "fmi2" #name);                               \
        if (!inner.name) {                                                                         \
            snprintf(inner_error, sizeof inner_error, "status shim: %s has no fmi2" #name, path);  \
            return -1;                                                                             \
        }                                                                                          \
    } while (0)

static int load_symbols(const char *path) {
    LOAD(GetTypesPlatform); LOAD(GetVersion); LOAD(SetDebugLogging); LOAD(Instantiate);
    LOAD(FreeInstance); LOAD(SetupExperiment); LOAD(EnterInitializationMode);
    LOAD(ExitInitializationMode); LOAD(Terminate); LOAD(Reset); LOAD(GetReal); LOAD(GetInteger);
    LOAD(GetBoolean); LOAD(GetString); LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean);
    LOAD(SetString); LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate);
    LOAD(SerializedFMUstateSize); LOAD(SerializeFMUstate); LOAD(DeSerializeFMUstate);
    LOAD(GetDirectionalDerivative); LOAD(SetRealInputDerivatives); LOAD(GetRealOutputDerivatives);
    LOAD(DoStep); LOAD(CancelStep); LOAD(GetStatus); LOAD(GetRealStatus); LOAD(GetIntegerStatus);
    LOAD(GetBooleanStatus); LOAD(GetStringStatus);
    return 1;
}

/* ------------------------------------------------------------------ exit of the host */

static void (*inner_finalize)(void) = NULL; /* pythonfmu's finalizePythonInterpreter */
static volatile int shim_unloading = 0;

/* address of a function of the library file `path` loaded at `base`, by its
 * name in the static symbol table (.symtab: also local symbols); NULL if absent */
static void *local_function(const char *path, ElfW(Addr) base, const char *name) {
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return NULL;
    struct stat st;
    if (fstat(fd, &st) != 0 || (size_t)st.st_size < sizeof(ElfW(Ehdr))) {
        close(fd);
        return NULL;
    }
    size_t size = (size_t)st.st_size;
    const unsigned char *b = (const unsigned char *)mmap(NULL, size, PROT_READ, MAP_PRIVATE, fd, 0);
    close(fd);
    if (b == MAP_FAILED) return NULL;
    void *found = NULL;
    const ElfW(Ehdr) *eh = (const ElfW(Ehdr) *)b;
    if (memcmp(eh->e_ident, ELFMAG, SELFMAG) == 0 && eh->e_shoff && eh->e_shentsize == sizeof(ElfW(Shdr)) &&
        eh->e_shoff + (size_t)eh->e_shnum * sizeof(ElfW(Shdr)) <= size) {
        const ElfW(Shdr) *sh = (const ElfW(Shdr) *)(b + eh->e_shoff);
        for (int i = 0; i < eh->e_shnum && !found; i++) {
            if (sh[i].sh_type != SHT_SYMTAB || sh[i].sh_link >= eh->e_shnum) continue;
            const ElfW(Shdr) *strs = &sh[sh[i].sh_link];
            if (sh[i].sh_offset + sh[i].sh_size > size || strs->sh_offset + strs->sh_size > size || !strs->sh_size)
                continue;
            const char *str = (const char *)(b + strs->sh_offset);
            if (str[strs->sh_size - 1] != '\0') continue;
            const ElfW(Sym) *sym = (const ElfW(Sym) *)(b + sh[i].sh_offset);
            size_t n = sh[i].sh_size / sizeof(ElfW(Sym));
            for (size_t k = 0; k < n; k++) {
                if (ELF64_ST_TYPE(sym[k].st_info) == STT_FUNC && sym[k].st_value && sym[k].st_name < strs->sh_size &&
                    strcmp(str + sym[k].st_name, name) == 0) {
                    found = (void *)(base + sym[k].st_value);
                    break;
                }
            }
        }
    }
    munmap((void *)b, size);
    return found;
}

/* runs before pythonfmu's static destructors (registered after them), at exit only */
static void finalize_inner_at_exit(void) {
    if (!shim_unloading && inner_finalize) {
        void (*f)(void) = inner_finalize;
        inner_finalize = NULL;
        f();
    }
}

static void prepare_exit(const char *path, const char *shim_path) {
    Dl_info info;
    if (!dladdr(*(void **)(&inner.GetVersion), &info) || !info.dli_fbase) return;
    inner_finalize = (void (*)(void))local_function(path, (ElfW(Addr))info.dli_fbase, "finalizePythonInterpreter");
    if (inner_finalize) {
        dlopen(shim_path, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE); /* keep the exit handler's code */
        atexit(finalize_inner_at_exit);
    }
}

/* <dir>/<stem>.so -> <dir>/<stem>_pythonfmu.so */
static int load_inner(void) {
    pthread_mutex_lock(&inner_mutex);
    if (inner_loaded == 0) {
        Dl_info info;
        char path[4096];
        if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
            snprintf(inner_error, sizeof inner_error, "status shim: dladdr cannot locate the shim library");
            inner_loaded = -1;
        } else {
            size_t n = strlen(info.dli_fname);
            const char *dot = strrchr(info.dli_fname, '.');
            const char *slash = strrchr(info.dli_fname, '/');
            size_t stem = (dot && (!slash || dot > slash)) ? (size_t)(dot - info.dli_fname) : n;
            if (stem + sizeof "_pythonfmu.so" > sizeof path) {
                snprintf(inner_error, sizeof inner_error, "status shim: path too long: %s", info.dli_fname);
                inner_loaded = -1;
            } else {
                memcpy(path, info.dli_fname, stem);
                strcpy(path + stem, "_pythonfmu.so");
                inner_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
                if (!inner_handle) {
                    snprintf(inner_error, sizeof inner_error, "status shim: cannot load %s: %s", path, dlerror());
                    inner_loaded = -1;
                } else {
                    inner_loaded = load_symbols(path);
                    if (inner_loaded < 0) {
                        dlclose(inner_handle);
                        inner_handle = NULL;
                    } else {
                        prepare_exit(path, info.dli_fname);
                    }
                }
            }
        }
    }
    int ok = inner_loaded;
    pthread_mutex_unlock(&inner_mutex);
    return ok;
}

__attribute__((destructor)) static void unload_inner(void) {
    /* mirror the host unloading pythonfmu's library when it unloads the FMU
     * (runs before the shim's exit handler when the host unloads the shim:
     * then pythonfmu's own teardown is left alone) */
    shim_unloading = 1;
    if (inner_handle) {
        dlclose(inner_handle);
        inner_handle = NULL;
        inner_loaded = 0;
    }
}

/* ------------------------------------------------------------------ instances */

typedef struct {
    fmi2Component inner;
    char *name;           /* instance name, for the shim's own messages */
    unsigned long long guid_hash;
    fmi2CallbackFunctions callbacks; /* given to the inner FMU: logger and env replaced */
    fmi2CallbackLogger host_logger;
    fmi2ComponentEnvironment host_env;
    int host_logging_on;  /* the host's loggingOn / fmi2SetDebugLogging choice */
    size_t n_categories;  /* 0: all categories */
    char **categories;
    volatile int error_logged;
} Shim;

static void free_categories(Shim *s) {
    for (size_t i = 0; i < s->n_categories; i++) free(s->categories[i]);
    free(s->categories);
    s->categories = NULL;
    s->n_categories = 0;
}

/* pythonfmu drops every message unless debug logging is on, so the inner FMU
 * always logs everything and the shim filters: warnings, errors and fatal
 * messages always reach the host; others only as the host asked. */
static int host_wants(const Shim *s, fmi2Status status, fmi2String category) {
    if (status >= fmi2Warning && status != fmi2Pending) return 1;
    if (!s->host_logging_on) return 0;
    if (s->n_categories == 0) return 1;
    for (size_t i = 0; i < s->n_categories; i++)
        if (category && strcmp(category, s->categories[i]) == 0) return 1;
    return 0;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instanceName, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = (Shim *)env;
    if (!s) return;
    if (status == fmi2Error) s->error_logged = 1;
    if (!s->host_logger || !message || !host_wants(s, status, category)) return;

    char small[1024];
    char *text = small;
    va_list ap;
    va_start(ap, message);
    int n = vsnprintf(small, sizeof small, message, ap);
    va_end(ap);
    if (n < 0) {
        text = (char *)message; /* cannot format: pass the raw text */
        n = (int)strlen(message);
    } else if ((size_t)n >= sizeof small) {
        text = (char *)malloc((size_t)n + 1);
        if (!text) return;
        va_start(ap, message);
        vsnprintf(text, (size_t)n + 1, message, ap);
        va_end(ap);
    }
    size_t pct = 0;
    for (int i = 0; i < n; i++) pct += text[i] == '%';
    char *escaped = (char *)malloc((size_t)n + pct + 1);
    if (escaped) {
        char *o = escaped;
        for (int i = 0; i < n; i++) {
            *o++ = text[i];
            if (text[i] == '%') *o++ = '%';
        }
        *o = '\0';
        s->host_logger(s->host_env, instanceName, status, category, escaped);
        free(escaped);
    }
    if (text != small && text != message) free(text);
}

/* a message of the shim itself (no '%' in msg: hosts may treat it as a format) */
static void shim_log(Shim *s, fmi2Status status, const char *msg) {
    if (status == fmi2Error) s->error_logged = 1;
    if (s->host_logger) s->host_logger(s->host_env, s->name ? s->name : "", status, "logStatusError", msg);
}

/* ------------------------------------------------------------------ serialized states */

#define STATE_MAGIC "QFMUST01"
#define STATE_HEADER 32

static unsigned long long fnv1a(const unsigned char *p, size_t n) {
    unsigned long long h = 1469598103934665603ULL;
    for (size_t i = 0; i < n; i++) {
        h ^= p[i];
        h *= 1099511628211ULL;
    }
    return h;
}

static void put_u64(unsigned char *p, unsigned long long v) {
    for (int i = 0; i < 8; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static unsigned long long get_u64(const unsigned char *p) {
    unsigned long long v = 0;
    for (int i = 0; i < 8; i++) v |= (unsigned long long)p[i] << (8 * i);
    return v;
}

/* NULL if the bytes are a state of this FMU, else why not */
static const char *state_problem(const Shim *s, const unsigned char *b, size_t size) {
    if (!b) return "no bytes (NULL)";
    if (size < STATE_HEADER) return "too short for a serialized state of this FMU";
    if (memcmp(b, STATE_MAGIC, 8) != 0) return "not a serialized FMU state (no QFMUST01 header)";
    if (get_u64(b + 8) != s->guid_hash) return "a serialized state of another FMU (GUID differs)";
    if (get_u64(b + 16) != (unsigned long long)(size - STATE_HEADER)) return "truncated or padded (length differs)";
    if (get_u64(b + 24) != fnv1a(b + STATE_HEADER, size - STATE_HEADER)) return "corrupted (checksum differs)";
    return NULL;
}

static fmi2Status shim_status(Shim *s, fmi2Status st) {
    if (s->error_logged && (st == fmi2OK || st == fmi2Warning || st == fmi2Discard)) return fmi2Error;
    return st;
}

#define SHIM(c) Shim *s = (Shim *)(c); if (!s) return fmi2Error; s->error_logged = 0
#define CALL(expr) return shim_status(s, inner.expr)

/* ------------------------------------------------------------------ exported API */

EXPORT const char *fmi2GetTypesPlatform(void) {
    return load_inner() > 0 ? inner.GetTypesPlatform() : "default";
}

EXPORT const char *fmi2GetVersion(void) {
    return load_inner() > 0 ? inner.GetVersion() : "2.0";
}

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                     fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (load_inner() < 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s",
                              inner_error);
        return NULL;
    }
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    if (functions) {
        s->callbacks = *functions;
        s->host_logger = functions->logger;
        s->host_env = functions->componentEnvironment;
    }
    s->callbacks.logger = shim_logger;
    s->callbacks.componentEnvironment = s;
    s->name = strdup(instanceName ? instanceName : "");
    s->guid_hash = fnv1a((const unsigned char *)(fmuGUID ? fmuGUID : ""), fmuGUID ? strlen(fmuGUID) : 0);
    s->host_logging_on = loggingOn ? 1 : 0;
    s->inner = inner.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->callbacks, visible,
                                 1 /* see host_wants */);
    if (!s->inner) {
        free(s->name);
        free(s);
        return NULL;
    }
    return s;
}

EXPORT void fmi2FreeInstance(fmi2Component c) {
    Shim *s = (Shim *)c;
    if (!s) return;
    inner.FreeInstance(s->inner);
    free_categories(s);
    free(s->name);
    free(s);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    SHIM(c);
    free_categories(s);
    s->host_logging_on = on ? 1 : 0;
    if (on && n > 0 && cats) {
        s->categories = (char **)calloc(n, sizeof(char *));
        if (!s->categories) return fmi2Error;
        for (size_t i = 0; i < n; i++)
            if (cats[i] && (s->categories[s->n_categories] = strdup(cats[i]))) s->n_categories++;
    }
    CALL(SetDebugLogging(s->inner, 1, 0, NULL));
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                                      fmi2Boolean stopDef, fmi2Real stop) {
    SHIM(c); CALL(SetupExperiment(s->inner, tolDef, tol, start, stopDef, stop));
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { SHIM(c); CALL(EnterInitializationMode(s->inner)); }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { SHIM(c); CALL(ExitInitializationMode(s->inner)); }
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { SHIM(c); CALL(Terminate(s->inner)); }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { SHIM(c); CALL(Reset(s->inner)); }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    SHIM(c); CALL(GetReal(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    SHIM(c); CALL(GetInteger(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    SHIM(c); CALL(GetBoolean(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    SHIM(c); CALL(GetString(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    SHIM(c); CALL(SetReal(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    SHIM(c); CALL(SetInteger(s->inner, vr, n, v));
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    SHIM(c); CALL(SetBoolean(s->inner, vr, n, v));
}
/* 1 if p is NUL-terminated valid UTF-8 (no overlongs, no surrogates, <= U+10FFFF) */
static int valid_utf8(const unsigned char *p) {
    while (*p) {
        unsigned c = *p++;
        int more;
        unsigned min, cp;
        if (c < 0x80) continue;
        if ((c & 0xE0) == 0xC0) { more = 1; min = 0x80; cp = c & 0x1F; }
        else if ((c & 0xF0) == 0xE0) { more = 2; min = 0x800; cp = c & 0x0F; }
        else if ((c & 0xF8) == 0xF0) { more = 3; min = 0x10000; cp = c & 0x07; }
        else return 0;
        while (more--) {
            if ((*p & 0xC0) != 0x80) return 0;
            cp = (cp << 6) | (*p++ & 0x3F);
        }
        if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
    }
    return 1;
}

/* pythonfmu makes a Python str of each value in C++: invalid UTF-8 there is fmi2Fatal */
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    SHIM(c);
    for (size_t i = 0; i < n; i++) {
        if (!v || !v[i] || !valid_utf8((const unsigned char *)v[i])) {
            char msg[160];
            snprintf(msg, sizeof msg, "fmi2SetString: value %lu (value reference %u) is %s", (unsigned long)i,
                     vr ? vr[i] : 0u, (!v || !v[i]) ? "NULL" : "not valid UTF-8");
            shim_log(s, fmi2Error, msg);
            return fmi2Error;
        }
    }
    CALL(SetString(s->inner, vr, n, v));
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *st) { SHIM(c); CALL(GetFMUstate(s->inner, st)); }
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { SHIM(c); CALL(SetFMUstate(s->inner, st)); }
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *st) { SHIM(c); CALL(FreeFMUstate(s->inner, st)); }
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t *size) {
    SHIM(c);
    if (!size) {
        shim_log(s, fmi2Error, "fmi2SerializedFMUstateSize: size is NULL");
        return fmi2Error;
    }
    fmi2Status r = shim_status(s, inner.SerializedFMUstateSize(s->inner, st, size));
    if (r <= fmi2Warning) *size += STATE_HEADER;
    return r;
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte bytes[], size_t size) {
    SHIM(c);
    if (!bytes || size < STATE_HEADER) {
        shim_log(s, fmi2Error, "fmi2SerializeFMUstate: buffer smaller than fmi2SerializedFMUstateSize");
        return fmi2Error;
    }
    unsigned char *b = (unsigned char *)bytes;
    fmi2Status r = shim_status(s, inner.SerializeFMUstate(s->inner, st, bytes + STATE_HEADER, size - STATE_HEADER));
    if (r > fmi2Warning) return r;
    memcpy(b, STATE_MAGIC, 8);
    put_u64(b + 8, s->guid_hash);
    put_u64(b + 16, (unsigned long long)(size - STATE_HEADER));
    put_u64(b + 24, fnv1a(b + STATE_HEADER, size - STATE_HEADER));
    return r;
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *st) {
    SHIM(c);
    const char *why = state_problem(s, (const unsigned char *)bytes, size);
    if (why || !st) {
        char msg[200];
        snprintf(msg, sizeof msg, "fmi2DeSerializeFMUstate: refused %lu bytes: %s", (unsigned long)size,
                 why ? why : "FMUstate pointer is NULL");
        shim_log(s, fmi2Error, msg);
        return fmi2Error;
    }
    fmi2Status r = shim_status(s, inner.DeSerializeFMUstate(s->inner, bytes + STATE_HEADER, size - STATE_HEADER, st));
    return r;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vu[], size_t nu,
                                               const fmi2ValueReference vk[], size_t nk, const fmi2Real dvk[],
                                               fmi2Real dvu[]) {
    SHIM(c); CALL(GetDirectionalDerivative(s->inner, vu, nu, vk, nk, dvk, dvu));
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[]) {
    SHIM(c); CALL(SetRealInputDerivatives(s->inner, vr, n, order, v));
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[]) {
    SHIM(c); CALL(GetRealOutputDerivatives(s->inner, vr, n, order, v));
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    SHIM(c); CALL(DoStep(s->inner, t, h, noSetPrior));
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { SHIM(c); CALL(CancelStep(s->inner)); }

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    SHIM(c); CALL(GetStatus(s->inner, k, v));
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    SHIM(c); CALL(GetRealStatus(s->inner, k, v));
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    SHIM(c); CALL(GetIntegerStatus(s->inner, k, v));
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    SHIM(c); CALL(GetBooleanStatus(s->inner, k, v));
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    SHIM(c); CALL(GetStringStatus(s->inner, k, v));
}
