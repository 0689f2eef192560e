// The library's version and the meaning of its status codes.
#include "jismpc_core.h"

extern "C" {

const char *jismpc_core_version(void) { return JISMPC_VERSION; }

const char *jismpc_status_message(int status) {
  switch (status) {
    case JISMPC_OK:
      return "ok";
    case JISMPC_ERR_NULL:
      return "a required buffer pointer is NULL";
    case JISMPC_ERR_SIZE:
      return "bad size: C, m, nv must be > 0, N >= 0, H >= C and nnz must match the mask";
    case JISMPC_ERR_ARGUMENT:
      return "bad argument: delta and eta must be > 0, mask entries 0 or 1";
    case JISMPC_ERR_NONFINITE:
      return "non-finite input (NaN or infinity)";
    case JISMPC_ERR_STRUCTURE:
      return "bad structure: K and M must be lower triangular, J zero outside its mask";
    case JISMPC_ERR_SINGULAR:
      return "singular system: M has a zero diagonal entry or the solve overflowed";
    case JISMPC_ERR_INTERNAL:
      return "internal error in the C++ core (exception caught, e.g. out of memory)";
    default:
      return "unknown status code";
  }
}

}  // extern "C"
