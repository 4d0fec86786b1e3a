// SPDX-License-Identifier: BSD-3-Clause
#include "rise/core/check.h"

#include <cstdio>
#include <cstdlib>

namespace rise::internal {

CheckFailure::CheckFailure(const char* file, int line, const char* condition) {
  stream_ << file << ":" << line << ": RISE_CHECK(" << condition << ") failed: ";
}

CheckFailure::~CheckFailure() {
  std::fprintf(stderr, "%s\n", stream_.str().c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace rise::internal
