// SPDX-License-Identifier: BSD-3-Clause
#include "text_tokens.h"

#include <charconv>
#include <cmath>
#include <cstdlib>

namespace rise::internal {

bool IsSpace(char c) { return c == ' ' || c == '\n' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

bool Tokenizer::Next(std::string_view* token) {
  SkipSpace();
  if (pos_ == text_.size()) return false;
  const size_t begin = pos_;
  while (pos_ < text_.size() && !IsSpace(text_[pos_])) ++pos_;
  *token = text_.substr(begin, pos_ - begin);
  token_line_ = line_;
  return true;
}

bool Tokenizer::AtEnd() {
  SkipSpace();
  return pos_ == text_.size();
}

void Tokenizer::SkipSpace() {
  while (pos_ < text_.size() && IsSpace(text_[pos_])) {
    if (text_[pos_] == '\n') ++line_;
    ++pos_;
  }
}

std::string Quote(std::string_view token) {
  constexpr size_t kMax = 40;
  std::string s = "'";
  for (size_t i = 0; i < token.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    s += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (token.size() > kMax) s += "...";
  return s + "'";
}

bool ParseInt64(std::string_view token, std::int64_t* value) {
  const char* first = token.data();
  const char* last = token.data() + token.size();
  // from_chars rejects a leading '+'.
  if (first != last && *first == '+' && last - first > 1 && first[1] != '-') ++first;
  const auto [ptr, ec] = std::from_chars(first, last, *value);
  return ec == std::errc() && ptr == last;
}

bool ParseFiniteDouble(std::string_view token, double* value) {
  const char* first = token.data();
  const char* last = token.data() + token.size();
  if (first != last && *first == '+' && last - first > 1 && first[1] != '-') ++first;
  const auto [ptr, ec] = std::from_chars(first, last, *value, std::chars_format::general);
  if (ptr != last || first == last) return false;
  if (ec == std::errc::result_out_of_range) {
    // strtod returns +-HUGE_VAL only on overflow, which isfinite rejects.
    const std::string copy(first, last);
    *value = std::strtod(copy.c_str(), nullptr);
  } else if (ec != std::errc()) {
    return false;
  }
  return std::isfinite(*value);
}

}  // namespace rise::internal
