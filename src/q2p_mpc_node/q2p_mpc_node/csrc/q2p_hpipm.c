/* HPIPM's OCP QP of the multiple-shooting Gauss-Newton step, through HPIPM's own C API.
 *
 * Why not CasADi's conic interface: it boxes every free state at +-(a large stand-in), creates
 * HPIPM's structures at each call and converts through sparse CasADi matrices. Here the
 * dimensions, the QP, the solution and two IPM settings with their workspaces (the cold SQP's
 * mode and the warm steps') are created once; the stage matrices are written once per
 * linearization (q2p_qp_set_model: the preparation); a solve (the feedback) only gathers the
 * gradient and the bounds, runs the IPM and scatters the step back.
 *
 * Layout of the decision vector w (the Ocp's): w = [x_0, u_0, x_1, u_1, ..., x_{N-1}, u_{N-1}, x_N].
 * The QP in the step dw is CasADi's conic convention: min 0.5 dw'H dw + g'dw, A dw = -gaps,
 * lb <= dw <= ub; its multipliers come back in the same convention (lam_x in w order, lam_a per
 * gap row). Bounds: states idxbx of stages 1..N, inputs idxbu of stages 0..N-1; every other bound
 * is absent (not boxed). x_0 is fixed (lb = ub on dx_0): it is no QP variable at all but
 * eliminated (stage 0 has no state, as acados does it): b_0 = gaps_0 + A_0 dx_0 and
 * r_0 = g_u0 + S_0 dx_0 are the feedback's only data of the model. Its bound multipliers come back
 * as 0 (the RTI's shift drops stage 0's).
 *
 * Unconstrained first (try_unconstrained): most RTI steps have no bound active (92 % of a policy's
 * flight). Then the QP's optimum is the equality-constrained one, which one Riccati recursion gives
 * exactly (HPIPM's d_ocp_qp_fact_solve_kkt_unconstr: the cost and the dynamics, no bounds), at
 * about the cost of one IPM iteration. If that step keeps every bound, it is the convex QP's
 * optimum (its bound multipliers are 0) and no IPM runs; otherwise the IPM solves the QP as
 * before. Reported as 0 IPM iterations. */
#include <stdlib.h>
#include <string.h>

#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_ocp_qp_kkt.h"
#include "hpipm_d_ocp_qp_sol.h"

#define Q2P_NMEM 7

typedef struct {
    int N, nx, nu, nbx, nbu;
    int try_unconstrained;
    int *idxbx, *idxbu;
    double hscale; /* HPIPM sees H and g times hscale; its multipliers are divided by it */
    void *mem[Q2P_NMEM];
    struct d_ocp_qp_dim dim;
    struct d_ocp_qp qp;
    struct d_ocp_qp_sol sol;
    struct d_ocp_qp_ipm_arg arg[2];
    struct d_ocp_qp_ipm_ws ws[2];
    double *tmp;
    double *A0, *S0, *b0; /* stage 0's blocks, kept for the elimination of x_0 */
} q2p_qp;

static void *aligned(size_t size) {
    void *p = NULL;
    if (posix_memalign(&p, 64, size + 64) != 0) return NULL;
    memset(p, 0, size + 64);
    return p;
}

void q2p_qp_free(q2p_qp *s) {
    int i;
    if (!s) return;
    for (i = 0; i < Q2P_NMEM; ++i) free(s->mem[i]);
    free(s->idxbx); free(s->idxbu); free(s->tmp);
    free(s->A0); free(s->S0); free(s->b0);
    free(s);
}

/* modes: 0 speed_abs, 1 speed, 2 balance, 3 robust (enum hpipm_mode), for setting 0 and 1.
 * NULL on allocation failure. */
q2p_qp *q2p_qp_new(int N, int nx, int nu, int nbx, const int *idxbx, int nbu, const int *idxbu,
                   int mode0, int mode1, int iter_max, double hscale, int try_unconstrained) {
    int k, i;
    q2p_qp *s = calloc(1, sizeof(q2p_qp));
    if (!s) return NULL;
    s->N = N; s->nx = nx; s->nu = nu; s->nbx = nbx; s->nbu = nbu; s->hscale = hscale;
    s->try_unconstrained = try_unconstrained;
    s->idxbx = malloc(sizeof(int) * (nbx + 1));
    s->idxbu = malloc(sizeof(int) * (nbu + 1));
    s->tmp = malloc(sizeof(double) * 2 * (nx + nu + 1));
    s->A0 = malloc(sizeof(double) * (nx * nx + 1));
    s->S0 = malloc(sizeof(double) * (nu * nx + 1));
    s->b0 = malloc(sizeof(double) * (nx + 1));
    if (!s->idxbx || !s->idxbu || !s->tmp || !s->A0 || !s->S0 || !s->b0) {
        q2p_qp_free(s);
        return NULL;
    }
    for (i = 0; i < nbx; ++i) s->idxbx[i] = idxbx[i];
    for (i = 0; i < nbu; ++i) s->idxbu[i] = idxbu[i];

    s->mem[0] = aligned(d_ocp_qp_dim_memsize(N));
    if (!s->mem[0]) { q2p_qp_free(s); return NULL; }
    d_ocp_qp_dim_create(N, &s->dim, s->mem[0]);
    for (k = 0; k <= N; ++k) {
        d_ocp_qp_dim_set_nx(k, k == 0 ? 0 : nx, &s->dim);
        d_ocp_qp_dim_set_nu(k, k < N ? nu : 0, &s->dim);
        d_ocp_qp_dim_set_nbx(k, k == 0 ? 0 : nbx, &s->dim);
        d_ocp_qp_dim_set_nbu(k, k < N ? nbu : 0, &s->dim);
        d_ocp_qp_dim_set_ng(k, 0, &s->dim);
        d_ocp_qp_dim_set_ns(k, 0, &s->dim);
    }
    s->mem[1] = aligned(d_ocp_qp_memsize(&s->dim));
    s->mem[2] = aligned(d_ocp_qp_sol_memsize(&s->dim));
    if (!s->mem[1] || !s->mem[2]) { q2p_qp_free(s); return NULL; }
    d_ocp_qp_create(&s->dim, &s->qp, s->mem[1]);
    d_ocp_qp_sol_create(&s->dim, &s->sol, s->mem[2]);
    if (nbx > 0) for (k = 1; k <= N; ++k) d_ocp_qp_set_idxbx(k, s->idxbx, &s->qp);
    if (nbu > 0) for (k = 0; k < N; ++k) d_ocp_qp_set_idxbu(k, s->idxbu, &s->qp);
    for (i = 0; i < 2; ++i) {
        int mode = i == 0 ? mode0 : mode1;
        s->mem[3 + i] = aligned(d_ocp_qp_ipm_arg_memsize(&s->dim));
        if (!s->mem[3 + i]) { q2p_qp_free(s); return NULL; }
        d_ocp_qp_ipm_arg_create(&s->dim, &s->arg[i], s->mem[3 + i]);
        d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) mode, &s->arg[i]);
        d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &s->arg[i]);
        s->mem[5 + i] = aligned(d_ocp_qp_ipm_ws_memsize(&s->dim, &s->arg[i]));
        if (!s->mem[5 + i]) { q2p_qp_free(s); return NULL; }
        d_ocp_qp_ipm_ws_create(&s->dim, &s->arg[i], &s->ws[i], s->mem[5 + i]);
    }
    return s;
}

/* The linearization's stage blocks, dense column-major, stages concatenated: A (N, nx x nx),
 * B (N, nx x nu), b (N, nx) (x_{k+1} = A x_k + B u_k + b: b are the gaps), Q (N+1, nx x nx),
 * S (N, nu x nx), R (N, nu x nu): the blocks of H (unscaled). */
void q2p_qp_set_model(q2p_qp *s, const double *A, const double *B, const double *b,
                      const double *Q, const double *S, const double *R) {
    int k, i;
    const int N = s->N, nx = s->nx, nu = s->nu;
    const double h = s->hscale;
    size_t big = (size_t) (nx > nu ? nx : nu);
    double *m = malloc(sizeof(double) * big * big);
    if (!m) return;
    memcpy(s->A0, A, sizeof(double) * nx * nx);
    memcpy(s->b0, b, sizeof(double) * nx);
    memcpy(s->S0, S, sizeof(double) * nu * nx);
    for (k = 0; k < N; ++k) {
        /* stage 0: x_0 eliminated, its A_0 and b_0 enter through b_0 at the solve */
        if (k > 0) {
            d_ocp_qp_set_A(k, (double *) A + (size_t) k * nx * nx, &s->qp);
            d_ocp_qp_set_b(k, (double *) b + (size_t) k * nx, &s->qp);
        }
        d_ocp_qp_set_B(k, (double *) B + (size_t) k * nx * nu, &s->qp);
    }
    for (k = 1; k <= N; ++k) {
        for (i = 0; i < nx * nx; ++i) m[i] = h * Q[(size_t) k * nx * nx + i];
        d_ocp_qp_set_Q(k, m, &s->qp);
    }
    for (k = 0; k < N; ++k) {
        if (k > 0) {
            for (i = 0; i < nu * nx; ++i) m[i] = h * S[(size_t) k * nu * nx + i];
            d_ocp_qp_set_S(k, m, &s->qp);
        }
        for (i = 0; i < nu * nu; ++i) m[i] = h * R[(size_t) k * nu * nu + i];
        d_ocp_qp_set_R(k, m, &s->qp);
    }
    free(m);
}

/* The equality-constrained step (one Riccati recursion, no bounds) into dw's stages 1..N; 1 when
 * it keeps every bound (then it is the QP's optimum), 0 when not (dw then holds an unused step). */
static int q2p_unconstrained_step(q2p_qp *s, int which, const double *lb, const double *ub, double *dw) {
    int k, i;
    const int N = s->N, nx = s->nx, stride = s->nx + s->nu;
    d_ocp_qp_fact_solve_kkt_unconstr(&s->qp, &s->sol, &s->arg[which], &s->ws[which]);
    for (k = 0; k <= N; ++k) {
        const size_t base = (size_t) k * stride;
        if (k > 0) {
            d_ocp_qp_sol_get_x(k, &s->sol, dw + base);
            for (i = 0; i < s->nbx; ++i) {
                const size_t j = base + s->idxbx[i];
                if (!(dw[j] >= lb[j] && dw[j] <= ub[j])) return 0; /* NaN is no step either */
            }
        }
        if (k < N) {
            d_ocp_qp_sol_get_u(k, &s->sol, dw + base + nx);
            for (i = 0; i < s->nbu; ++i) {
                const size_t j = base + nx + s->idxbu[i];
                if (!(dw[j] >= lb[j] && dw[j] <= ub[j])) return 0;
            }
        }
    }
    return 1;
}

/* One QP with setting `which` (0 or 1) from the gradient g and the bounds lb, ub of dw (all in w
 * order; only the bounded entries are read). Writes dw (w order), lam_x (w order, ub minus lb
 * multiplier, 0 where unbounded), lam_a (N nx, the gaps' multipliers); out[0] HPIPM status
 * (0 = success), out[1] IPM iterations (0: the unconstrained step kept every bound). */
void q2p_qp_solve(q2p_qp *s, int which, const double *g, const double *lb, const double *ub,
                  double *dw, double *lam_x, double *lam_a, int *out) {
    int k, i, j, bounds_active;
    const int N = s->N, nx = s->nx, nu = s->nu, stride = nx + nu;
    const double h = s->hscale;
    double *t = s->tmp, *t2 = s->tmp + (nx + nu + 1);
    const double *dx0 = lb; /* lb = ub on x_0: the fixed initial step */
    /* stage 0: b_0 = gaps_0 + A_0 dx_0 (A_0 column-major nx x nx), r_0 = g_u0 + S_0 dx_0 */
    for (i = 0; i < nx; ++i) t[i] = s->b0[i];
    for (j = 0; j < nx; ++j) for (i = 0; i < nx; ++i) t[i] += s->A0[i + (size_t) j * nx] * dx0[j];
    d_ocp_qp_set_b(0, t, &s->qp);
    for (i = 0; i < nu; ++i) t[i] = g[nx + i];
    for (j = 0; j < nx; ++j) for (i = 0; i < nu; ++i) t[i] += s->S0[i + (size_t) j * nu] * dx0[j];
    for (i = 0; i < nu; ++i) t[i] *= h;
    d_ocp_qp_set_r(0, t, &s->qp);
    for (k = 0; k <= N; ++k) {
        const size_t base = (size_t) k * stride;
        if (k > 0) {
            for (i = 0; i < nx; ++i) t[i] = h * g[base + i];
            d_ocp_qp_set_q(k, t, &s->qp);
            if (s->nbx > 0) {
                for (i = 0; i < s->nbx; ++i) { t[i] = lb[base + s->idxbx[i]]; t2[i] = ub[base + s->idxbx[i]]; }
                d_ocp_qp_set_lbx(k, t, &s->qp);
                d_ocp_qp_set_ubx(k, t2, &s->qp);
            }
        }
        if (k < N) {
            if (k > 0) {
                for (i = 0; i < nu; ++i) t[i] = h * g[base + nx + i];
                d_ocp_qp_set_r(k, t, &s->qp);
            }
            if (s->nbu > 0) {
                for (i = 0; i < s->nbu; ++i) {
                    t[i] = lb[base + nx + s->idxbu[i]];
                    t2[i] = ub[base + nx + s->idxbu[i]];
                }
                d_ocp_qp_set_lbu(k, t, &s->qp);
                d_ocp_qp_set_ubu(k, t2, &s->qp);
            }
        }
    }
    memcpy(dw, dx0, sizeof(double) * nx);
    bounds_active = !(s->try_unconstrained && q2p_unconstrained_step(s, which, lb, ub, dw));
    if (!bounds_active) {
        out[0] = 0;
        out[1] = 0;
    } else {
        d_ocp_qp_ipm_solve(&s->qp, &s->sol, &s->arg[which], &s->ws[which]);
        d_ocp_qp_ipm_get_status(&s->ws[which], &out[0]);
        d_ocp_qp_ipm_get_iter(&s->ws[which], &out[1]);
    }
    memset(lam_x, 0, sizeof(double) * ((size_t) N * stride + nx));
    for (k = 0; k <= N; ++k) {
        const size_t base = (size_t) k * stride;
        if (k > 0) {
            d_ocp_qp_sol_get_x(k, &s->sol, dw + base);
            if (s->nbx > 0 && bounds_active) {
                d_ocp_qp_sol_get_lam_lbx(k, &s->sol, t);
                d_ocp_qp_sol_get_lam_ubx(k, &s->sol, t2);
                for (i = 0; i < s->nbx; ++i) lam_x[base + s->idxbx[i]] = (t2[i] - t[i]) / h;
            }
        }
        if (k < N) {
            d_ocp_qp_sol_get_u(k, &s->sol, dw + base + nx);
            if (s->nbu > 0 && bounds_active) {
                d_ocp_qp_sol_get_lam_lbu(k, &s->sol, t);
                d_ocp_qp_sol_get_lam_ubu(k, &s->sol, t2);
                for (i = 0; i < s->nbu; ++i) lam_x[base + nx + s->idxbu[i]] = (t2[i] - t[i]) / h;
            }
            d_ocp_qp_sol_get_pi(k, &s->sol, lam_a + (size_t) k * nx);
            for (i = 0; i < nx; ++i) lam_a[(size_t) k * nx + i] /= h;
        }
    }
}

/* The iteration cap of setting `which` (the workspace does not depend on it). */
void q2p_qp_set_iter_max(q2p_qp *s, int which, int iter_max) {
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &s->arg[which]);
}
