// Condensing a task along the auxiliary trajectory (Sect. V): r''^i = J_i nu'^i + d_i through a kernel K.
#include "checks.hpp"

namespace jismpc {
namespace {

int check_task(int C, int m, int nv, const double *K, const double *J, const double *d) {
  if (int s = require_sizes({C, m, nv})) return s;
  if (int s = require_finite(K, static_cast<Index>(C) * C)) return s;
  if (int s = require_finite(J, static_cast<Index>(C) * m * nv)) return s;
  if (int s = require_finite(d, static_cast<Index>(C) * m)) return s;
  return require_lower_triangular(K, C);
}

// J_i, the m x nv Jacobian of step i (stored as J_i^T column-major, i.e. row-major J_i).
inline ConstRowMajorMap step_jacobian(const double *J, Index i, Index m, Index nv) {
  return ConstRowMajorMap(J + i * m * nv, m, nv);
}

// Drift term p_a = sum_{i <= a} K(a, i) d_i, as the columns of the m x C matrix p.
void drift(const ConstMatrixMap &K, const ConstMatrixMap &d, MatrixMap p) {
  const Index C = K.rows();
  for (Index a = 0; a < C; ++a) {
    p.col(a).setZero();
    for (Index i = 0; i <= a; ++i) p.col(a) += K(a, i) * d.col(i);
  }
}

// Grows a per-thread scratch buffer, so steady-state calls do not touch the heap.
double *scratch(Index n) {
  thread_local Vector buffer;
  if (buffer.size() < n) buffer.resize(n);
  return buffer.data();
}

// Columns c0..c0+width-1 of S = A^T J_l (A = diag(D) J_i, both m x nv row-major), accumulated in
// registers for a fixed width; rows of A with a zero coefficient (frequent in Jacobians and
// selection matrices) are skipped.
template <int width>
void gram_columns(const double *A, const double *Jl, Index m, Index nv, Index c0, double *S) {
  for (Index c1 = 0; c1 < nv; ++c1) {
    double acc[width] = {};
    for (Index r = 0; r < m; ++r) {
      const double a = A[r * nv + c1];
      if (a == 0.0) continue;
      const double *jl = Jl + r * nv + c0;
      for (int k = 0; k < width; ++k) acc[k] += a * jl[k];
    }
    for (int k = 0; k < width; ++k) S[c1 * nv + c0 + k] = acc[k];
  }
}

// S = J_i^T diag(D) J_l into the row-major nv x nv scratch S (A: m x nv scratch).
void weighted_gram(const double *Ji, const double *Jl, const double *D, Index m, Index nv, double *A,
                   double *S) {
  for (Index r = 0; r < m; ++r) {
    for (Index c = 0; c < nv; ++c) A[r * nv + c] = D[r] * Ji[r * nv + c];
  }
  Index c0 = 0;
  for (; c0 + 8 <= nv; c0 += 8) gram_columns<8>(A, Jl, m, nv, c0, S);
  for (; c0 < nv; ++c0) gram_columns<1>(A, Jl, m, nv, c0, S);
}

// Adds the row-major S to block (i, l) of the column-major H and S^T to block (l, i); for i == l,
// the upper triangle of S mirrored, so the added term is exactly symmetric.
void add_mirrored(double *H, Index n, const double *S, Index i, Index l, Index nv) {
  double *upper = H + i * nv + n * (l * nv), *lower = H + l * nv + n * (i * nv);
  if (i == l) {
    for (Index c2 = 0; c2 < nv; ++c2) {
      for (Index c1 = 0; c1 <= c2; ++c1) upper[c1 + n * c2] += S[c1 * nv + c2];
      for (Index c1 = c2 + 1; c1 < nv; ++c1) upper[c1 + n * c2] += S[c2 * nv + c1];
    }
    return;
  }
  for (Index c2 = 0; c2 < nv; ++c2) {
    for (Index c1 = 0; c1 < nv; ++c1) upper[c1 + n * c2] += S[c1 * nv + c2];
  }
  for (Index c1 = 0; c1 < nv; ++c1) {
    for (Index c2 = 0; c2 < nv; ++c2) lower[c2 + n * c1] += S[c1 * nv + c2];
  }
}

}  // namespace
}  // namespace jismpc

using namespace jismpc;

extern "C" {

int jismpc_condense(int C, int m, int nv, const double *K, const double *J, const double *d, double *P,
                    double *p) {
  return guarded([&] {
    if (int s = require_pointers({K, J, d, P, p})) return s;
    if (int s = check_task(C, m, nv, K, J, d)) return s;
    const Index steps = C, rows = m, cols = nv;
    ConstMatrixMap Km(K, C, C), dm(d, m, C);
    MatrixMap Pm(P, steps * rows, steps * cols);
    for (Index i = 0; i < steps; ++i) {
      const auto Ji = step_jacobian(J, i, rows, cols);
      Pm.block(0, i * cols, i * rows, cols).setZero();
      for (Index a = i; a < steps; ++a) Pm.block(a * rows, i * cols, rows, cols) = Km(a, i) * Ji;
    }
    drift(Km, dm, MatrixMap(p, m, C));
    return JISMPC_OK;
  });
}

int jismpc_accumulate_lsq(int C, int m, int nv, const double *K, const double *J, const double *d,
                          const double *e0, const double *W, double *H, double *g) {
  return guarded([&] {
    if (int s = require_pointers({K, J, d, e0, W, H, g})) return s;
    if (int s = check_task(C, m, nv, K, J, d)) return s;
    if (int s = require_finite(e0, static_cast<Index>(C) * m)) return s;
    if (int s = require_finite(W, static_cast<Index>(C) * m)) return s;
    const Index steps = C, rows = m, cols = nv, n = steps * cols;
    double *buffer = scratch(rows * steps + rows + rows * cols + cols * cols);
    MatrixMap s(buffer, rows, steps);
    VectorMap D(buffer + rows * steps, rows);
    double *A = D.data() + rows, *S = A + rows * cols;
    ConstMatrixMap Km(K, C, C), dm(d, m, C), e0m(e0, m, C), Wm(W, m, C);
    VectorMap gv(g, n);

    // g_i += J_i^T sum_{a >= i} K(a, i) s_a, with the weighted residual at zero input s_a = W_a (p_a + e0_a).
    drift(Km, dm, s);
    s = Wm.cwiseProduct(s + e0m);
    for (Index i = 0; i < steps; ++i) {
      D.setZero();
      for (Index a = i; a < steps; ++a) D += Km(a, i) * s.col(a);
      gv.segment(i * cols, cols).noalias() += step_jacobian(J, i, rows, cols).transpose() * D;
    }

    // Block (i, l), i <= l: J_i^T diag(sum_{a >= l} K(a, i) K(a, l) W_a) J_l, mirrored to (l, i).
    for (Index i = 0; i < steps; ++i) {
      for (Index l = i; l < steps; ++l) {
        D.setZero();
        for (Index a = l; a < steps; ++a) D += (Km(a, i) * Km(a, l)) * Wm.col(a);
        weighted_gram(J + i * rows * cols, J + l * rows * cols, D.data(), rows, cols, A, S);
        add_mirrored(H, n, S, i, l, cols);
      }
    }
    return JISMPC_OK;
  });
}

}  // extern "C"
