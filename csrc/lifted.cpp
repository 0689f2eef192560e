// The lifted (non-condensed) QP: the per-iteration values of the dynamics rows (7), (9).
#include "checks.hpp"

#include <cstdint>
#include <cstring>

using namespace jismpc;

namespace {

// Checks shared by the lifted kernels: the step inputs present, C, m, nv, delta positive, d and rd0 finite.
int check_steps(int C, int m, int nv, double delta, const double *J, const double *d, const double *rd0,
                const unsigned char *mask) {
  if (int s = require_pointers({J, d, rd0, mask})) return s;
  if (int s = require_sizes({C, m, nv})) return s;
  if (int s = require_positive({delta})) return s;
  if (int s = require_finite(d, static_cast<Index>(C) * m)) return s;
  return require_finite(rd0, m);
}

// jismpc_lifted_dynamics' checks: check_steps, J (C steps of m x nv) finite; mask 0/1 with C x its ones = nnz;
// J zero outside the mask.
int check_dynamics(int C, int m, int nv, double delta, const double *J, const double *d, const double *rd0,
                   const unsigned char *mask, int nnz) {
  if (int s = check_steps(C, m, nv, delta, J, d, rd0, mask)) return s;
  const Index steps = C, rows = m, cols = nv;
  if (int s = require_finite(J, steps * rows * cols)) return s;
  Index count = 0;
  for (Index k = 0; k < rows * cols; ++k) {
    if (mask[k] > 1) return JISMPC_ERR_ARGUMENT;
    count += mask[k];
  }
  if (static_cast<Index>(nnz) != steps * count) return JISMPC_ERR_SIZE;
  // J_i(r, c) is at J[c + nv (r + m i)] (row-major per step); mask(r, c) at mask[c + nv r].
  for (Index i = 0; i < steps; ++i) {
    const double *Ji = J + i * rows * cols;
    for (Index k = 0; k < rows * cols; ++k) {
      if (!mask[k] && Ji[k] != 0.0) return JISMPC_ERR_STRUCTURE;
    }
  }
  return JISMPC_OK;
}

// (7): CSC values of blkdiag(-delta J_i) on the mask and the velocity rows' right-hand sides.
void write_dynamics(Index C, Index m, Index nv, double delta, const double *J, const double *d, const double *rd0,
                    const unsigned char *mask, double *values, double *b) {
  double *out = values;  // CSC order: columns (i, c) in turn, rows r ascending within a column
  for (Index i = 0; i < C; ++i) {
    const double *Ji = J + i * m * nv;
    for (Index c = 0; c < nv; ++c) {
      for (Index r = 0; r < m; ++r) {
        if (mask[c + nv * r]) *out++ = -delta * Ji[c + nv * r];
      }
    }
  }
  for (Index i = 0; i < C; ++i) {
    for (Index r = 0; r < m; ++r) b[r + m * i] = delta * d[r + m * i] + (i == 0 ? rd0[r] : 0.0);
  }
}

// jismpc_lifted_fill on its arguments' struct.
int fill(const jismpc_lifted_fill_args &a) {
  const int C = a.C, m = a.m, m_pos = a.m_pos, nv = a.nv, nnz = a.nnz;
  const double delta = a.delta;
  const double *J = a.J, *d = a.d, *rd0 = a.rd0, *p0 = a.p0, *w = a.w, *W_pos = a.W_pos, *W_vel = a.W_vel,
               *target_pos = a.target_pos, *target_vel = a.target_vel;
  const unsigned char *mask = a.mask;
  double *values = a.values, *b_vel = a.b_vel, *b_pos = a.b_pos, *q_pos = a.q_pos, *q_vel = a.q_vel, *V = a.V,
         *P = a.P;
  if (int s = require_pointers({p0, w, W_pos, W_vel, target_pos, target_vel, values, b_vel, b_pos, q_pos, q_vel,
                                V, P}))
    return s;
  if (int s = check_steps(C, m, nv, delta, J, d, rd0, mask)) return s;
  if (m_pos <= 0 || m_pos > m) return JISMPC_ERR_SIZE;
  const Index steps = C, rows = m, pos = m_pos, cols = nv;
  // tracking terms q = -W * target on the states; their finiteness is W's and the targets' (a product of
  // finite values overflowing is reported as non-finite too)
  bool bad_q = false;
  for (Index k = 0; k < steps * pos; ++k) bad_q |= !std::isfinite(q_pos[k] = -W_pos[k] * target_pos[k]);
  for (Index k = 0; k < steps * rows; ++k) bad_q |= !std::isfinite(q_vel[k] = -W_vel[k] * target_vel[k]);
  if (bad_q) return JISMPC_ERR_NONFINITE;
  if (int s = require_finite(p0, pos)) return s;
  if (int s = require_finite(w, steps * cols)) return s;
  // the mask's entries in a step's CSC order (columns in turn, rows ascending) and a row-major bit mask of
  // the entries off it: kept between calls and rebuilt only when the mask changes (a controller passes
  // the same one at every step); Eigen, not std::vector, whose instances the library would export
  using Indices = Eigen::Matrix<int, Eigen::Dynamic, 1>;
  using Bytes = Eigen::Matrix<unsigned char, Eigen::Dynamic, 1>;
  using Bits = Eigen::Matrix<std::uint64_t, Eigen::Dynamic, 1>;
  static thread_local Indices on;
  static thread_local Bits off;  // |x|'s bits (all but the sign) off the mask, 0 on it
  static thread_local Bytes seen;  // the mask the lists are of
  static thread_local Index seen_cols = 0, count = 0;
  const Index size = rows * cols;
  if (seen_cols != cols || seen.size() != size || std::memcmp(seen.data(), mask, static_cast<size_t>(size)) != 0) {
    seen_cols = 0;  // invalid until rebuilt
    on.resize(size);
    off.resize(size);
    count = 0;
    for (Index k = 0; k < size; ++k) {
      if (mask[k] > 1) return JISMPC_ERR_ARGUMENT;
      off[k] = mask[k] ? 0 : ~(std::uint64_t{1} << 63);
    }
    for (Index c = 0; c < cols; ++c) {
      for (Index r = 0; r < rows; ++r) {
        if (mask[c + cols * r]) on[count++] = static_cast<int>(c + cols * r);
      }
    }
    seen = Eigen::Map<const Bytes>(mask, size);
    seen_cols = cols;
  }
  if (static_cast<Index>(nnz) != steps * count) return JISMPC_ERR_SIZE;
  // per step, J_i read row by row: zero off the mask (x != 0 or NaN is a nonzero bit of |x|), and the
  // task accelerations J_i w_i + d_i (over every entry: J_i's others are zero); those finite (w and d
  // are) prove J_i finite on the mask, else it is checked entry by entry (a product may have
  // overflowed). Then (7)'s values -delta J_i in CSC order, and the warm start (7)-(9): the states the
  // accelerations w reach from (rd0, p0).
  const Index block = rows * cols;
  static thread_local Vector acc;
  if (acc.size() < rows) acc.resize(rows);
  const std::uint64_t *off_bits = off.data();
  const int *on_k = on.data();
  const double *V_prev = rd0, *P_prev = p0;
  for (Index i = 0; i < steps; ++i) {
    const double *Ji = J + i * block, *wi = w + i * cols, *di = d + i * rows;
    double *values_i = values + i * count, *Vi = V + i * rows, *Pi = P + i * pos;
    std::uint64_t nonzero = 0;
    for (Index k = 0; k < block; ++k) {
      std::uint64_t bits;
      std::memcpy(&bits, Ji + k, sizeof bits);
      nonzero |= bits & off_bits[k];
    }
    if (nonzero) {
      for (Index k = 0; k < block; ++k) {
        if (off_bits[k] && !std::isfinite(Ji[k])) return JISMPC_ERR_NONFINITE;
      }
      return JISMPC_ERR_STRUCTURE;
    }
    acc.head(rows).noalias() = ConstRowMajorMap(Ji, rows, cols) * ConstVectorMap(wi, cols);
    bool finite = true;
    for (Index r = 0; r < rows; ++r) finite &= std::isfinite(acc[r] += di[r]);
    if (!finite) {
      for (Index n = 0; n < count; ++n) {
        if (!std::isfinite(Ji[on_k[n]])) return JISMPC_ERR_NONFINITE;
      }
    }
    for (Index n = 0; n < count; ++n) values_i[n] = -delta * Ji[on_k[n]];
    for (Index r = 0; r < rows; ++r) {
      Vi[r] = V_prev[r] + delta * acc[r];
      b_vel[r + rows * i] = delta * di[r] + (i == 0 ? rd0[r] : 0.0);
    }
    for (Index r = 0; r < pos; ++r) Pi[r] = P_prev[r] + 0.5 * delta * (V_prev[r] + Vi[r]);
    V_prev = Vi;
    P_prev = Pi;
  }
  // (9) position rows: P^{k+1} - delta/2 V^{k+1} = p0 + delta/2 rd0 at the first node, 0 after.
  for (Index k = 0; k < steps * pos; ++k) b_pos[k] = 0.0;
  for (Index r = 0; r < pos; ++r) b_pos[r] = p0[r] + 0.5 * delta * rd0[r];
  return JISMPC_OK;
}

}  // namespace

extern "C" {

int jismpc_lifted_dynamics(int C, int m, int nv, double delta, const double *J, const double *d,
                           const double *rd0, const unsigned char *mask, int nnz, double *values,
                           double *b) {
  return guarded([&] {
    if (int s = require_pointers({values, b})) return s;
    if (int s = check_dynamics(C, m, nv, delta, J, d, rd0, mask, nnz)) return s;
    write_dynamics(C, m, nv, delta, J, d, rd0, mask, values, b);
    return JISMPC_OK;
  });
}

int jismpc_lifted_fill(int C, int m, int m_pos, int nv, double delta, const double *J, const double *d,
                       const double *rd0, const double *p0, const unsigned char *mask, int nnz, const double *w,
                       const double *W_pos, const double *W_vel, const double *target_pos,
                       const double *target_vel, double *values, double *b_vel, double *b_pos, double *q_pos,
                       double *q_vel, double *V, double *P) {
  const jismpc_lifted_fill_args args = {C, m, m_pos, nv, delta, J, d, rd0, p0, mask, nnz, w, W_pos, W_vel,
                                        target_pos, target_vel, values, b_vel, b_pos, q_pos, q_vel, V, P};
  return guarded([&] { return fill(args); });
}

int jismpc_lifted_fill_packed(const jismpc_lifted_fill_args *args) {
  return guarded([&] { return args ? fill(*args) : JISMPC_ERR_NULL; });
}

}  // extern "C"
