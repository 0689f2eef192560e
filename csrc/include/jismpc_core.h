/* jismpc_core: the condensed prediction model of JIS-MPC (Belvedere et al.) behind a plain C ABI.
 *
 * Conventions, for every function:
 * - Buffers are caller-owned `double` arrays, column-major, sizes passed explicitly; they must not
 *   overlap. Notation as in the paper: C control steps of length delta, eta = sqrt(g / z_c).
 * - A "C x C" matrix is column-major: entry (a, i) at [a + C * i].
 * - A per-step stack (C steps of an m-vector, e.g. d, e0, W) is the column-major m x C matrix whose
 *   column i is step i: entry (i, r) at [r + m * i] (the memory of a C-ordered NumPy (C, m) array).
 * - A Jacobian stack J (C steps of an m x nv matrix) holds, for each step i, J_i^T as a column-major
 *   nv x m matrix: entry J_i(r, c) at [c + nv * (r + m * i)] (a C-ordered NumPy (C, m, nv) array).
 * - Kernels K and the ZMP matrix M must be lower triangular (nonzero strict upper part: status 5).
 * - Every function returns a status (0 = ok) and writes its outputs only on success. No C++
 *   exception crosses this interface. jismpc_status_message() describes a status.
 */
#ifndef JISMPC_CORE_H
#define JISMPC_CORE_H

#define JISMPC_API __attribute__((visibility("default")))

#define JISMPC_OK 0
#define JISMPC_ERR_NULL 1
#define JISMPC_ERR_SIZE 2
#define JISMPC_ERR_ARGUMENT 3
#define JISMPC_ERR_NONFINITE 4
#define JISMPC_ERR_STRUCTURE 5
#define JISMPC_ERR_SINGULAR 6
#define JISMPC_ERR_INTERNAL 7

#ifdef __cplusplus
extern "C" {
#endif

/* The library's version, "MAJOR.MINOR.PATCH" (static storage). */
JISMPC_API const char *jismpc_core_version(void);

/* A one-line description of a status code (static storage; unknown codes get a generic text). */
JISMPC_API const char *jismpc_status_message(int status);

/* (8): Psi, Psi_v (C x C): positions / velocities at k+1..k+C from accelerations at k..k+C-1. */
JISMPC_API int jismpc_prediction_matrices(int C, double delta, double *Psi, double *Psi_v);

/* (8): free evolution from r0, rd0 (m): positions and velocities at k+1..k+C (per-step stacks). */
JISMPC_API int jismpc_free_evolution(int C, int m, double delta, const double *r0, const double *rd0,
                                     double *pos, double *vel);

/* (11): M (C x C), ZMP at k..k+C-1 from CoM accelerations. */
JISMPC_API int jismpc_zmp_matrix(int C, double delta, double eta, double *M);

/* (11): mu (C), CoM positions at k..k+C-1 under zero acceleration. */
JISMPC_API int jismpc_zmp_free(int C, double delta, double x0, double xd0, double *mu);

/* (15): Phi_u (C), the DCM x_u^{k+C} from CoM accelerations. */
JISMPC_API int jismpc_dcm_row(int C, double delta, double eta, double *Phi_u);

/* (15): phi = x0 + (1/eta + C delta) xd0. */
JISMPC_API int jismpc_dcm_free(int C, double delta, double eta, double x0, double xd0, double *phi);

/* (14): the anticipative tail from z_ref (H - C + 1 samples at k+C..k+H), H >= C. */
JISMPC_API int jismpc_anticipative_tail(int C, int H, double delta, double eta, const double *z_ref,
                                        double *tail);

/* y (C) = M^{-T} Phi_u^T by back substitution, so that Phi_u M^{-1} b = y . b. */
JISMPC_API int jismpc_dcm_zmp_weights(int C, const double *Phi_u, const double *M, double *y);

/* (18), batched over N samples: Xz_min, Xz_max are C x N (column n = sample n), xu_tail and the
 * outputs f_min, f_max, f_center have N entries. N = 0 is allowed. */
JISMPC_API int jismpc_feasibility_bounds(int C, int N, const double *Phi_u, const double *M,
                                         const double *xu_tail, const double *Xz_min,
                                         const double *Xz_max, double *f_min, double *f_max,
                                         double *f_center);

/* Sect. VI-A: f = a x_c + b xdot_c with f = phi - Phi_u M^{-1} mu. */
JISMPC_API int jismpc_feasibility_state_map(int C, double delta, double eta, const double *Phi_u,
                                            const double *M, double *a, double *b);

/* Condensed task: P (C m x C nv, block (a, i) = K(a, i) J_i) and p (C m, p_a = sum_i K(a, i) d_i). */
JISMPC_API int jismpc_condense(int C, int m, int nv, const double *K, const double *J, const double *d,
                               double *P, double *p);

/* H += P^T W P and g += P^T W (p + e0), in place, without forming P. H is (C nv x C nv) and the
 * added term is exactly symmetric, so H may be stored in either order; g has C nv entries. e0 and
 * W are per-step stacks (W the diagonal weights). H and g themselves are not checked. */
JISMPC_API int jismpc_accumulate_lsq(int C, int m, int nv, const double *K, const double *J,
                                     const double *d, const double *e0, const double *W, double *H,
                                     double *g);

#ifdef __cplusplus
}
#endif

#endif /* JISMPC_CORE_H */
