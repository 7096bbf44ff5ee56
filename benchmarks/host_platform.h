/* host_platform.h - what the two C hosts (fmi2_host.c, fmi3_host.c) need of the platform:
 * loading a shared library (dlopen / LoadLibraryExA), finding its functions, a monotonic
 * clock and binary stdout on Windows (lines end in \n as on Linux). Header only: each host
 * includes it once, after <windows.h> or <dlfcn.h> (chosen by the host with _WIN32). */
#ifndef HOST_PLATFORM_H
#define HOST_PLATFORM_H

#ifdef _WIN32
typedef HMODULE lib_t;
static lib_t lib_open(const char *path) {
    char p[2048];
    snprintf(p, sizeof p, "%s", path);
    for (char *c = p; *c; c++) if (*c == '/') *c = '\\';  /* LoadLibrary wants backslashes */
    /* the DLL's own folder first for the DLLs it depends on (FMI 2.0 section 2.1) */
    return LoadLibraryExA(p, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
}
static void *lib_sym(lib_t lib, const char *fn) {
    FARPROC f = GetProcAddress(lib, fn);
    void *p;
    memcpy(&p, &f, sizeof p);  /* function pointer -> void * without a cast warning */
    return p;
}
static void lib_close(lib_t lib) { FreeLibrary(lib); }
static const char *lib_error(void) {
    static char msg[512];
    DWORD e = GetLastError();
    int n = snprintf(msg, sizeof msg, "error %lu: ", (unsigned long)e);
    FormatMessageA(FORMAT_MESSAGE_FROM_SYSTEM | FORMAT_MESSAGE_IGNORE_INSERTS, NULL, e, 0, msg + n,
                   (DWORD)(sizeof msg - (size_t)n), NULL);
    msg[strcspn(msg, "\r\n")] = '\0';
    return msg;
}
static double now(void) {
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
static void platform_init(void) { _setmode(_fileno(stdout), _O_BINARY); }
#else
typedef void *lib_t;
static lib_t lib_open(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *lib_sym(lib_t lib, const char *fn) { return dlsym(lib, fn); }
static void lib_close(lib_t lib) { dlclose(lib); }
static const char *lib_error(void) { const char *e = dlerror(); return e ? e : "unknown error"; }
static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
static void platform_init(void) {}
#endif

#endif
