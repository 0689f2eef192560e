// Input validation shared by the C entry points, and the guard that keeps exceptions inside.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <initializer_list>

#include "jismpc_core.h"

namespace jismpc {

using Index = Eigen::Index;
using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;
using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using MatrixMap = Eigen::Map<Matrix>;
using ConstMatrixMap = Eigen::Map<const Matrix>;
using VectorMap = Eigen::Map<Vector>;
using ConstVectorMap = Eigen::Map<const Vector>;
using ConstRowMajorMap = Eigen::Map<const RowMajorMatrix>;

// Runs an entry point's body; any C++ exception becomes JISMPC_ERR_INTERNAL.
template <class Body>
int guarded(Body &&body) noexcept {
  try {
    return body();
  } catch (...) {
    return JISMPC_ERR_INTERNAL;
  }
}

inline int require_pointers(std::initializer_list<const void *> pointers) {
  for (const void *p : pointers) {
    if (p == nullptr) return JISMPC_ERR_NULL;
  }
  return JISMPC_OK;
}

inline int require_sizes(std::initializer_list<int> sizes) {
  for (int n : sizes) {
    if (n <= 0) return JISMPC_ERR_SIZE;
  }
  return JISMPC_OK;
}

// Scalars: non-finite values are JISMPC_ERR_NONFINITE, finite values <= 0 JISMPC_ERR_ARGUMENT.
inline int require_positive(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return JISMPC_ERR_NONFINITE;
  }
  for (double v : values) {
    if (v <= 0.0) return JISMPC_ERR_ARGUMENT;
  }
  return JISMPC_OK;
}

inline int require_finite(std::initializer_list<double> values) {
  for (double v : values) {
    if (!std::isfinite(v)) return JISMPC_ERR_NONFINITE;
  }
  return JISMPC_OK;
}

inline int require_finite(const double *x, Index n) {
  for (Index k = 0; k < n; ++k) {
    if (!std::isfinite(x[k])) return JISMPC_ERR_NONFINITE;
  }
  return JISMPC_OK;
}

// A column-major C x C matrix must have an exactly zero strict upper triangle.
inline int require_lower_triangular(const double *A, Index C) {
  for (Index i = 1; i < C; ++i) {
    for (Index a = 0; a < i; ++a) {
      if (A[a + C * i] != 0.0) return JISMPC_ERR_STRUCTURE;
    }
  }
  return JISMPC_OK;
}

}  // namespace jismpc
