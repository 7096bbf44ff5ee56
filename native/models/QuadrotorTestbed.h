/* QuadrotorTestbed - native twin of plant_model/testbed.py (TestbedPlant) and its shell
 * fmu_sources/QuadrotorTestbed.py: the truth model of the Wu et al. 2013 3-DOF testbed. */
#ifndef QF_QUADROTORTESTBED_H
#define QF_QUADROTORTESTBED_H
#include "qfmu.h"
#include "prng.h"

/* tb_params: plant_model.params.TestbedParams field by field (same names, same units; thrust_law the
 * index of its value, TB_THRUST_LAW_QUADRATIC or _LINEAR), with its defaults and checks: generated
 * from params.py by the native build (fmu_support/native_codegen.py) into sources/ */
#include "QuadrotorTestbed_params.h"

/* plant_model.testbed._Derived */
typedef struct {
    double ct, ctb;
    int quadratic;
    double rev;
    double i00, i01, i02, i11, i12, i22;
    double Jxx, Jyy, Jzz, Jxy, Jxz, Jyz;
    double mgx, mgy, mgz;
    double stops[3][2];         /* (lo, hi) rad for pitch, roll, yaw */
    double inv_tau;
    double minv[3][3];          /* inverse inertia in axis order (pitch, roll, yaw) */
} tb_derived;

typedef struct {
    /* FMU variables (names as in the pythonfmu twin) */
    double Vf, Vr, Vl, Vb;
    double dVf, dVr, dVl, dVb;
    double pitch, roll, yaw;
    double pitch_true, roll_true, yaw_true;
    double stop_contact;
    int seed;
    double pitch0, roll0, yaw0;
    double noise_std, quantization, turbulence_rms, Vmax;
    char params_json[QF_STRING_MAX];
    /* the core (TestbedPlant) */
    int initialized;
    tb_params p;
    tb_derived d;
    double x[10];               /* theta, phi, psi, rates, F_f, F_r, F_l, F_b */
    double turb[4];
    double t;                   /* the plant's own clock (start time + sum of h) */
    double y_meas[3];
    qf_prng rng_sensor;         /* prng purpose 1 */
    qf_prng rng_turbulence;     /* prng purpose 2 */
    int mode[3];                /* resting modes of pitch, roll, yaw: -1 lower stop, +1 upper, 0 free */
    int contact;                /* CS: an axis hit or rested on a stop during the last step */
    long long events;           /* stop impacts so far */
    double noise[3];            /* held sensor noise sample [deg], added to the true angles */
    /* Model Exchange (DESIGN section 11; the ME variables are in fmu_support/me_variables.py) */
    double noise_period;        /* FMU parameter: period of the noise grid (time events) */
    double dx[10];              /* der(x) */
    double z[6];                /* event indicators: lower, upper stop of pitch, roll, yaw */
    double t_start;             /* the noise grid is t_start + k noise_period */
    long long grid_k;           /* index of the last grid point whose noise was drawn */
} ModelData;

/* For tests and tools: params from a params_json text and the FMU parameters (0, or -1 with the
 * Python flavour's message in err); tb_params_default (QuadrotorTestbed_params.h): the defaults. */
int tb_params_build(const ModelData *m, tb_params *p, char *err, size_t errlen);

#endif
