/*
 * The torchrl-hvac RC building as an FMI 2.0 co-simulation FMU.
 *
 * Each zone has two thermal nodes, the zone air and the envelope mass; heat flows through
 * windows (air <-> outdoors), opaque envelope (mass <-> outdoors), interior surfaces
 * (air <-> mass), partitions (air <-> air of adjacent zones), the fan coil
 * (m_flow * c_p * (T_supply - T_air)) and the solar and internal gains, split between air and
 * mass. The network is linear with inputs held over a communication step, so doStep solves it
 * exactly (zero-order hold) with one matrix exponential of the augmented system
 * [x; w; integral of x], recomputed only when the airflow or the step size change.
 * This is the same discretisation as torchrl_hvac.envs.rc.RCNetwork; the number of zones and
 * the air heat capacity come from the generated model_config.h, every thermal parameter from
 * the start values in modelDescription.xml, both written from the Python parameters.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_config.h"

#define N N_ZONES
#define S (2 * N)         /* states: air nodes, then mass nodes */
#define P (2 + 2 * N)     /* inputs w: T_out, T_supply, q_air(N), q_mass(N) */
#define D (2 * S + P)     /* augmented system [x; w; integral x] */

/* Value references; torchrl_hvac/envs/fmu_export.py writes the same layout. */
#define VR_T_OUT 0
#define VR_T_SUPPLY 1
#define VR_COP 2
#define VR_FAN_POWER 3
#define VR_SOLAR_TO_AIR 4
#define VR_INTERNAL_TO_AIR 5
#define VR_P_ELECTRIC 6
#define ZONE_BASE 16
#define ZONE_STRIDE 16
#define Z_C_AIR 0
#define Z_C_MASS 1
#define Z_G_AIR_MASS 2
#define Z_G_ENVELOPE 3
#define Z_G_WINDOW 4
#define Z_T_START_AIR 5
#define Z_T_START_MASS 6
#define Z_M_FLOW 7
#define Z_Q_SOLAR 8
#define Z_Q_INTERNAL 9
#define Z_T_AIR 10
#define Z_T_MASS 11
#define Z_Q_COOLING 12
#define ZVR(i, field) (ZONE_BASE + ZONE_STRIDE * (i) + (field))
#define ADJ_BASE (ZONE_BASE + ZONE_STRIDE * N)
#define ADJ(i, j) (ADJ_BASE + N * (i) + (j))
#define N_VARS (ADJ_BASE + N * N)

typedef enum { INSTANTIATED, INITIALIZING, STEPPING, TERMINATED } Phase;

typedef struct {
    fmi2CallbackFunctions callbacks;
    char name[128];
    Phase phase;
    double r[N_VARS];
    double x[S];
    double time;
    /* cache of the discretisation for (m_flow, h) */
    int cached;
    double cached_m[N];
    double cached_h;
    double end[S][S + P];     /* x_end = end * [x; w] */
    double mean[N][S + P];    /* mean air temperature over the step = mean * [x; w] */
} Model;

static void log_error(Model *m, const char *message) {
    if (m->callbacks.logger) {
        m->callbacks.logger(m->callbacks.componentEnvironment, m->name, fmi2Error, "error",
                            "%s", message);
    }
}

static void matmul(const double *a, const double *b, double *out) {
    for (int i = 0; i < D; i++) {
        for (int j = 0; j < D; j++) {
            double sum = 0.0;
            for (int k = 0; k < D; k++) sum += a[i * D + k] * b[k * D + j];
            out[i * D + j] = sum;
        }
    }
}

/* exp(a) by scaling and squaring with a Taylor series, in place. */
static void expm(double *a) {
    static const int max_terms = 30;
    double norm = 0.0;
    for (int j = 0; j < D; j++) {
        double column = 0.0;
        for (int i = 0; i < D; i++) column += fabs(a[i * D + j]);
        if (column > norm) norm = column;
    }
    int squarings = norm > 0.5 ? (int)ceil(log2(norm / 0.5)) : 0;
    double scale = ldexp(1.0, -squarings);
    double *term = malloc(sizeof(double) * D * D);
    double *next = malloc(sizeof(double) * D * D);
    double *sum = malloc(sizeof(double) * D * D);
    for (int i = 0; i < D * D; i++) {
        a[i] *= scale;
        term[i] = (i / D == i % D) ? 1.0 : 0.0;
        sum[i] = term[i];
    }
    for (int k = 1; k <= max_terms; k++) {
        matmul(term, a, next);
        double largest = 0.0;
        for (int i = 0; i < D * D; i++) {
            term[i] = next[i] / k;
            sum[i] += term[i];
            if (fabs(term[i]) > largest) largest = fabs(term[i]);
        }
        if (largest < 1e-20) break;
    }
    for (int s = 0; s < squarings; s++) {
        matmul(sum, sum, next);
        memcpy(sum, next, sizeof(double) * D * D);
    }
    memcpy(a, sum, sizeof(double) * D * D);
    free(term);
    free(next);
    free(sum);
}

static void discretise(Model *m, double h) {
    double k[S][S] = {{0}};
    double b[S][P] = {{0}};
    double c[S];
    for (int i = 0; i < N; i++) {
        int air = i, mass = N + i;
        double g = m->r[ZVR(i, Z_G_AIR_MASS)];
        k[air][air] -= g; k[mass][mass] -= g; k[air][mass] += g; k[mass][air] += g;
        double fan = m->r[ZVR(i, Z_M_FLOW)] * AIR_HEAT_CAPACITY_J_PER_KG_K;
        k[air][air] -= m->r[ZVR(i, Z_G_WINDOW)] + fan;
        b[air][0] += m->r[ZVR(i, Z_G_WINDOW)];
        b[air][1] += fan;
        b[air][2 + i] = 1.0;
        k[mass][mass] -= m->r[ZVR(i, Z_G_ENVELOPE)];
        b[mass][0] += m->r[ZVR(i, Z_G_ENVELOPE)];
        b[mass][2 + N + i] = 1.0;
        c[air] = m->r[ZVR(i, Z_C_AIR)];
        c[mass] = m->r[ZVR(i, Z_C_MASS)];
    }
    for (int i = 0; i < N; i++) {
        for (int j = i + 1; j < N; j++) {
            double g = m->r[ADJ(i, j)];
            k[i][i] -= g; k[j][j] -= g; k[i][j] += g; k[j][i] += g;
        }
    }
    double *a = calloc(D * D, sizeof(double));
    for (int i = 0; i < S; i++) {
        for (int j = 0; j < S; j++) a[i * D + j] = k[i][j] / c[i] * h;
        for (int j = 0; j < P; j++) a[i * D + S + j] = b[i][j] / c[i] * h;
        a[(S + P + i) * D + i] = h;
    }
    expm(a);
    for (int i = 0; i < S; i++)
        for (int j = 0; j < S + P; j++) m->end[i][j] = a[i * D + j];
    for (int i = 0; i < N; i++)
        for (int j = 0; j < S + P; j++) m->mean[i][j] = a[(S + P + i) * D + j] / h;
    free(a);
    for (int i = 0; i < N; i++) m->cached_m[i] = m->r[ZVR(i, Z_M_FLOW)];
    m->cached_h = h;
    m->cached = 1;
}

static int cache_valid(const Model *m, double h) {
    if (!m->cached || m->cached_h != h) return 0;
    for (int i = 0; i < N; i++)
        if (m->cached_m[i] != m->r[ZVR(i, Z_M_FLOW)]) return 0;
    return 1;
}

static void publish(Model *m) {
    for (int i = 0; i < N; i++) {
        m->r[ZVR(i, Z_T_AIR)] = m->x[i];
        m->r[ZVR(i, Z_T_MASS)] = m->x[N + i];
    }
}

static int is_input(fmi2ValueReference vr) {
    if (vr == VR_T_OUT || vr == VR_T_SUPPLY) return 1;
    if (vr >= ZONE_BASE && vr < ADJ_BASE) {
        int field = (vr - ZONE_BASE) % ZONE_STRIDE;
        return field == Z_M_FLOW || field == Z_Q_SOLAR || field == Z_Q_INTERNAL;
    }
    return 0;
}

static int is_output(fmi2ValueReference vr) {
    if (vr == VR_P_ELECTRIC) return 1;
    if (vr >= ZONE_BASE && vr < ADJ_BASE) {
        int field = (vr - ZONE_BASE) % ZONE_STRIDE;
        return field == Z_T_AIR || field == Z_T_MASS || field == Z_Q_COOLING;
    }
    return 0;
}

static void set_defaults(Model *m) {
    memset(m->r, 0, sizeof(m->r));
    for (int i = 0; i < N_VARS; i++) m->r[i] = rc_default_start[i];
    m->cached = 0;
    m->time = 0.0;
}

/* ---------------------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *callbacks,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    if (!guid || strcmp(guid, RC_GUID) != 0) {
        if (callbacks && callbacks->logger)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "error",
                              "GUID %s does not match the model's %s", guid ? guid : "(null)",
                              RC_GUID);
        return NULL;
    }
    Model *m = calloc(1, sizeof(Model));
    if (!m) return NULL;
    if (callbacks) m->callbacks = *callbacks;
    snprintf(m->name, sizeof(m->name), "%s", name ? name : "rc_building");
    set_defaults(m);
    m->phase = INSTANTIATED;
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)tol_defined; (void)tol; (void)stop_defined; (void)stop;
    ((Model *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Model *)c)->phase = INITIALIZING;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = c;
    for (int i = 0; i < N; i++) {
        m->x[i] = m->r[ZVR(i, Z_T_START_AIR)];
        m->x[N + i] = m->r[ZVR(i, Z_T_START_MASS)];
        m->r[ZVR(i, Z_Q_COOLING)] = 0.0;
    }
    m->r[VR_P_ELECTRIC] = 0.0;
    publish(m);
    m->cached = 0;
    m->phase = STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Model *)c)->phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Model *m = c;
    set_defaults(m);
    m->phase = INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARS) {
            log_error(m, "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
        value[i] = m->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Model *m = c;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_VARS || is_output(vr[i])) {
            log_error(m, "fmi2SetReal: not an input or parameter");
            return fmi2Error;
        }
        if (m->phase == STEPPING && !is_input(vr[i])) {
            log_error(m, "fmi2SetReal: parameters are fixed after initialisation");
            return fmi2Error;
        }
        m->r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior) {
    (void)no_prior;
    Model *m = c;
    if (m->phase != STEPPING) {
        log_error(m, "fmi2DoStep: the model is not initialised");
        return fmi2Error;
    }
    if (!(h > 0)) {
        log_error(m, "fmi2DoStep: the communication step must be > 0");
        return fmi2Error;
    }
    if (!cache_valid(m, h)) discretise(m, h);
    double z[S + P];
    double fs = m->r[VR_SOLAR_TO_AIR], fi = m->r[VR_INTERNAL_TO_AIR];
    memcpy(z, m->x, sizeof(double) * S);
    z[S] = m->r[VR_T_OUT];
    z[S + 1] = m->r[VR_T_SUPPLY];
    for (int i = 0; i < N; i++) {
        double solar = m->r[ZVR(i, Z_Q_SOLAR)], internal = m->r[ZVR(i, Z_Q_INTERNAL)];
        z[S + 2 + i] = fs * solar + fi * internal;
        z[S + 2 + N + i] = (1.0 - fs) * solar + (1.0 - fi) * internal;
    }
    double electric = 0.0;
    for (int i = 0; i < N; i++) {
        double mean = 0.0;
        for (int j = 0; j < S + P; j++) mean += m->mean[i][j] * z[j];
        double flow = m->r[ZVR(i, Z_M_FLOW)];
        double cooling = flow * AIR_HEAT_CAPACITY_J_PER_KG_K * (mean - z[S + 1]);
        m->r[ZVR(i, Z_Q_COOLING)] = cooling;
        electric += (cooling > 0 ? cooling : 0.0) / m->r[VR_COP] + m->r[VR_FAN_POWER] * flow;
    }
    for (int i = 0; i < S; i++) {
        double sum = 0.0;
        for (int j = 0; j < S + P; j++) sum += m->end[i][j] * z[j];
        m->x[i] = sum;
    }
    m->r[VR_P_ELECTRIC] = electric;
    publish(m);
    m->time = t + h;
    return fmi2OK;
}

/* ---- the rest of the FMI 2.0 API: not supported by this model ------------------------- */

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    (void)c; (void)vr; (void)v;
    return n == 0 ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n;
    return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n;
    return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)b; (void)n; (void)s;
    return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)v;
    return fmi2Error;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    (void)c; (void)k; (void)v;
    return fmi2Discard;
}
