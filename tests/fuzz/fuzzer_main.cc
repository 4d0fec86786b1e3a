// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer's entry point for one target, chosen at compile time
// (RISE_FUZZ_TARGET, one of the functions in fuzz_targets.h).
#include "fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return rise::fuzz::RISE_FUZZ_TARGET(data, size);
}
