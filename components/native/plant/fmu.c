/*
 * FMI 2.0 co-simulation interface of the native FlexibleLinkPlant.
 *
 * Its variables come from plant_vars.h, which the build generates from the
 * Python facade's modelDescription (components/fmi/build.py,
 * build_native_plant): names, value references, types, causalities and start
 * values are the Python plant's by construction.  The behaviour at the
 * interface is the Python FMU's as seen through our loader: an error is
 * logged and returned as fmi2Error, and the instance then refuses to step
 * (fmi2Error) until fmi2Reset, while fmi2Get*, fmi2Terminate and
 * fmi2FreeInstance keep working.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"
#include "plant_vars.h"

typedef struct {
    double r[NV];
    int iv[NV];
    int failed;
    int have_model;
    PmState s;
} Values; /* everything an FMU state holds */

typedef struct {
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    Values v;
    PmModel m;
    double last_time;
} Instance;

#define STATE_MAGIC 0x534c464d4e503031ULL /* "SLFMNP01" */

typedef struct {
    uint64_t magic;
    uint64_t size;
    Values v;
} Serialized;

static void logf_(Instance *in, fmi2Status st, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (in->logger) {
        /* hosts such as fmpy show the format verbatim: pass the text, '%' doubled */
        char esc[2 * sizeof msg + 1], *q = esc;
        for (const char *p = msg; *p; p++) {
            *q++ = *p;
            if (*p == '%') *q++ = '%';
        }
        *q = '\0';
        in->logger(in->env, in->name, st, st >= fmi2Error ? "logStatusError" : "logAll", esc);
    } else {
        fprintf(stderr, "%s: %s\n", in->name, msg);
    }
}

static fmi2Status fail(Instance *in, const char *where, const char *why)
{
    in->v.failed = 1;
    logf_(in, fmi2Error, "FlexibleLinkPlant '%s' %s: %s", in->name, where, why);
    return fmi2Error;
}

static void defaults(Instance *in)
{
    if (in->v.have_model) pm_free(&in->m);
    memset(&in->v, 0, sizeof in->v);
    for (int i = 0; i < NV; i++) {
        if (VAR_TYPE[i] == 'R') in->v.r[i] = VAR_START[i];
        else in->v.iv[i] = (int)VAR_START[i];
    }
    in->last_time = 0.0;
}

static void publish(Instance *in)
{
    PmModel *m = &in->m;
    double *r = in->v.r;
    r[VR_theta] = pm_theta(m);
    r[VR_dtheta] = pm_dtheta(m);
    r[VR_alpha] = pm_alpha(m);
    r[VR_dalpha] = pm_dalpha(m);
    r[VR_y] = r[VR_theta] + r[VR_alpha];
    r[VR_f_e] = pm_f_e(m);
    r[VR_theta_meas] = m->s.theta_meas;
    r[VR_alpha_meas] = m->s.alpha_meas;
    r[VR_u_applied] = m->s.u_applied;
    r[VR_energy] = pm_energy(m);
}

#define IN ((Instance *)c)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *in = calloc(1, sizeof *in);
    if (!in) return NULL;
    in->name = strdup(instanceName ? instanceName : "");
    in->logger = functions ? functions->logger : NULL;
    in->env = functions ? functions->componentEnvironment : NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        logf_(in, fmi2Error, "FlexibleLinkPlant: %s", fmuType != fmi2CoSimulation
                  ? "only co-simulation is supported" : "GUID does not match this binary's modelDescription");
        free(in->name);
        free(in);
        return NULL;
    }
    defaults(in);
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    if (IN->v.have_model) pm_free(&IN->m);
    free(IN->name);
    free(IN);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{
    return fmi2OK; /* only errors are ever logged, and always */
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    if (IN->v.failed) return fmi2Error;
    IN->last_time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return IN->v.failed ? fmi2Error : fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *in = IN;
    if (in->v.failed) return fmi2Error;
    const double *r = in->v.r;
    const int *iv = in->v.iv;
    PmParams p = {
        .p = {r[VR_l], r[VR_EI], r[VR_rho_A], r[VR_J_h], r[VR_m_p], r[VR_kappa_1], r[VR_kappa_2], r[VR_b_v],
              r[VR_A_f], r[VR_lambda_v], r[VR_xi], r[VR_u_max]},
        .n_modes = iv[VR_n_modes],
        .theta_0 = r[VR_theta_0],
        .env_dir = iv[VR_env_dir],
        .seed = iv[VR_seed],
        .theta_resolution = r[VR_theta_resolution],
        .theta_noise = r[VR_theta_noise],
        .alpha_noise = r[VR_alpha_noise],
        .max_substep = r[VR_max_substep],
    };
    char why[512];
    if (in->v.have_model) pm_free(&in->m);
    in->v.have_model = 0;
    if (pm_init(&in->m, &p, why, sizeof why) != 0) return fail(in, "at fmi2ExitInitializationMode", why);
    in->v.have_model = 1;
    in->v.s = in->m.s;
    publish(in);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    defaults(IN);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *in = IN;
    if (in->v.failed) return fmi2Error;
    char where[64], why[512], rep[64];
    snprintf(where, sizeof where, "at t = %.6g s", t + h);
    if (!in->v.have_model) return fail(in, where, "fmi2DoStep before fmi2ExitInitializationMode");
    for (int i = 0; i < NV; i++)
        if (VAR_CAUS[i] == 'i' && VAR_TYPE[i] == 'R' && !isfinite(in->v.r[i])) {
            pm_repr(in->v.r[i], rep, sizeof rep);
            snprintf(why, sizeof why, "input %s = %s is not finite", VAR_NAME[i], rep);
            return fail(in, where, why);
        }
    in->m.s = in->v.s;
    if (pm_step(&in->m, h, in->v.r[VR_u], in->v.r[VR_env_K_e], in->v.r[VR_env_y_e], why, sizeof why) != 0) {
        in->v.s = in->m.s;
        return fail(in, where, why);
    }
    in->v.s = in->m.s;
    publish(in);
    in->last_time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }

/* ---- variables ---- */
static int bad_vr(Instance *in, fmi2ValueReference vr, char type, const char *call)
{
    if (vr < NV && VAR_TYPE[vr] == type) return 0;
    char why[128];
    snprintf(why, sizeof why, "value reference %u is not a%s variable", (unsigned)vr,
             type == 'R' ? " Real" : type == 'I' ? "n Integer" : " Boolean");
    logf_(in, fmi2Error, "FlexibleLinkPlant '%s' in %s: %s", in->name, call, why);
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    for (size_t k = 0; k < n; k++) {
        if (bad_vr(IN, vr[k], 'R', "fmi2GetReal")) return fmi2Error;
        v[k] = IN->v.r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    for (size_t k = 0; k < n; k++) {
        if (bad_vr(IN, vr[k], 'I', "fmi2GetInteger")) return fmi2Error;
        v[k] = IN->v.iv[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'B', "fmi2GetBoolean")) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'S', "fmi2GetString")) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    if (IN->v.failed) return fmi2Error; /* as the Python FMU behind our loader */
    for (size_t k = 0; k < n; k++) {
        if (bad_vr(IN, vr[k], 'R', "fmi2SetReal")) {
            IN->v.failed = 1;
            return fmi2Error;
        }
        IN->v.r[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    if (IN->v.failed) return fmi2Error; /* as the Python FMU behind our loader */
    for (size_t k = 0; k < n; k++) {
        if (bad_vr(IN, vr[k], 'I', "fmi2SetInteger")) {
            IN->v.failed = 1;
            return fmi2Error;
        }
        IN->v.iv[vr[k]] = v[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'B', "fmi2SetBoolean")) return fmi2Error;
    return IN->v.failed ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{
    for (size_t k = 0; k < n; k++)
        if (bad_vr(IN, vr[k], 'S', "fmi2SetString")) return fmi2Error;
    return IN->v.failed ? fmi2Error : fmi2OK;
}

/* ---- FMU state: the variables, the error flag and the integrator/noise state ---- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    Values *v = *state ? (Values *)*state : malloc(sizeof *v);
    if (!v) return fmi2Error;
    *v = IN->v;
    *state = v;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    if (!state) return fmi2Error;
    const Values *v = state;
    int had_model = IN->v.have_model;
    IN->v = *v;
    /* the modal model depends on parameters only; like the Python plant, a
     * restored state brings back values and integrator state, not a rebuild */
    IN->v.have_model = had_model && v->have_model;
    if (IN->v.have_model) IN->m.s = IN->v.s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    if (state) {
        free(*state);
        *state = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    *size = sizeof(Serialized);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    if (!state || size < sizeof(Serialized)) return fmi2Error;
    Serialized s;
    memset(&s, 0, sizeof s);
    s.magic = STATE_MAGIC;
    s.size = sizeof s;
    s.v = *(const Values *)state;
    memcpy(bytes, &s, sizeof s);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{
    Serialized s;
    if (size != sizeof s) {
        logf_(IN, fmi2Error, "FlexibleLinkPlant '%s': serialized state of %zu bytes, expected %zu", IN->name, size,
              sizeof s);
        return fmi2Error;
    }
    memcpy(&s, bytes, sizeof s);
    if (s.magic != STATE_MAGIC || s.size != sizeof s) {
        logf_(IN, fmi2Error, "FlexibleLinkPlant '%s': not a serialized state of this FMU", IN->name);
        return fmi2Error;
    }
    Values *v = *state ? (Values *)*state : malloc(sizeof *v); /* FMI: a given state is reused */
    if (!v) return fmi2Error;
    *v = s.v;
    *state = v;
    return fmi2OK;
}

/* ---- not provided (the modelDescription does not claim them) ---- */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{
    return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = IN->last_time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Discard; }
