/* The compiled hot loop of the master (cosim/executor.py builds and loads it).
 *
 * Runs the plain fixed-step plan of cosim/schemes.py (Schemes.executor_plan): per
 * macro step every operation in plan order, then the NaN test of the buffer,
 * (multi-rate: an operation of a component with step multiple m > 1 runs as in
 * Schemes._attempt: its puts and its doStep, by m * h, when k % m == 0, its gets
 * when (k + 1) % m == 0),
 * k += 1, the time of the new communication point in buf[0] and the buffer copied
 * into the rows.  The float expressions are those of the Python loop
 * (t = t0 + k * h with k converted to double; compiled with -ffp-contract=off so
 * no fused multiply-add changes a bit), and the FMU functions are called with the
 * same arguments in the same order, so the rows are the same bit for bit.
 *
 * It hands back to Python (cosim_execute returns an EXEC_* code) wherever the
 * Python loop does more than call and copy: a status above fmi2Warning, an FMI 3.0
 * terminateSimulation request, a NaN in the buffer, a full rows array, and at the
 * end of the requested steps.  Python does there exactly what its own loop does,
 * then calls again (resuming in the middle of a step at run->op if needed).
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

/* operation kinds (cosim/executor.py: OP_DO, OP_GET_REAL, OP_PUT_REAL) */
enum { OP_DO = 0, OP_GET_REAL = 1, OP_PUT_REAL = 2 };

/* return codes (cosim/executor.py: the EXEC_* constants) */
enum {
    EXEC_DONE = 0,   /* k == k_end, or the step after a termination request is recorded */
    EXEC_FULL = 1,   /* the rows array is full: grow it and call again (run->op = n_ops) */
    EXEC_STATUS = 2, /* op run->op returned run->status > fmi2Warning */
    EXEC_TERM = 3,   /* fmi3DoStep of op run->op set terminateSimulation (its status in run->status) */
    EXEC_NAN = 4     /* the plan of step k is done and the buffer holds a NaN */
};

typedef struct {
    int32_t kind;           /* OP_* */
    int32_t fmi3;           /* 0: FMI 2.0 function, 1: FMI 3.0 */
    void *function;         /* fmi2DoStep / fmi2GetReal / fmi2SetReal or their FMI 3.0 twins */
    void *instance;         /* fmi2Component / fmi3Instance */
    const uint32_t *vr;     /* value references (GET/PUT) */
    size_t n;               /* number of values */
    double *values;         /* GET: the buffer slots; PUT: the input array the set call reads */
    const intptr_t *idx;    /* PUT: the buffer slots gathered into values */
    int64_t multiple;       /* the component's step multiple m (1: every macro step) */
} cosim_op;

typedef struct {
    double *buf;            /* the shared buffer (slot 0: time), also the recorded row */
    int64_t n_buf;
    double *rows;           /* C-contiguous (capacity, n_buf) */
    int64_t capacity;
    int64_t n_rows;         /* in/out */
    double t0, h;
    int64_t k;              /* in/out: macro steps taken (the step in progress) */
    int64_t k_end;          /* return when k reaches it */
    int32_t op;             /* in: first op of step k to run (0: the whole step); out: the op that returned */
    int32_t status;         /* out: the FMI status of op */
    int32_t stop_after_step; /* in: return once step k is recorded (a termination request is pending) */
    int32_t no_set_prior;   /* noSetFMUStatePriorToCurrentPoint */
} cosim_run;

/* One operation of the plan at time t; *term: fmi3DoStep set terminateSimulation. */
static int call_op(const cosim_op *o, const double *buf, double t, double h, int no_set_prior, bool *term) {
    switch (o->kind) {
    case OP_PUT_REAL: {
        double *v = o->values;
        const intptr_t *idx = o->idx;
        for (size_t j = 0; j < o->n; j++) v[j] = buf[idx[j]];
        if (o->fmi3)
            return ((fmi3SetFloat64TYPE *)o->function)(o->instance, o->vr, o->n, v, o->n);
        return ((fmi2SetRealTYPE *)o->function)(o->instance, o->vr, o->n, v);
    }
    case OP_GET_REAL:
        if (o->fmi3)
            return ((fmi3GetFloat64TYPE *)o->function)(o->instance, o->vr, o->n, o->values, o->n);
        return ((fmi2GetRealTYPE *)o->function)(o->instance, o->vr, o->n, o->values);
    default: /* OP_DO */
        if (o->fmi3) {
            /* the out arguments as cosim.instances._fmi3_do_step has them: an FMU that does
               not write terminateSimulation asks nothing; earlyReturn is not allowed (the
               instance was made with earlyReturnAllowed = false) and, as in Python, ignored */
            fmi3Boolean event = false, terminate = false, early = false;
            fmi3Float64 last = 0.0;
            int st = ((fmi3DoStepTYPE *)o->function)(o->instance, t, h, no_set_prior != 0, &event, &terminate,
                                                    &early, &last);
            *term = terminate;
            return st;
        }
        return ((fmi2DoStepTYPE *)o->function)(o->instance, t, h, no_set_prior);
    }
}

/* Run macro steps from step run->k, op run->op, until run->k == run->k_end or an event
   Python must handle (the EXEC_* codes above). */
EXPORT int cosim_execute(const cosim_op *ops, int32_t n_ops, cosim_run *run) {
    double *buf = run->buf;
    const int64_t n_buf = run->n_buf;
    const double t0 = run->t0, h = run->h;
    const int no_set_prior = run->no_set_prior;
    int32_t first = run->op;
    while (run->k < run->k_end) {
        const int64_t k = run->k;
        const double t = t0 + (double)k * h;
        for (int32_t i = first; i < n_ops; i++) {
            const cosim_op *o = &ops[i];
            const int64_t m = o->multiple;
            double hi = h;
            if (m != 1) { /* multi-rate, as Schemes._attempt: put and step at k % m == 0, get at (k + 1) % m == 0 */
                if (o->kind == OP_GET_REAL ? (k + 1) % m != 0 : k % m != 0) continue;
                hi = (double)m * h;
            }
            bool term = false;
            int st = call_op(o, buf, t, hi, no_set_prior, &term);
            if (term) {
                run->op = i;
                run->status = st;
                return EXEC_TERM;
            }
            if (st > fmi2Warning) {
                run->op = i;
                run->status = st;
                return EXEC_STATUS;
            }
        }
        first = 0;
        /* one NaN test per macro step, as in Python: a NaN value makes the sum NaN; a NaN sum
           without one (+inf meeting -inf) hands back too, and Python finds no NaN and goes on */
        double s = 0.0;
        for (int64_t j = 0; j < n_buf; j++) s += buf[j];
        if (s != s) {
            run->op = n_ops;
            return EXEC_NAN;
        }
        if (run->n_rows == run->capacity) { /* resumed at op n_ops: the NaN test again, then the record */
            run->op = n_ops;
            return EXEC_FULL;
        }
        run->k += 1;
        buf[0] = t0 + (double)run->k * h;
        memcpy(run->rows + run->n_rows * n_buf, buf, (size_t)n_buf * sizeof(double));
        run->n_rows += 1;
        run->op = 0;
        if (run->stop_after_step) return EXEC_DONE;
    }
    run->op = 0;
    return EXEC_DONE;
}
