/* Setting parameters and inputs (fmi2SetReal) as FMI 2.0's Model Exchange state machine
 * allows (the modes: fmi2_states.c; here, which variables in each). P_KIND tells what
 * each entry of p is: an input (settable in every mode up to Continuous-Time Mode; in
 * Instantiated too, where FMPy sets start values of inputs), a tunable parameter (up to
 * Event Mode) or a fixed one (only before fmi2ExitInitializationMode: it acts only
 * on the start state, such as a mass's start position). After initialization, a
 * parameter set out of its bounds is refused. A refused call logs the variable's name,
 * leaves p as it was and puts the instance into its error state, as fmi2Error does in
 * the standard. A tunable parameter set in Event Mode takes effect at that event (see
 * fmi2NewDiscreteStates). Inserted into fmu.c by the exporter. */
#define P_INPUT 0
#define P_TUNABLE 1
#define P_FIXED 2

/* bounds of the parameters (positive, nonnegative, min, max), the bound ones computed
   from p: 0 when all hold, else 1 (logged, naming the first that fails) */
static int check_parameters(Instance* c) {
    int k;
    if (NB > 0) eval_pe(c, cdc_bound, c->bound);
    for (k = 0; k < N_CHECKS; k++) {
        const double v = CHECK_IS_BOUND[k] ? c->bound[CHECK_INDEX[k]] : c->p[CHECK_INDEX[k]];
        const double b = CHECK_VALUE[k];
        int ok = 1;
        switch (CHECK_KIND[k]) {
            case 0: ok = v > b; break;   /* positive (b = 0) */
            case 1: ok = v >= b; break;  /* nonnegative, min */
            case 2: ok = v <= b; break;  /* max */
        }
        if (!ok || isnan(v)) {
            logmsg(c, fmi2Error, "logStatusError", "parameter '%s' must be %s %g, got %g",
                   CHECK_NAME[k], CHECK_KIND[k] == 0 ? ">" : CHECK_KIND[k] == 1 ? ">=" : "<=", b, v);
            return 1;
        }
    }
    return 0;
}

/* why p[k] cannot be set in the current mode (one of fmi2SetReal's), or NULL where it can */
static const char* not_settable(const Instance* c, int k) {
    static const char* const fixed = "a fixed parameter (it sets only the start state) can be "
                                     "set only before fmi2ExitInitializationMode";
    switch (c->mode) {
        case MODE_EVENT:
            return P_KIND[k] != P_FIXED ? NULL : fixed;
        case MODE_CONTINUOUS:
            return P_KIND[k] == P_INPUT ? NULL : P_KIND[k] == P_FIXED ? fixed
                : "a tunable parameter can be set only in Event Mode or before "
                  "fmi2ExitInitializationMode";
        default:
            return NULL;
    }
}

/* fmi2SetReal: every value reference checked before any value is stored */
static fmi2Status set_values(Instance* c, const fmi2ValueReference vr[], size_t nvr,
                             const fmi2Real value[]) {
    double before[ALLOC(NP)];
    int parameters = 0;
    size_t i;
    CHECK(CALL_SET_REAL);
    for (i = 0; i < nvr; i++) {
        const char* why;
        if (vr[i] < VR_P || vr[i] >= VR_E)
            return refuse(c, "fmi2SetReal: value reference %u is not a parameter or an input", vr[i]);
        why = not_settable(c, (int)(vr[i] - VR_P));
        if (why != NULL)
            return refuse(c, "fmi2SetReal: cannot set '%s' in %s: %s", P_NAME[vr[i] - VR_P],
                          MODE_NAME[c->mode], why);
        parameters |= P_KIND[vr[i] - VR_P] != P_INPUT;
    }
    memcpy(before, c->p, sizeof before);
    for (i = 0; i < nvr; i++) c->p[vr[i] - VR_P] = value[i];
    c->dirty = 1;
    c->start_stale = 1;
    /* before the end of initialization the bounds are checked there (all at once) */
    if (parameters && c->mode == MODE_EVENT && check_parameters(c)) {
        memcpy(c->p, before, sizeof before);
        if (NB > 0) eval_pe(c, cdc_bound, c->bound);
        c->mode = MODE_ERROR;
        return fmi2Error;
    }
    return fmi2OK;
}

/* 1 when a parameter differs from its value when the last event (or the start) ended:
   one set in this Event Mode */
static int parameters_changed(const Instance* c) {
    int k;
    for (k = 0; k < NP; k++) if (P_KIND[k] != P_INPUT && c->p[k] != c->p_pre[k]) return 1;
    return 0;
}

/* the conditions with the parameters as the last event left them (the inputs as now): the
   side the importer's integration reached, before the parameters set at this event */
static void conditions_before(Instance* c, double* g) {
    double p[ALLOC(NP)];
    int k;
    memcpy(p, c->p, sizeof p);
    for (k = 0; k < NP; k++) if (P_KIND[k] != P_INPUT) c->p[k] = c->p_pre[k];
    c->dirty = 1;
    conditions(c, g);
    memcpy(c->p, p, sizeof p);
    c->dirty = 1;
}

/* the end of an event (or of the start): the conditions and parameters it leaves */
static void event_ends(Instance* c) {
    conditions(c, c->g_pre);
    memcpy(c->p_pre, c->p, sizeof c->p_pre);
}
