// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_CHECK_H_
#define RISE_CORE_CHECK_H_

#include <sstream>

namespace rise::internal {

// Collects the streamed context of a failed RISE_CHECK and aborts with file:line
// when destroyed. Only for broken invariants (bugs), never for user input.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition);
  [[noreturn]] ~CheckFailure();
  template <typename T>
  CheckFailure& operator<<(const T& value) {
    stream_ << value;
    return *this;
  }

 private:
  std::ostringstream stream_;
};

// Lets `RISE_CHECK(c) << ...` be an expression of type void.
struct Voidify {
  void operator&(const CheckFailure&) {}
};

}  // namespace rise::internal

// Aborts with file:line and the streamed context when `condition` is false.
#define RISE_CHECK(condition) \
  (condition) ? (void)0       \
              : ::rise::internal::Voidify() & ::rise::internal::CheckFailure(__FILE__, __LINE__, #condition)

// RISE_CHECK in debug builds only, for hot loops.
#ifdef NDEBUG
#define RISE_DCHECK(condition) \
  true ? (void)0 : ::rise::internal::Voidify() & ::rise::internal::CheckFailure(__FILE__, __LINE__, #condition)
#else
#define RISE_DCHECK(condition) RISE_CHECK(condition)
#endif

#endif  // RISE_CORE_CHECK_H_
