// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SRC_IO_TEXT_TOKENS_H_
#define RISE_SRC_IO_TEXT_TOKENS_H_

#include <cstdint>
#include <string>
#include <string_view>

namespace rise::internal {

// The text readers' shared pieces (BAL, pose graphs): one definition of a
// blank, of how a token is shown in an error, and of what parses as an
// integer or a finite number, so the readers cannot drift apart.

bool IsSpace(char c);  // ' ', '\n', '\t', '\r', '\v', '\f'.

// Splits a buffer into whitespace-separated tokens, tracking 1-based lines.
class Tokenizer {
 public:
  explicit Tokenizer(std::string_view text) : text_(text) {}

  // The next token, or false at the end of the text.
  bool Next(std::string_view* token);
  // Whether only whitespace is left.
  bool AtEnd();
  // Line of the last token returned (1 before the first).
  int token_line() const { return token_line_; }
  size_t remaining_bytes() const { return text_.size() - pos_; }

 private:
  void SkipSpace();

  std::string_view text_;
  size_t pos_ = 0;
  int line_ = 1;
  int token_line_ = 1;
};

// A token as shown in a message: quoted, at most 40 characters, control and
// non-ASCII bytes as '?' (binary garbage must not wreck a terminal).
std::string Quote(std::string_view token);

// The whole token as a decimal integer (optional sign, '+' too, which other
// writers emit); "1.5", "1e2", "" fail.
bool ParseInt64(std::string_view token, std::int64_t* value);

// The whole token as a finite double. from_chars is locale-independent and
// several times faster than strtod; it accepts "nan" and "inf", which the
// isfinite check then rejects. An underflow (1e-400) is a legitimate tiny
// value, an overflow an error; "" fails.
bool ParseFiniteDouble(std::string_view token, double* value);

}  // namespace rise::internal

#endif  // RISE_SRC_IO_TEXT_TOKENS_H_
