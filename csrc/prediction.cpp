// Prediction model of Sect. III: double-integrator kernels (8), ZMP (11), DCM (14)-(15).
#include <cmath>

#include "checks.hpp"

namespace jismpc {
namespace {

// Entry (a, i), i <= a, of Psi in (8): delta^2 (a - i + 1/2).
inline double psi(Index a, Index i, double delta) {
  return delta * delta * (static_cast<double>(a - i) + 0.5);
}

}  // namespace
}  // namespace jismpc

using namespace jismpc;

extern "C" {

int jismpc_prediction_matrices(int C, double delta, double *Psi, double *Psi_v) {
  return guarded([&] {
    if (int s = require_pointers({Psi, Psi_v})) return s;
    if (int s = require_sizes({C})) return s;
    if (int s = require_positive({delta})) return s;
    MatrixMap P(Psi, C, C), V(Psi_v, C, C);
    for (Index i = 0; i < C; ++i) {
      for (Index a = 0; a < C; ++a) {
        P(a, i) = a >= i ? psi(a, i, delta) : 0.0;
        V(a, i) = a >= i ? delta : 0.0;
      }
    }
    return JISMPC_OK;
  });
}

int jismpc_free_evolution(int C, int m, double delta, const double *r0, const double *rd0, double *pos,
                          double *vel) {
  return guarded([&] {
    if (int s = require_pointers({r0, rd0, pos, vel})) return s;
    if (int s = require_sizes({C, m})) return s;
    if (int s = require_positive({delta})) return s;
    if (int s = require_finite(r0, m)) return s;
    if (int s = require_finite(rd0, m)) return s;
    ConstVectorMap r(r0, m), rd(rd0, m);
    MatrixMap R(pos, m, C), Rd(vel, m, C);
    for (Index i = 0; i < C; ++i) {
      R.col(i) = r + (delta * static_cast<double>(i + 1)) * rd;
      Rd.col(i) = rd;
    }
    return JISMPC_OK;
  });
}

int jismpc_zmp_matrix(int C, double delta, double eta, double *M) {
  return guarded([&] {
    if (int s = require_pointers({M})) return s;
    if (int s = require_sizes({C})) return s;
    if (int s = require_positive({delta, eta})) return s;
    MatrixMap Mm(M, C, C);
    for (Index i = 0; i < C; ++i) {
      for (Index a = 0; a < C; ++a) {
        Mm(a, i) = a > i ? psi(a - 1, i, delta) : 0.0;
      }
      Mm(i, i) = -1.0 / (eta * eta);
    }
    return JISMPC_OK;
  });
}

int jismpc_zmp_free(int C, double delta, double x0, double xd0, double *mu) {
  return guarded([&] {
    if (int s = require_pointers({mu})) return s;
    if (int s = require_sizes({C})) return s;
    if (int s = require_positive({delta})) return s;
    if (int s = require_finite({x0, xd0})) return s;
    for (Index i = 0; i < C; ++i) mu[i] = x0 + delta * static_cast<double>(i) * xd0;
    return JISMPC_OK;
  });
}

int jismpc_dcm_row(int C, double delta, double eta, double *Phi_u) {
  return guarded([&] {
    if (int s = require_pointers({Phi_u})) return s;
    if (int s = require_sizes({C})) return s;
    if (int s = require_positive({delta, eta})) return s;
    for (Index i = 0; i < C; ++i) Phi_u[i] = psi(C - 1, i, delta) + delta / eta;
    return JISMPC_OK;
  });
}

int jismpc_dcm_free(int C, double delta, double eta, double x0, double xd0, double *phi) {
  return guarded([&] {
    if (int s = require_pointers({phi})) return s;
    if (int s = require_sizes({C})) return s;
    if (int s = require_positive({delta, eta})) return s;
    if (int s = require_finite({x0, xd0})) return s;
    *phi = x0 + (1.0 / eta + C * delta) * xd0;
    return JISMPC_OK;
  });
}

int jismpc_anticipative_tail(int C, int H, double delta, double eta, const double *z_ref, double *tail) {
  return guarded([&] {
    if (int s = require_pointers({z_ref, tail})) return s;
    if (int s = require_sizes({C})) return s;
    if (H < C) return JISMPC_ERR_SIZE;
    if (int s = require_positive({delta, eta})) return s;
    const Index n = H - C;
    if (int s = require_finite(z_ref, n + 1)) return s;
    const double gain = 1.0 - std::exp(-eta * delta);
    double sum = 0.0;
    for (Index j = 0; j < n; ++j) sum += std::exp(-eta * delta * static_cast<double>(j)) * z_ref[j];
    *tail = gain * sum + std::exp(-eta * static_cast<double>(n) * delta) * z_ref[n];
    return JISMPC_OK;
  });
}

}  // extern "C"
