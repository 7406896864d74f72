/* Algebraic states (nonlinear loops the compiler kept implicit): z solves
 * alg(t, x, z, p, e) = 0, found by Newton's method with a backtracking line search from
 * the last solution (the declared starts at initialisation), with the model's generated
 * Jacobian dalg/dz. Where Newton fails from there (a singular Jacobian, as an orifice law
 * at zero flow), it starts again from nearby points, as cedecouple's own simulator does.
 * Inserted into fmu.c by the exporter. */
#if NZ > 0
static double max_abs(const double* v, int n) {
    double m = 0.0;
    int k;
    for (k = 0; k < n; k++) if (fabs(v[k]) > m || isnan(v[k])) m = isnan(v[k]) ? INFINITY : fabs(v[k]);
    return m;
}

/* solve A d = b in place (A column-major n x n, overwritten; b becomes d); 0 on success */
static int lu_solve(double* A, double* b, int n) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        double t;
        for (i = k + 1; i < n; i++) if (fabs(A[k * n + i]) > fabs(A[k * n + p])) p = i;
        if (!(fabs(A[k * n + p]) > 0.0)) return 1;
        if (p != k) {
            for (j = 0; j < n; j++) { t = A[j * n + k]; A[j * n + k] = A[j * n + p]; A[j * n + p] = t; }
            t = b[k]; b[k] = b[p]; b[p] = t;
        }
        for (i = k + 1; i < n; i++) {
            const double f = A[k * n + i] / A[k * n + k];
            for (j = k; j < n; j++) A[j * n + i] -= f * A[j * n + k];
            b[i] -= f * b[k];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        for (j = k + 1; j < n; j++) b[k] -= A[j * n + k] * b[j];
        b[k] /= A[k * n + k];
    }
    return 0;
}

static void residual(Instance* c, double* r, double* J) {
    const casadi_real* arg[ALLOC(SZ_ARG)] = {0};
    casadi_real* res[ALLOC(SZ_RES)] = {0};
    double t = law_time(c);
    arg[0] = &t; arg[1] = c->x; arg[2] = c->z; arg[3] = c->p; arg[4] = c->e;
    res[0] = r; res[1] = J;
    cdc_algebraic(arg, res, c->iw, c->w, 0);
}

/* Newton from c->z; 0 when the residual is at rounding level */
static int newton(Instance* c, double r0) {
    double r[NZ], J[NZ * NZ], dz[NZ], z_start[NZ];
    int it, k, ls;
    for (it = 0; it < 60; it++) {
        double norm, step;
        residual(c, r, J);
        norm = max_abs(r, NZ);
        if (norm <= 1e-13 * (1.0 + r0)) return 0;
        for (k = 0; k < NZ; k++) dz[k] = -r[k];
        if (lu_solve(J, dz, NZ) || !isfinite(max_abs(dz, NZ))) return 1;
        memcpy(z_start, c->z, sizeof z_start);
        for (ls = 0, step = 1.0; ls < 30; ls++, step *= 0.5) {
            for (k = 0; k < NZ; k++) c->z[k] = z_start[k] + step * dz[k];
            residual(c, r, J);
            if (max_abs(r, NZ) < (1.0 - 1e-4 * step) * norm) break;
        }
        if (ls == 30) { memcpy(c->z, z_start, sizeof z_start); return norm > 1e-9 * (1.0 + r0); }
        if (max_abs(dz, NZ) * step <= 1e-15 * (1.0 + max_abs(c->z, NZ))) {
            residual(c, r, J);
            return max_abs(r, NZ) > 1e-9 * (1.0 + r0);
        }
    }
    return 1;
}

static void solve_z(Instance* c) {
    static const double deltas[] = {1e-6, -1e-6, 1e-3, -1e-3, 1.0, -1.0};
    double guess[NZ], r[NZ], J[NZ * NZ], r0;
    int d, k;
    memcpy(guess, c->z, sizeof guess);
    residual(c, r, J);
    r0 = max_abs(r, NZ);
    if (!isfinite(r0)) r0 = 1.0;
    if (!newton(c, r0)) return;
    for (d = 0; d < (int)(sizeof deltas / sizeof deltas[0]); d++) {
        for (k = 0; k < NZ; k++) c->z[k] = guess[k] + deltas[d] * (fabs(guess[k]) > 1.0 ? fabs(guess[k]) : 1.0);
        if (!newton(c, r0)) return;
    }
    memcpy(c->z, guess, sizeof guess);
    logmsg(c, fmi2Warning, "logStatusError", "the algebraic states (%s...) were not found at t = %g s",
           ALG_NAME[0], c->time);
}
#else
static void solve_z(Instance* c) { (void)c; }
#endif
