// The lifted (non-condensed) QP: the per-iteration values of the dynamics rows (7), (9).
#include "checks.hpp"

using namespace jismpc;

extern "C" {

int jismpc_lifted_dynamics(int C, int m, int nv, double delta, const double *J, const double *d,
                           const double *rd0, const unsigned char *mask, int nnz, double *values,
                           double *b) {
  return guarded([&] {
    if (int s = require_pointers({J, d, rd0, mask, values, b})) return s;
    if (int s = require_sizes({C, m, nv})) return s;
    if (int s = require_positive({delta})) return s;
    const Index steps = C, rows = m, cols = nv;
    if (int s = require_finite(J, steps * rows * cols)) return s;
    if (int s = require_finite(d, steps * rows)) return s;
    if (int s = require_finite(rd0, rows)) return s;
    Index count = 0;
    for (Index k = 0; k < rows * cols; ++k) {
      if (mask[k] > 1) return JISMPC_ERR_ARGUMENT;
      count += mask[k];
    }
    if (static_cast<Index>(nnz) != steps * count) return JISMPC_ERR_SIZE;
    // J_i(r, c) is at J[c + nv (r + m i)] (row-major per step); mask(r, c) at mask[c + nv r].
    for (Index i = 0; i < steps; ++i) {
      const double *Ji = J + i * rows * cols;
      for (Index r = 0; r < rows; ++r) {
        for (Index c = 0; c < cols; ++c) {
          if (!mask[c + cols * r] && Ji[c + cols * r] != 0.0) return JISMPC_ERR_STRUCTURE;
        }
      }
    }
    // CSC order: columns (i, c) in turn, rows r ascending within a column.
    double *out = values;
    for (Index i = 0; i < steps; ++i) {
      const double *Ji = J + i * rows * cols;
      for (Index c = 0; c < cols; ++c) {
        for (Index r = 0; r < rows; ++r) {
          if (mask[c + cols * r]) *out++ = -delta * Ji[c + cols * r];
        }
      }
    }
    for (Index i = 0; i < steps; ++i) {
      for (Index r = 0; r < rows; ++r) b[r + rows * i] = delta * d[r + rows * i] + (i == 0 ? rd0[r] : 0.0);
    }
    return JISMPC_OK;
  });
}

}  // extern "C"
