// Stability constraint and centroidal feasibility region of Sect. VI: (15), (18) and f = a x + b xdot.
#include "checks.hpp"

namespace jismpc {
namespace {

int check_dcm_zmp_inputs(int C, const double *Phi_u, const double *M) {
  if (int s = require_sizes({C})) return s;
  if (int s = require_finite(Phi_u, C)) return s;
  if (int s = require_finite(M, static_cast<Index>(C) * C)) return s;
  return require_lower_triangular(M, C);
}

// y = M^{-T} Phi_u^T by back substitution on the upper-triangular M^T (column r of M below the diagonal).
int solve_dcm_zmp_weights(int C, const double *Phi_u, const double *M, VectorMap y) {
  ConstMatrixMap Mm(M, C, C);
  for (Index r = C - 1; r >= 0; --r) {
    if (Mm(r, r) == 0.0) return JISMPC_ERR_SINGULAR;
    const Index below = C - 1 - r;
    y(r) = (Phi_u[r] - Mm.col(r).tail(below).dot(y.tail(below))) / Mm(r, r);
  }
  return y.allFinite() ? JISMPC_OK : JISMPC_ERR_SINGULAR;
}

}  // namespace
}  // namespace jismpc

using namespace jismpc;

extern "C" {

int jismpc_dcm_zmp_weights(int C, const double *Phi_u, const double *M, double *y) {
  return guarded([&] {
    if (int s = require_pointers({Phi_u, M, y})) return s;
    if (int s = check_dcm_zmp_inputs(C, Phi_u, M)) return s;
    Vector w(C);
    if (int s = solve_dcm_zmp_weights(C, Phi_u, M, VectorMap(w.data(), C))) return s;
    VectorMap(y, C) = w;
    return JISMPC_OK;
  });
}

int jismpc_feasibility_bounds(int C, int N, const double *Phi_u, const double *M, const double *xu_tail,
                              const double *Xz_min, const double *Xz_max, double *f_min, double *f_max,
                              double *f_center) {
  return guarded([&] {
    if (int s = require_pointers({Phi_u, M, xu_tail, Xz_min, Xz_max, f_min, f_max, f_center})) return s;
    if (N < 0) return JISMPC_ERR_SIZE;
    if (int s = check_dcm_zmp_inputs(C, Phi_u, M)) return s;
    if (int s = require_finite(xu_tail, N)) return s;
    if (int s = require_finite(Xz_min, static_cast<Index>(C) * N)) return s;
    if (int s = require_finite(Xz_max, static_cast<Index>(C) * N)) return s;
    Vector y(C);
    if (int s = solve_dcm_zmp_weights(C, Phi_u, M, VectorMap(y.data(), C))) return s;
    ConstVectorMap xu(xu_tail, N);
    ConstMatrixMap Zmin(Xz_min, C, N), Zmax(Xz_max, C, N);
    VectorMap lo(f_min, N), hi(f_max, N), mid(f_center, N);
    lo.noalias() = xu - Zmin.transpose() * y;
    hi.noalias() = xu - Zmax.transpose() * y;
    mid = 0.5 * (lo + hi);
    return JISMPC_OK;
  });
}

int jismpc_feasibility_state_map(int C, double delta, double eta, const double *Phi_u, const double *M,
                                 double *a, double *b) {
  return guarded([&] {
    if (int s = require_pointers({Phi_u, M, a, b})) return s;
    if (int s = check_dcm_zmp_inputs(C, Phi_u, M)) return s;
    if (int s = require_positive({delta, eta})) return s;
    Vector y(C);
    if (int s = solve_dcm_zmp_weights(C, Phi_u, M, VectorMap(y.data(), C))) return s;
    double weighted_steps = 0.0;
    for (Index i = 0; i < C; ++i) weighted_steps += static_cast<double>(i) * y(i);
    *a = 1.0 - y.sum();
    *b = 1.0 / eta + C * delta - delta * weighted_steps;
    return JISMPC_OK;
  });
}

}  // extern "C"
