// The equality-constrained QP on a working set, solved exactly on a fixed sparse pattern: the
// refinement step that replaces OSQP's polishing on the lifted QP.
//
//   min 1/2 x^T P x + q^T x  s.t.  A_i x = b_i for the active rows i,
//
// through its KKT system [P A_a^T; A_a 0] (x, y_a) = (-q, b_a). The pattern of the full system
// [P A^T; A -I] is analysed once (AMD ordering, elimination tree); an inactive row keeps its
// entries as explicit zeros with -1 on the diagonal (so y_i = 0) and the pattern never changes.
// The factorised matrix is regularised quasi-definite ([P + reg I, A_a^T; A_a, -reg I]) and the
// answer is polished by iterative refinement against the unregularised system.
//
// A new working set on the same values (resolve) reuses the last factorisation: the KKT matrices of
// two working sets differ only in the rows and columns n + i of the rows i that changed, a change of
// rank 2 per row, so the new system is solved by the Sherman-Morrison-Woodbury formula with a small
// dense capacitance matrix (2 s x 2 s for s changed rows) instead of a new factorisation.
//
// New values (update) may reuse it too: the KKT matrices of consecutive MPC iterations are close
// (the Jacobians move a little in 10 ms), so the old factorisation, corrected for the working set,
// preconditions iterative refinement against the new system, which contracts the residual about
// 100x per step (measured: 1e-13 in 5 steps at one iteration's distance, in 7 at three); when it
// would need more than max_refine steps, the new values are factorised.
#include <cmath>
#include <Eigen/LU>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <algorithm>
#include <memory>
#include <vector>

#include "checks.hpp"

using namespace jismpc;

struct jismpc_kkt {
  using Sparse = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
  int n = 0, m = 0;
  using Ints = Eigen::Matrix<int, Eigen::Dynamic, 1>;  // Eigen, not std::vector: nothing to export
  using Slots = Eigen::Matrix<Index, Eigen::Dynamic, 1>;
  Ints P_colptr, P_rowind, A_colptr, A_rowind;
  Sparse K;          // upper triangle of the KKT matrix, fixed pattern
  Slots P_slot;      // where P's k-th value lands in K's value array
  Slots A_slot;      // where A's k-th value lands (column n + row of the entry)
  Slots diag_slot;   // K(j, j) for j < n + m
  Ints A_rowptr, A_colind;  // A by rows (CSR): row r's columns A_colind[A_rowptr[r] ..]
  Slots A_rowval;           // and where their values are in A's CSC value array
  Eigen::SimplicialLDLT<Sparse, Eigen::Upper, Eigen::AMDOrdering<int>> ldlt;
  // The last factorisation: its values of P and A, regularisation and working set.
  bool factored = false;
  Vector P_val, A_val;
  double reg = 0.0;
  Eigen::Matrix<unsigned char, Eigen::Dynamic, 1> base;
};

namespace {

// Checks a CSC pattern: colptr (cols + 1) nondecreasing from 0 to nnz, row indices in [0, rows),
// strictly increasing in each column; upper: no entry below the diagonal.
int check_csc(int rows, int cols, const int *colptr, const int *rowind, int nnz, bool upper) {
  if (colptr[0] != 0 || colptr[cols] != nnz) return JISMPC_ERR_STRUCTURE;
  for (int j = 0; j < cols; ++j) {
    if (colptr[j + 1] < colptr[j]) return JISMPC_ERR_STRUCTURE;
    for (int k = colptr[j]; k < colptr[j + 1]; ++k) {
      if (rowind[k] < 0 || rowind[k] >= rows || (upper && rowind[k] > j)) return JISMPC_ERR_STRUCTURE;
      if (k > colptr[j] && rowind[k] <= rowind[k - 1]) return JISMPC_ERR_STRUCTURE;
    }
  }
  return JISMPC_OK;
}

// The pattern of the upper triangle of [P A^T; A -I], with the slots of P's, A's and the diagonal's values.
void build_pattern(jismpc_kkt &s) {
  const int n = s.n, m = s.m, N = n + m;
  std::vector<Eigen::Triplet<double, int>> entries;
  entries.reserve(s.P_rowind.size() + s.A_rowind.size() + N);
  for (int j = 0; j < n; ++j) {
    for (int k = s.P_colptr[j]; k < s.P_colptr[j + 1]; ++k) entries.emplace_back(s.P_rowind[k], j, 1.0);
    entries.emplace_back(j, j, 0.0);  // the diagonal is always stored (regularisation)
  }
  for (int j = 0; j < n; ++j) {
    for (int k = s.A_colptr[j]; k < s.A_colptr[j + 1]; ++k) entries.emplace_back(j, n + s.A_rowind[k], 1.0);
  }
  for (int i = 0; i < m; ++i) entries.emplace_back(n + i, n + i, 0.0);
  s.K.resize(N, N);
  s.K.setFromTriplets(entries.begin(), entries.end());  // duplicates (P's diagonal) are summed
  s.K.makeCompressed();
  auto slot = [&](int r, int c) -> Index {
    const int *begin = s.K.innerIndexPtr() + s.K.outerIndexPtr()[c];
    const int *end = s.K.innerIndexPtr() + s.K.outerIndexPtr()[c + 1];
    return std::lower_bound(begin, end, r) - s.K.innerIndexPtr();
  };
  s.P_slot.resize(s.P_rowind.size());
  for (int j = 0; j < n; ++j) {
    for (int k = s.P_colptr[j]; k < s.P_colptr[j + 1]; ++k) s.P_slot[k] = slot(s.P_rowind[k], j);
  }
  s.A_slot.resize(s.A_rowind.size());
  for (int j = 0; j < n; ++j) {
    for (int k = s.A_colptr[j]; k < s.A_colptr[j + 1]; ++k) s.A_slot[k] = slot(j, n + s.A_rowind[k]);
  }
  s.diag_slot.resize(N);
  for (int j = 0; j < N; ++j) s.diag_slot[j] = slot(j, j);
}

// A's rows (CSR) from its CSC pattern.
void build_rows(jismpc_kkt &s) {
  const int n = s.n, m = s.m;
  s.A_rowptr = jismpc_kkt::Ints::Zero(m + 1);
  for (Index k = 0; k < s.A_rowind.size(); ++k) ++s.A_rowptr[s.A_rowind[k] + 1];
  for (int r = 0; r < m; ++r) s.A_rowptr[r + 1] += s.A_rowptr[r];
  s.A_colind.resize(s.A_rowind.size());
  s.A_rowval.resize(s.A_rowind.size());
  jismpc_kkt::Ints next = s.A_rowptr.head(m);
  for (int j = 0; j < n; ++j) {
    for (int k = s.A_colptr[j]; k < s.A_colptr[j + 1]; ++k) {
      const int at = next[s.A_rowind[k]]++;
      s.A_colind[at] = j;
      s.A_rowval[at] = k;
    }
  }
}

// Writes the regularised KKT values of (P, A, active) into K and factorises it; keeps them as the base.
int factorize(jismpc_kkt &s, const double *P, const double *A, const unsigned char *active, double reg) {
  const int n = s.n, m = s.m;
  s.factored = false;
  double *K = s.K.valuePtr();
  std::fill(K, K + s.K.nonZeros(), 0.0);
  for (Index k = 0; k < s.P_slot.size(); ++k) K[s.P_slot[k]] += P[k];
  for (int j = 0; j < n; ++j) K[s.diag_slot[j]] += reg;
  for (int j = 0; j < n; ++j) {
    for (int k = s.A_colptr[j]; k < s.A_colptr[j + 1]; ++k) {
      if (active[s.A_rowind[k]]) K[s.A_slot[k]] = A[k];
    }
  }
  for (int r = 0; r < m; ++r) K[s.diag_slot[n + r]] = active[r] ? -reg : -1.0;
  s.ldlt.factorize(s.K);
  if (s.ldlt.info() != Eigen::Success) return JISMPC_ERR_SINGULAR;
  if (P != s.P_val.data()) s.P_val = ConstVectorMap(P, s.P_rowind.size());
  if (A != s.A_val.data()) s.A_val = ConstVectorMap(A, s.A_rowind.size());
  s.reg = reg;
  s.base = Eigen::Map<const Eigen::Matrix<unsigned char, Eigen::Dynamic, 1>>(active, m);
  s.factored = true;
  return JISMPC_OK;
}

// The regularised KKT matrix of a working set `active` applied through the base factorisation and a
// low-rank correction: K_active = K_base + U M U^T with, per changed row r (sign +1 added, -1 dropped),
// a column sign A_r^T (x part) and a column e_{n+r}, M = [0 I; I diag(sign (1 - reg))].
// K_active^{-1} = K^{-1} - Y (M^{-1} + U^T Y)^{-1} U^T K^{-1}, Y = K^{-1} U (Woodbury).
struct LowRank {
  const jismpc_kkt &s;
  jismpc_kkt::Ints rows;  // the changed rows
  Vector sign;            // +1 added, -1 dropped
  Matrix Y;
  Eigen::PartialPivLU<Matrix> cap;

  LowRank(const jismpc_kkt &kkt, const unsigned char *active) : s(kkt) {
    Index c = 0;
    for (int r = 0; r < s.m; ++r) c += active[r] != s.base[r];
    rows.resize(c);
    sign.resize(c);
    for (int r = 0, j = 0; r < s.m; ++r) {
      if (active[r] != s.base[r]) {
        rows[j] = r;
        sign[j++] = active[r] ? 1.0 : -1.0;
      }
    }
    const Index N = s.n + s.m;
    if (c == 0) return;
    Matrix U = Matrix::Zero(N, 2 * c);
    for (Index j = 0; j < c; ++j) {
      const int r = rows[j];
      for (int k = s.A_rowptr[r]; k < s.A_rowptr[r + 1]; ++k) U(s.A_colind[k], j) = sign[j] * s.A_val[s.A_rowval[k]];
      U(s.n + r, c + j) = 1.0;
    }
    Y = s.ldlt.solve(U);
    for (Index j = 0; j < c; ++j) {  // an added row is decoupled in the base: K^{-1} e = -e exactly
      if (sign[j] > 0) {
        Y.col(c + j).setZero();
        Y(s.n + rows[j], c + j) = -1.0;
      }
    }
    Matrix C = Matrix::Zero(2 * c, 2 * c);  // M^{-1} = [-diag(sign (1 - reg)) I; I 0]
    for (Index j = 0; j < c; ++j) {
      C(j, j) = -sign[j] * (1.0 - s.reg);
      C(j, c + j) = C(c + j, j) = 1.0;
    }
    for (Index col = 0; col < 2 * c; ++col) C.col(col) += project(Y.col(col));
    cap.compute(C);
  }

  // U^T z.
  template <class V>
  Vector project(const V &z) const {
    const Index c = static_cast<Index>(rows.size());
    Vector t(2 * c);
    for (Index j = 0; j < c; ++j) {
      const int r = rows[j];
      double dot = 0.0;
      for (int k = s.A_rowptr[r]; k < s.A_rowptr[r + 1]; ++k) dot += s.A_val[s.A_rowval[k]] * z[s.A_colind[k]];
      t[j] = sign[j] * dot;
      t[c + j] = z[s.n + r];
    }
    return t;
  }

  Vector solve(const Vector &rhs) const {
    Vector z = s.ldlt.solve(rhs);
    if (rows.size() > 0) z.noalias() -= Y * cap.solve(project(z));
    return z;
  }
};

// out = [P A_a^T; A_a 0] z (unregularised), the inactive rows giving -y_i.
void multiply(const jismpc_kkt &s, const double *P, const double *A, const unsigned char *active,
              const Vector &z, Vector &out) {
  const int n = s.n;
  out.setZero();
  for (int j = 0; j < n; ++j) {
    for (int k = s.P_colptr[j]; k < s.P_colptr[j + 1]; ++k) {
      const int i = s.P_rowind[k];
      out[i] += P[k] * z[j];
      if (i != j) out[j] += P[k] * z[i];
    }
    for (int k = s.A_colptr[j]; k < s.A_colptr[j + 1]; ++k) {
      const int r = s.A_rowind[k];
      if (!active[r]) continue;
      out[n + r] += A[k] * z[j];
      out[j] += A[k] * z[n + r];
    }
  }
  for (int r = 0; r < s.m; ++r) {
    if (!active[r]) out[n + r] = -z[n + r];
  }
}

// Solves the working-set system through `op` (the base factorisation, corrected), refines against the
// unregularised system of the stored values and writes x, y (y exactly zero off the working set).
int finish(const jismpc_kkt &s, const double *q, const double *b, const unsigned char *active, int refine,
           const LowRank &op, double *x, double *y) {
  const int n = s.n, m = s.m, N = n + m;
  Vector rhs(N), residual(N);
  for (int j = 0; j < n; ++j) rhs[j] = -q[j];
  for (int r = 0; r < m; ++r) rhs[n + r] = active[r] ? b[r] : 0.0;
  Vector z = op.solve(rhs);
  for (int it = 0; it < refine; ++it) {  // iterative refinement against the unregularised system
    multiply(s, s.P_val.data(), s.A_val.data(), active, z, residual);
    residual = rhs - residual;
    z += op.solve(residual);
  }
  if (!z.allFinite()) return JISMPC_ERR_SINGULAR;
  std::copy(z.data(), z.data() + n, x);
  for (int r = 0; r < m; ++r) y[r] = active[r] ? z[n + r] : 0.0;
  return JISMPC_OK;
}

// Checks a working set and its right-hand sides.
int check_active(const jismpc_kkt &s, const double *q, const double *b, const unsigned char *active) {
  if (int st = require_finite(q, s.n)) return st;
  for (int r = 0; r < s.m; ++r) {
    if (active[r] > 1) return JISMPC_ERR_ARGUMENT;
    if (active[r] && !std::isfinite(b[r])) return JISMPC_ERR_NONFINITE;
  }
  return JISMPC_OK;
}

}  // namespace

extern "C" {

int jismpc_kkt_create(int n, int m, const int *P_colptr, const int *P_rowind, int P_nnz, const int *A_colptr,
                      const int *A_rowind, int A_nnz, jismpc_kkt **out) {
  return guarded([&] {
    if (int s = require_pointers({P_colptr, A_colptr, out})) return s;
    if (int s = require_sizes({n, m})) return s;
    if (P_nnz < 0 || A_nnz < 0) return JISMPC_ERR_SIZE;
    if ((P_nnz > 0 && !P_rowind) || (A_nnz > 0 && !A_rowind)) return JISMPC_ERR_NULL;
    if (int s = check_csc(n, n, P_colptr, P_rowind, P_nnz, true)) return s;
    if (int s = check_csc(m, n, A_colptr, A_rowind, A_nnz, false)) return s;
    auto s = std::make_unique<jismpc_kkt>();
    s->n = n;
    s->m = m;
    s->P_colptr = Eigen::Map<const jismpc_kkt::Ints>(P_colptr, n + 1);
    s->P_rowind = Eigen::Map<const jismpc_kkt::Ints>(P_rowind, P_nnz);
    s->A_colptr = Eigen::Map<const jismpc_kkt::Ints>(A_colptr, n + 1);
    s->A_rowind = Eigen::Map<const jismpc_kkt::Ints>(A_rowind, A_nnz);
    build_pattern(*s);
    build_rows(*s);
    s->ldlt.analyzePattern(s->K);
    if (s->ldlt.info() != Eigen::Success) return JISMPC_ERR_INTERNAL;
    *out = s.release();
    return JISMPC_OK;
  });
}

void jismpc_kkt_destroy(jismpc_kkt *kkt) { delete kkt; }

int jismpc_kkt_solve(jismpc_kkt *kkt, const double *P, const double *q, const double *A, const double *b,
                     const unsigned char *active, double reg, int refine, double *x, double *y) {
  return guarded([&] {
    if (int s = require_pointers({kkt, q, b, active, x, y})) return s;
    jismpc_kkt &s = *kkt;
    if ((s.P_rowind.size() > 0 && !P) || (s.A_rowind.size() > 0 && !A)) return JISMPC_ERR_NULL;
    if (int st = require_positive({reg})) return st;
    if (refine < 0) return JISMPC_ERR_ARGUMENT;
    if (int st = require_finite(P, s.P_rowind.size())) return st;
    if (int st = require_finite(A, s.A_rowind.size())) return st;
    if (int st = check_active(s, q, b, active)) return st;
    if (int st = factorize(s, P, A, active, reg)) return st;
    return finish(s, q, b, active, refine, LowRank(s, active), x, y);
  });
}

int jismpc_kkt_resolve(jismpc_kkt *kkt, const double *q, const double *b, const unsigned char *active, int refine,
                       int max_changes, double *x, double *y) {
  return guarded([&] {
    if (int st = require_pointers({kkt, q, b, active, x, y})) return st;
    jismpc_kkt &s = *kkt;
    if (!s.factored || refine < 0 || max_changes < 0) return JISMPC_ERR_ARGUMENT;
    if (int st = check_active(s, q, b, active)) return st;
    int changes = 0;
    for (int r = 0; r < s.m; ++r) changes += active[r] != s.base[r];
    if (changes > max_changes) {
      if (int st = factorize(s, s.P_val.data(), s.A_val.data(), active, s.reg)) return st;
    }
    return finish(s, q, b, active, refine, LowRank(s, active), x, y);
  });
}

int jismpc_kkt_update(jismpc_kkt *kkt, const double *P, const double *q, const double *A, const double *b,
                      const unsigned char *active, double reg, double tol, int max_refine, int max_changes,
                      double *x, double *y, int *info) {
  return guarded([&] {
    if (int st = require_pointers({kkt, q, b, active, x, y, info})) return st;
    jismpc_kkt &s = *kkt;
    const int n = s.n, m = s.m, N = n + m;
    if ((s.P_rowind.size() > 0 && !P) || (s.A_rowind.size() > 0 && !A)) return JISMPC_ERR_NULL;
    if (int st = require_positive({reg, tol})) return st;
    if (max_refine < 1 || max_changes < 0) return JISMPC_ERR_ARGUMENT;
    if (int st = require_finite(P, s.P_rowind.size())) return st;
    if (int st = require_finite(A, s.A_rowind.size())) return st;
    if (int st = check_active(s, q, b, active)) return st;
    Vector rhs(N), residual(N);
    for (int j = 0; j < n; ++j) rhs[j] = -q[j];
    for (int r = 0; r < m; ++r) rhs[n + r] = active[r] ? b[r] : 0.0;
    // targets per part: the stationarity rows against q's scale, the working-set rows against b's
    const double target_x = tol * (1.0 + rhs.head(n).lpNorm<Eigen::Infinity>());
    const double target_y = tol * (1.0 + rhs.tail(m).lpNorm<Eigen::Infinity>());
    // Refinement through `op` against the system of (P, A, active): steps taken, or -1 when it would not
    // reach the target within max_refine steps (judged from the contraction of the last two).
    auto refine = [&](const LowRank &op, Vector &z) -> int {
      z = op.solve(rhs);
      double last = 0.0;
      for (int it = 0;; ++it) {
        multiply(s, P, A, active, z, residual);
        residual = rhs - residual;
        const double norm = std::max(residual.head(n).lpNorm<Eigen::Infinity>() / target_x,
                                     residual.tail(m).lpNorm<Eigen::Infinity>() / target_y);
        if (!std::isfinite(norm)) return -1;
        if (norm <= 1.0) return it;
        if (it == max_refine) return -1;
        if (it > 0) {
          const double rate = norm / last;
          if (rate >= 0.5 || it + std::log(1.0 / norm) / std::log(rate) > max_refine) return -1;
        }
        last = norm;
        z += op.solve(residual);
      }
    };
    int changes = 0;
    if (s.factored && s.reg == reg) {
      for (int r = 0; r < m; ++r) changes += active[r] != s.base[r];
    }
    Vector z;
    int steps = -1;
    info[0] = 0;
    if (s.factored && s.reg == reg && changes <= max_changes) steps = refine(LowRank(s, active), z);
    if (steps < 0) {
      if (int st = factorize(s, P, A, active, reg)) return st;
      info[0] = 1;
      steps = refine(LowRank(s, active), z);
    }
    info[1] = steps;
    if (!z.allFinite()) return JISMPC_ERR_SINGULAR;
    std::copy(z.data(), z.data() + n, x);
    for (int r = 0; r < m; ++r) y[r] = active[r] ? z[n + r] : 0.0;
    return JISMPC_OK;
  });
}

}  // extern "C"
