// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_CORE_STATUS_H_
#define RISE_CORE_STATUS_H_

#include <optional>
#include <string>
#include <utility>

#include "rise/core/check.h"

namespace rise {

// Outcome of an operation that can fail on user input (files, flags, options,
// data). Bugs use RISE_CHECK instead; Status never aborts.
class Status {
 public:
  enum class Code { kOk, kInvalidArgument, kIoError, kParseError, kNumerical };

  Status() = default;  // OK.
  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string m) { return Status(Code::kInvalidArgument, std::move(m)); }
  static Status IoError(std::string m) { return Status(Code::kIoError, std::move(m)); }
  static Status ParseError(std::string m) { return Status(Code::kParseError, std::move(m)); }
  static Status Numerical(std::string m) { return Status(Code::kNumerical, std::move(m)); }

  bool ok() const { return code_ == Code::kOk; }
  Code code() const { return code_; }
  // Human-readable, self-contained: names file, line, expected and found where relevant.
  const std::string& message() const { return message_; }

 private:
  Status(Code code, std::string message) : code_(code), message_(std::move(message)) {}
  Code code_ = Code::kOk;
  std::string message_;
};

// A value or the Status that explains why there is none.
template <typename T>
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}             // NOLINT: implicit by design.
  Result(Status status) : status_(std::move(status)) {      // NOLINT: implicit by design.
    RISE_CHECK(!status_.ok()) << "Result constructed from an OK status without a value";
  }
  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }
  const T& value() const& { RISE_CHECK(ok()) << status_.message(); return *value_; }
  T& value() & { RISE_CHECK(ok()) << status_.message(); return *value_; }
  T&& value() && { RISE_CHECK(ok()) << status_.message(); return std::move(*value_); }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  std::optional<T> value_;
  Status status_;
};

}  // namespace rise

#endif  // RISE_CORE_STATUS_H_
