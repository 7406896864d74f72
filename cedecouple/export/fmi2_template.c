/* FMI 2.0 Model Exchange interface of a cedecouple model (written by cedecouple.export).
 *
 * The model's functions are in model.c, written by CasADi's code generator; their
 * layout is (t, x, z, p, e): time [s], continuous states, algebraic states (solved by
 * Newton's method, see fmi2_algebraic.c), parameters and inputs, event times (1e30 until
 * the event fires).
 * This file keeps one instance's values and maps FMI calls onto those functions:
 *   - event indicators: the model's conditions (sensor events, invariants, switches);
 *     a fired event's indicator is held at 1;
 *   - event mode: a sensor event whose condition crossed in its direction records the
 *     time in e; an invariant that crossed to <= 0 ends the run with an error naming
 *     its component; a switch (a contact closing) only restarts the integration;
 *   - nextEventTime: the earliest of the model's time events (drive phases, the dead
 *     time after a detection) after the current time.
 * The numbers below (sizes, value references, bounds) are filled in by the exporter.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#ifdef CDC_USE_FMI_HEADERS
#include "fmi2Functions.h"
#define CDC_EXPORT
#else
#define CDC_EXPORT __attribute__((visibility("default")))
typedef void* fmi2Component;
typedef void* fmi2ComponentEnvironment;
typedef void* fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char* fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String,
                                   fmi2String, ...);
typedef void* (*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void*);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;
#endif

/* @@DEFINES@@ */

#define ALLOC(n) ((n) > 0 ? (n) : 1)
#define NOT_FIRED 1e30
#define KIND_EVENT 0      /* a sensor event: fires once, its time goes into e */
#define KIND_INVARIANT 1  /* must stay > 0: reaching zero ends the run with an error */
#define KIND_SWITCH 2     /* the equations jump there: the integration restarts */
#define KIND_TRANSITION 3 /* sets modes and resets states (see fmi2_transitions.c) */

typedef int (*cdc_fn)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);

typedef enum { MODE_INSTANTIATED, MODE_INIT, MODE_EVENT, MODE_CONTINUOUS, MODE_TERMINATED,
               MODE_ERROR } Mode;

typedef struct {
    double time;
    double init_residual;     /* |F(w)|_inf of the initialization system, last Newton step */
    double x[ALLOC(NX)];
    double z[ALLOC(NZ)];
    double p[ALLOC(NP)];
    double e[ALLOC(NE_ALL)];  /* event times (1e30 before), then the modes */
    double g_pre[ALLOC(NG)];   /* conditions when the last event (or the start) ended */
    double p_pre[ALLOC(NP)];   /* the parameters then */
    double values[ALLOC(NV)];  /* variables and outputs, valid when !dirty */
    double bound[ALLOC(NB)];   /* bound (calculated) parameters */
    double xdot[ALLOC(NX)];
    double next_event;  /* the time event Event Mode reported last (nextEventTime), or NOT_FIRED */
    int dirty;
    int start_stale;   /* the parameters changed since x0 and z0 were solved (initial_state) */
    Mode mode;
    int logging;
    int initial_event;  /* the first event iteration (transitions that hold at the start) */
    char* name;
    fmi2CallbackFunctions cb;
    casadi_int iw[ALLOC(SZ_IW)];
    casadi_real w[ALLOC(SZ_W)];
} Instance;

/* @@TABLES@@ */

static void logmsg(Instance* c, fmi2Status status, const char* category, const char* fmt, ...) {
    char buf[1024];
    va_list ap;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", buf);
}

/* @@STATES@@ */

/* The time the equations see: in Continuous-Time Mode exactly at the pending time event,
   the double just before it, so that the integrator's last step up to the event gets the
   laws' left limit (a Step's law switches at t >= t_e, and would already have); Event
   Mode at that time, and everything after, sees the time itself. */
static double law_time(const Instance* c) {
    if (c->mode == MODE_CONTINUOUS && c->time == c->next_event) return nextafter(c->time, -INFINITY);
    return c->time;
}

static int eval_txzpe(Instance* c, cdc_fn f, double* out) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    double t = law_time(c);
    arg[0] = &t; arg[1] = c->x; arg[2] = c->z; arg[3] = c->p; arg[4] = c->e;
    res[0] = out;
    return f(arg, res, c->iw, c->w, 0);
}

static int eval_pe(Instance* c, cdc_fn f, double* out) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    arg[0] = c->p; arg[1] = c->e;
    res[0] = out;
    return f(arg, res, c->iw, c->w, 0);
}

/* @@ALGEBRAIC@@ */

/* every value from the current (t, x, p, e), the algebraic states solved first */
static void update(Instance* c) {
    if (!c->dirty) return;
    solve_z(c);
    if (NX > 0) eval_txzpe(c, cdc_ode, c->xdot);
    if (NV > 0) eval_txzpe(c, cdc_values, c->values);
    if (NB > 0) eval_pe(c, cdc_bound, c->bound);
    c->dirty = 0;
}

static void conditions(Instance* c, double* g) {
    if (NZ > 0 && c->dirty) solve_z(c);
    if (NG > 0) eval_txzpe(c, cdc_conditions, g);
}

static int crossed(int direction, double g0, double g1) {
    if (direction > 0) return g0 < 0 && g1 >= 0;
    if (direction < 0) return g0 > 0 && g1 <= 0;
    return (g0 < 0 && g1 >= 0) || (g0 > 0 && g1 <= 0);
}

/* @@TRANSITIONS@@ */

/* the earliest time event after the current time; 0 if none */
static int next_time_event(Instance* c, double* when) {
    double te[ALLOC(NT)];
    double best = NOT_FIRED;
    int k;
    if (NT == 0) return 0;
    eval_pe(c, cdc_time_events, te);
    for (k = 0; k < NT; k++) {
        if (te[k] > c->time + 1e-12 * (1.0 + fabs(c->time)) && te[k] < best) best = te[k];
    }
    if (best >= 0.5 * NOT_FIRED) return 0;
    *when = best;
    return 1;
}

/* @@PARAMETERS@@ */

static void start_values(Instance* c) {
    int k;
    for (k = 0; k < NP; k++) c->p[k] = P_START[k];
    for (k = 0; k < NE_ALL; k++) c->e[k] = E_START[k];
    c->time = 0.0;
    c->next_event = NOT_FIRED;
    c->dirty = 1;
    c->start_stale = 1;
}

/* @@INITIAL@@ */

/* ------------------------------------------------------------------ FMI functions */
/* Each function with an instance starts with CHECK (fmi2_states.c): the modes where the
   standard allows it. */

CDC_EXPORT const char* fmi2GetTypesPlatform(void) { return "default"; }
CDC_EXPORT const char* fmi2GetVersion(void) { return "2.0"; }

CDC_EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                         fmi2String fmuGUID, fmi2String resourceLocation,
                                         const fmi2CallbackFunctions* functions,
                                         fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance* c;
    (void)resourceLocation; (void)visible;
    if (functions == NULL || instanceName == NULL) return NULL;
    if (fmuType != fmi2ModelExchange || fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", fmuType != fmi2ModelExchange
                              ? "this FMU supports Model Exchange only"
                              : "the GUID does not match the modelDescription.xml of this binary");
        return NULL;
    }
    c = (Instance*)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    memcpy((void*)&c->cb, functions, sizeof(fmi2CallbackFunctions));
    c->name = (char*)malloc(strlen(instanceName) + 1);
    strcpy(c->name, instanceName);
    c->logging = loggingOn;
    c->mode = MODE_INSTANTIATED;
    start_values(c);
    initial_state(c);
    return c;
}

/* allowed in every mode of a live instance */
CDC_EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    if (c == NULL) return;
    free(c->name);
    free(c);
}

CDC_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t n,
                                          const fmi2String categories[]) {
    Instance* c = (Instance*)comp;
    (void)n; (void)categories;
    CHECK(CALL_SET_DEBUG_LOGGING);
    c->logging = loggingOn;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                                          fmi2Real tolerance, fmi2Real startTime,
                                          fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance* c = (Instance*)comp;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK(CALL_SETUP_EXPERIMENT);
    c->time = startTime;
    c->dirty = 1;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_ENTER_INIT);
    c->mode = MODE_INIT;
    initial_state(c);
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    int k, failed;
    CHECK(CALL_EXIT_INIT);
    failed = initial_state(c);
    for (k = 0; k < NE_ALL; k++) c->e[k] = E_START[k];
    c->initial_event = 1;
    if (check_parameters(c)) { c->mode = MODE_ERROR; return fmi2Error; }
    if (failed)
        return refuse(c, "the initialization system (%s) did not converge in %d Newton steps "
                      "from the start values: residual %g", INIT_UNKNOWNS, INIT_MAX_STEPS,
                      c->init_residual);
    for (k = 0; k < NX; k++)
        if (!isfinite(c->x[k])) return refuse(c, "the initial state %s is not finite", STATE_NAME[k]);
    event_ends(c);
    c->mode = MODE_EVENT;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_TERMINATE);
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_RESET);
    c->mode = MODE_INSTANTIATED;
    start_values(c);
    initial_state(c);
    return fmi2OK;
}

/* the values to read: in Initialization Mode the start state of the parameters now
   (solved again only after a parameter changed) */
static void current(Instance* c) {
    if (c->mode == MODE_INIT && c->start_stale) initial_state(c);
    update(c);
}

/* value references: states, derivatives, parameters and inputs (p), event times (e),
   variables and outputs, bound parameters; see VR_* in the defines */
CDC_EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                  fmi2Real value[]) {
    Instance* c = (Instance*)comp;
    size_t i;
    CHECK(CALL_GET_REAL);
    for (i = 0; i < nvr; i++)
        if (vr[i] >= VR_END) return refuse(c, "fmi2GetReal: unknown value reference %u", vr[i]);
    current(c);
    for (i = 0; i < nvr; i++) {
        const fmi2ValueReference r = vr[i];
        if (r < VR_DER) value[i] = c->x[r - VR_STATE];
        else if (r < VR_P) value[i] = c->xdot[r - VR_DER];
        else if (r < VR_E) value[i] = c->p[r - VR_P];
        else if (r < VR_V) value[i] = c->e[r - VR_E];
        else if (r < VR_B) value[i] = c->values[r - VR_V];
        else value[i] = c->bound[r - VR_B];
    }
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                  const fmi2Real value[]) {
    return set_values((Instance*)comp, vr, nvr, value);
}

/* @@UNSUPPORTED@@ */

/* ------------------------------------------------------------------ Model Exchange */

CDC_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_ENTER_EVENT);
    c->mode = MODE_EVENT;
    return fmi2OK;
}

/* The effect of the crossings since the last event: fired sensor events record their
   time; a crossed invariant is an error; then the next time event. A parameter set in this
   Event Mode takes effect here: what crossed is judged with the parameters before it (the
   side the integration reached), so that its jump is no crossing; an invariant must hold
   with both; the transitions that hold with the new value fire, as at the start. */
CDC_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo* info) {
    Instance* c = (Instance*)comp;
    double g[ALLOC(NG)], seen[ALLOC(NG)];
    int k, restart;
    CHECK(CALL_NEW_DISCRETE);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    restart = parameters_changed(c);
    if (restart) conditions_before(c, seen);
    conditions(c, g);
    if (!restart) memcpy(seen, g, sizeof seen);
    for (k = 0; k < NG; k++) {
        if (COND_KIND[k] == KIND_INVARIANT && c->g_pre[k] > 0 && (seen[k] <= 0 || g[k] <= 0)) {
            info->terminateSimulation = fmi2True;
            return refuse(c, "%s at t = %.9g s; the simulation stops there", COND_NAME[k], c->time);
        }
    }
    for (k = 0; k < NG; k++) {
        if (!crossed(COND_DIRECTION[k], c->g_pre[k], seen[k])) continue;
        if (COND_KIND[k] == KIND_EVENT && watched(c, k)) {
            c->e[COND_SLOT[k]] = c->time;
            c->dirty = 1;
            logmsg(c, fmi2OK, "logEvents", "%s fired at t = %.12g s", COND_NAME[k], c->time);
        } else if (COND_KIND[k] == KIND_SWITCH) {
            logmsg(c, fmi2OK, "logEvents", "switch %s at t = %.12g s", COND_NAME[k], c->time);
        }
    }
    k = transitions(c, seen, c->initial_event || restart);
    c->initial_event = 0;
    if (k < 0) {
        info->terminateSimulation = fmi2True;
        c->mode = MODE_ERROR;
        return fmi2Error;
    }
    info->valuesOfContinuousStatesChanged = k > 0 ? fmi2True : fmi2False;
    event_ends(c);
    info->nextEventTimeDefined = (fmi2Boolean)next_time_event(c, &info->nextEventTime);
    c->next_event = info->nextEventTimeDefined ? info->nextEventTime : NOT_FIRED;
    if (!info->nextEventTimeDefined) info->nextEventTime = 0.0;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_ENTER_CONTINUOUS);
    /* a parameter set after the event's last fmi2NewDiscreteStates: its conditions from now */
    if (parameters_changed(c)) event_ends(c);
    c->mode = MODE_CONTINUOUS;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                                  fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                  fmi2Boolean* enterEventMode,
                                                  fmi2Boolean* terminateSimulation) {
    Instance* c = (Instance*)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(CALL_COMPLETED_STEP);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_SET_TIME);
    c->time = time;
    c->dirty = 1;
    return fmi2OK;
}

/* a wrong nx: refused, naming the function and the number expected */
static int wrong_size(Instance* c, Call f, size_t n, int expected, const char* what) {
    if (n == (size_t)expected) return 0;
    refuse(c, "%s: %s has %d entries, not %lu", CALLS[f].name, what, expected, (unsigned long)n);
    return 1;
}

CDC_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_SET_STATES);
    if (wrong_size(c, CALL_SET_STATES, nx, NX, "the state vector")) return fmi2Error;
    memcpy(c->x, x, nx * sizeof(double));
    c->dirty = 1;
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real derivatives[], size_t nx) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_GET_DERIVATIVES);
    if (wrong_size(c, CALL_GET_DERIVATIVES, nx, NX, "the state vector")) return fmi2Error;
    current(c);
    memcpy(derivatives, c->xdot, nx * sizeof(double));
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real indicators[], size_t ni) {
    Instance* c = (Instance*)comp;
    double g[ALLOC(NG)];
    size_t k;
    CHECK(CALL_GET_INDICATORS);
    if (wrong_size(c, CALL_GET_INDICATORS, ni, NG, "the event indicator vector")) return fmi2Error;
    if (c->mode == MODE_INIT) initial_state(c);
    conditions(c, g);
    if (c->mode != MODE_INIT) leave_surfaces(c, g);
    for (k = 0; k < ni; k++) {
        /* a fired event, a transition whose guard does not hold: away from zero */
        indicators[k] = watched(c, (int)k) ? g[k] : 1.0;
    }
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    Instance* c = (Instance*)comp;
    CHECK(CALL_GET_STATES);
    if (wrong_size(c, CALL_GET_STATES, nx, NX, "the state vector")) return fmi2Error;
    if (c->mode == MODE_INIT) initial_state(c);
    memcpy(x, c->x, nx * sizeof(double));
    return fmi2OK;
}

CDC_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[],
                                                        size_t nx) {
    Instance* c = (Instance*)comp;
    size_t k;
    CHECK(CALL_GET_NOMINALS);
    if (wrong_size(c, CALL_GET_NOMINALS, nx, NX, "the state vector")) return fmi2Error;
    for (k = 0; k < nx; k++) x_nominal[k] = X_NOMINAL[k];
    return fmi2OK;
}
