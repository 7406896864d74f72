/* The start state. With an initialization system (a steady start, initial equations),
 * its unknowns w solve F(w, p) = 0: Newton's method from the declared start values
 * (cdc_init_guess), one generated step at a time (cdc_init_step: w - J(w)^-1 F(w), and
 * |F(w)|_inf), until a w with a residual of at most INIT_TOL, or after a step below
 * INIT_STEP_TOL relative to every unknown, at most INIT_MAX_STEPS steps, as CasADi's
 * Newton rootfinder that Model.simulate uses; where it fails, again from the guess moved
 * by each of INIT_OFFSETS[1..] (relative, at least absolute: a Jacobian singular at the
 * start values, an orifice at zero flow), as Model.simulate's start does. The same
 * iteration as the exporter's check (cedecouple.export.layout.generated_start). Then x0
 * and z0 of (w, p). Inserted into fmu.c by the exporter. */
#define INIT_MAX_STEPS 100
#define INIT_TOL 1e-12
#define INIT_STEP_TOL 1e-15
static const double INIT_OFFSETS[] = {0.0, 1e-6, -1e-6, 1e-3, -1e-3};

/* Newton from w, in place; 0 when converged, else 1 (residual: the last |F(w)|_inf) */
static int newton_from(Instance* c, double* w, double* residual) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    double w_next[ALLOC(NW)];
    int it, k, small;
    for (it = 0; it < INIT_MAX_STEPS; it++) {
        arg[0] = w; arg[1] = c->p;
        res[0] = w_next; res[1] = residual;
        cdc_init_step(arg, res, c->iw, c->w, 0);
        if (!isfinite(*residual)) return 1;
        /* w solves F (its Jacobian may be singular there: a stuck slider rests anywhere) */
        if (*residual <= INIT_TOL) return 0;
        small = 1;
        for (k = 0; k < NW; k++) {
            if (!(fabs(w_next[k] - w[k]) <= INIT_STEP_TOL * fabs(w_next[k]))) small = 0;
            w[k] = w_next[k];
        }
        if (small) return 0;
    }
    return 1;
}

/* the unknowns into w: Newton from the guess, then from each offset guess; 0 when one
 * converged, else 1 */
static int solve_initialization(Instance* c, double* w, double* residual) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    double guess[ALLOC(NW)];
    size_t r;
    int k;
    *residual = 0.0;
    if (NW == 0) return 0;
    arg[0] = c->p;
    res[0] = guess;
    cdc_init_guess(arg, res, c->iw, c->w, 0);
    for (r = 0; r < sizeof INIT_OFFSETS / sizeof INIT_OFFSETS[0]; r++) {
        for (k = 0; k < NW; k++) w[k] = guess[k] + INIT_OFFSETS[r] * fmax(1.0, fabs(guess[k]));
        if (!newton_from(c, w, residual)) return 0;
    }
    return 1;
}

/* x0 and z0; 0 when the initialization converged (see solve_initialization) */
static int initial_state(Instance* c) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    double w[ALLOC(NW)];
    const int failed = solve_initialization(c, w, &c->init_residual);
    arg[0] = w; arg[1] = c->p;
    res[0] = c->x;
    if (NX > 0) cdc_x0(arg, res, c->iw, c->w, 0);
    res[0] = c->z;
    if (NZ > 0) cdc_z0(arg, res, c->iw, c->w, 0);
    c->dirty = 1;
    c->start_stale = 0;
    logmsg(c, fmi2OK, "logInitialization", "start state solved (residual %g)", c->init_residual);
    return failed;
}
