// SPDX-License-Identifier: BSD-3-Clause
#include "rise/io/bal.h"

#include <bzlib.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "rise/core/check.h"
#include "rise/io/atomic_file.h"
#include "rise/model/bal_reprojection_factor.h"

#include "file_bytes.h"
#include "text_tokens.h"

namespace rise {
namespace {

namespace fs = std::filesystem;

using internal::ParseFiniteDouble;
using internal::ParseInt64;
using internal::Quote;
using internal::ReadWholeFile;
using internal::Tokenizer;

bool IsBzip2(const std::string& data) { return data.size() >= 3 && data.compare(0, 3, "BZh") == 0; }

Status CorruptBzip2(const fs::path& path, const std::string& detail) {
  return Status::ParseError(path.string() + ": corrupt bzip2 data (" + detail + ")");
}

// Decompresses every bzip2 stream in `in` (pbzip2 and `cat a.bz2 b.bz2` write
// several back to back). Trailing bytes that are not another stream are an
// error: the reader is whole-or-nothing.
Result<std::string> DecompressBzip2(const fs::path& path, const std::string& in) {
  std::string out;
  out.resize(std::max<size_t>(in.size() * 4, size_t{1} << 16));
  size_t in_pos = 0;
  size_t out_pos = 0;
  while (in_pos < in.size()) {
    if (in.size() - in_pos < 3 || in.compare(in_pos, 3, "BZh") != 0) {
      return CorruptBzip2(path, "trailing bytes after bzip2 stream end at byte " + std::to_string(in_pos));
    }
    bz_stream strm;
    std::memset(&strm, 0, sizeof(strm));
    if (BZ2_bzDecompressInit(&strm, /*verbosity=*/0, /*small=*/0) != BZ_OK) {
      return Status::IoError(path.string() + ": cannot initialise bzip2 decompression (out of memory?)");
    }
    int ret = BZ_OK;
    for (;;) {
      if (out_pos == out.size()) out.resize(out.size() * 2);
      // avail_in/avail_out are 32-bit: feed at most 1 GiB at a time.
      constexpr size_t kMaxStep = size_t{1} << 30;
      const size_t in_step = std::min(in.size() - in_pos, kMaxStep);
      const size_t out_step = std::min(out.size() - out_pos, kMaxStep);
      strm.next_in = const_cast<char*>(in.data() + in_pos);
      strm.avail_in = static_cast<unsigned int>(in_step);
      strm.next_out = &out[out_pos];
      strm.avail_out = static_cast<unsigned int>(out_step);
      ret = BZ2_bzDecompress(&strm);
      const size_t consumed = in_step - strm.avail_in;
      const size_t produced = out_step - strm.avail_out;
      in_pos += consumed;
      out_pos += produced;
      if (ret == BZ_STREAM_END) break;
      if (ret != BZ_OK) break;
      // BZ_OK with no input left and room in the output: the stream was cut.
      if (in_pos == in.size() && strm.avail_out > 0) {
        ret = BZ_UNEXPECTED_EOF;
        break;
      }
      if (consumed == 0 && produced == 0 && strm.avail_out > 0) {
        ret = BZ_DATA_ERROR;  // No progress with input and room: never loop forever.
        break;
      }
    }
    BZ2_bzDecompressEnd(&strm);
    switch (ret) {
      case BZ_STREAM_END:
        break;
      case BZ_UNEXPECTED_EOF:
        return CorruptBzip2(path, "truncated stream");
      case BZ_MEM_ERROR:
        return Status::IoError(path.string() + ": out of memory while decompressing bzip2 data");
      case BZ_DATA_ERROR_MAGIC:
        return CorruptBzip2(path, "bad stream header");
      case BZ_DATA_ERROR:
        return CorruptBzip2(path, "bad compressed block or checksum mismatch");
      default:
        return CorruptBzip2(path, "data error, code " + std::to_string(ret));
    }
  }
  out.resize(out_pos);
  return out;
}

// --------------------------------------------------------------- the parser

class BalParser {
 public:
  BalParser(const fs::path& path, std::string_view text) : path_(path.string()), tokens_(text) {}

  Result<BalProblem> Parse() {
    if (tokens_.AtEnd()) return Status::ParseError(path_ + ": empty file");

    std::int64_t counts[3];
    static const char* const kCountNames[3] = {"cameras", "points", "observations"};
    for (int i = 0; i < 3; ++i) {
      std::string_view token;
      if (!tokens_.Next(&token)) {
        return Error("unexpected end of file in the header: expected 3 non-negative integers (cameras, points, "
                     "observations), found " + std::to_string(i));
      }
      if (!ParseInt64(token, &counts[i])) {
        return Error(std::string("header: expected the number of ") + kCountNames[i] +
                     " (a non-negative integer), found " + Quote(token));
      }
      if (counts[i] < 0) {
        return Error(std::string("header: the number of ") + kCountNames[i] + " must be non-negative, found " +
                     Quote(token));
      }
      if (counts[i] > INT_MAX) {
        return Error(std::string("header: the number of ") + kCountNames[i] + " is too large, found " +
                     Quote(token));
      }
    }
    num_cameras_ = static_cast<int>(counts[0]);
    num_points_ = static_cast<int>(counts[1]);
    num_observations_ = static_cast<int>(counts[2]);
    if (num_observations_ > 0 && (num_cameras_ == 0 || num_points_ == 0)) {
      return Error("header: " + std::to_string(num_observations_) + " observations but " +
                   std::to_string(num_cameras_) + " cameras and " + std::to_string(num_points_) + " points");
    }

    BalProblem bal;
    // The counts are a claim: every value needs at least two bytes (a digit
    // and a separator), so never reserve more than the rest of the file could
    // hold; a lying header then fails at its end of file, not in the allocator.
    const std::uint64_t max_values = tokens_.remaining_bytes() / 2 + 1;
    bal.observations.reserve(std::min<std::uint64_t>(num_observations_, max_values / 4));
    bal.cameras.reserve(std::min<std::uint64_t>(9ull * num_cameras_, max_values));
    bal.points.reserve(std::min<std::uint64_t>(3ull * num_points_, max_values));

    for (int i = 0; i < num_observations_; ++i) {
      BalObservation obs;
      if (Status s = ReadIndex(i, 0, "camera", num_cameras_, &obs.camera); !s.ok()) return s;
      if (Status s = ReadIndex(i, 1, "point", num_points_, &obs.point); !s.ok()) return s;
      if (Status s = ReadObservationValue(i, 2, "x", &obs.x); !s.ok()) return s;
      if (Status s = ReadObservationValue(i, 3, "y", &obs.y); !s.ok()) return s;
      bal.observations.push_back(obs);
    }
    for (int i = 0; i < num_cameras_; ++i) {
      for (int j = 0; j < 9; ++j) {
        double v;
        if (Status s = ReadBlockValue("camera", i, num_cameras_, j, 9, &v); !s.ok()) return s;
        bal.cameras.push_back(v);
      }
    }
    for (int i = 0; i < num_points_; ++i) {
      for (int j = 0; j < 3; ++j) {
        double v;
        if (Status s = ReadBlockValue("point", i, num_points_, j, 3, &v); !s.ok()) return s;
        bal.points.push_back(v);
      }
    }
    if (!tokens_.AtEnd()) {
      std::string_view token;
      tokens_.Next(&token);
      return Error("trailing data after the last point (the header declares " + std::to_string(num_cameras_) +
                   " cameras, " + std::to_string(num_points_) + " points, " + std::to_string(num_observations_) +
                   " observations): found " + Quote(token));
    }
    return bal;
  }

 private:
  Status Error(const std::string& what) const {
    return Status::ParseError(path_ + ":" + std::to_string(tokens_.token_line()) + ": " + what);
  }

  Status EndOfFile(int missing, const char* block, int index, int count) const {
    return Error("unexpected end of file: expected " + std::to_string(missing) + " more value" +
                 (missing == 1 ? "" : "s") + " for " + block + " " + std::to_string(index) + " of " +
                 std::to_string(count));
  }

  // Token `field` (0 camera, 1 point) of observation `obs`.
  Status ReadIndex(int obs, int field, const char* what, int count, int* index) {
    std::string_view token;
    if (!tokens_.Next(&token)) return EndOfFile(4 - field, "observation", obs, num_observations_);
    std::int64_t v;
    if (!ParseInt64(token, &v)) {
      return Error("observation " + std::to_string(obs) + ": expected an integer " + what + " index, found " +
                   Quote(token));
    }
    if (v < 0 || v >= count) {
      return Error("observation " + std::to_string(obs) + ": " + what + " index " + std::string(token) +
                   ", but the header declares " + std::to_string(count) + " " + what + "s");
    }
    *index = static_cast<int>(v);
    return Status::Ok();
  }

  Status ReadObservationValue(int obs, int field, const char* what, double* value) {
    std::string_view token;
    if (!tokens_.Next(&token)) return EndOfFile(4 - field, "observation", obs, num_observations_);
    if (!ParseFiniteDouble(token, value)) {
      return Error("expected a finite number for observation " + std::to_string(obs) + " pixel " + what +
                   ", found " + Quote(token));
    }
    return Status::Ok();
  }

  Status ReadBlockValue(const char* block, int index, int count, int j, int dim, double* value) {
    std::string_view token;
    if (!tokens_.Next(&token)) return EndOfFile(dim - j, block, index, count);
    if (!ParseFiniteDouble(token, value)) {
      return Error(std::string("expected a finite number for ") + block + " " + std::to_string(index) +
                   " parameter " + std::to_string(j) + ", found " + Quote(token));
    }
    return Status::Ok();
  }

  std::string path_;
  Tokenizer tokens_;
  int num_cameras_ = 0;
  int num_points_ = 0;
  int num_observations_ = 0;
};

// ---------------------------------------------------------------- writing

// What ReadBal would reject, WriteBal refuses to write.
Status ValidateForWriting(const BalProblem& bal) {
  if (bal.cameras.size() % 9 != 0 || bal.points.size() % 3 != 0) {
    return Status::InvalidArgument("WriteBal: " + std::to_string(bal.cameras.size()) + " camera values and " +
                                   std::to_string(bal.points.size()) +
                                   " point values: must be multiples of 9 and 3");
  }
  if (bal.cameras.size() / 9 > INT_MAX || bal.points.size() / 3 > INT_MAX) {
    return Status::InvalidArgument("WriteBal: too many cameras or points for the BAL format");
  }
  for (int i = 0; i < bal.num_observations(); ++i) {
    const BalObservation& o = bal.observations[i];
    if (o.camera < 0 || o.camera >= bal.num_cameras() || o.point < 0 || o.point >= bal.num_points()) {
      return Status::InvalidArgument("WriteBal: observation " + std::to_string(i) + " refers to camera " +
                                     std::to_string(o.camera) + " and point " + std::to_string(o.point) + ", but there are " +
                                     std::to_string(bal.num_cameras()) + " cameras and " +
                                     std::to_string(bal.num_points()) + " points");
    }
    if (!std::isfinite(o.x) || !std::isfinite(o.y)) {
      return Status::InvalidArgument("WriteBal: observation " + std::to_string(i) + " is not finite");
    }
  }
  for (size_t k = 0; k < bal.cameras.size(); ++k) {
    if (!std::isfinite(bal.cameras[k])) {
      return Status::InvalidArgument("WriteBal: camera " + std::to_string(k / 9) + " parameter " +
                                     std::to_string(k % 9) + " is not finite");
    }
  }
  for (size_t k = 0; k < bal.points.size(); ++k) {
    if (!std::isfinite(bal.points[k])) {
      return Status::InvalidArgument("WriteBal: point " + std::to_string(k / 3) + " coordinate " +
                                     std::to_string(k % 3) + " is not finite");
    }
  }
  return Status::Ok();
}

// Appends "%.16e" of v. to_chars gives the same digits as printf without the
// locale (a decimal comma would make the file unreadable) and much faster.
void AppendDouble(double v, std::string* out) {
  char buf[64];
  const auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::scientific, 16);
  RISE_CHECK(ec == std::errc()) << "to_chars failed for " << v;
  out->append(buf, ptr);
}

void AppendInt(long long v, std::string* out) {
  char buf[32];
  const auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), v);
  RISE_CHECK(ec == std::errc());
  out->append(buf, ptr);
}

}  // namespace

Result<BalProblem> ReadBal(const fs::path& path) {
  Result<std::string> data = ReadWholeFile(path);
  if (!data.ok()) return data.status();
  if (IsBzip2(*data)) {
    Result<std::string> text = DecompressBzip2(path, *data);
    if (!text.ok()) return text.status();
    *data = std::move(*text);
  }
  return BalParser(path, *data).Parse();
}

Status WriteBal(const BalProblem& bal, const fs::path& path) {
  FileTransaction transaction;
  if (Status s = WriteBal(bal, path, &transaction); !s.ok()) return s;
  return transaction.Commit();
}

Status WriteBal(const BalProblem& bal, const fs::path& path, FileTransaction* transaction) {
  if (Status s = ValidateForWriting(bal); !s.ok()) return s;
  return transaction->Add(path, [&bal, &path](std::ostream& out) -> Status {
    // Format into a buffer and hand it over in large pieces: one ostream
    // call per megabyte instead of one per number.
    constexpr size_t kFlushBytes = size_t{1} << 20;
    std::string buf;
    buf.reserve(kFlushBytes + 256);
    auto maybe_flush = [&](bool force) {
      if (force || buf.size() >= kFlushBytes) {
        out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
        buf.clear();
      }
    };
    AppendInt(bal.num_cameras(), &buf);
    buf += ' ';
    AppendInt(bal.num_points(), &buf);
    buf += ' ';
    AppendInt(bal.num_observations(), &buf);
    buf += '\n';
    for (const BalObservation& o : bal.observations) {
      AppendInt(o.camera, &buf);
      buf += ' ';
      AppendInt(o.point, &buf);
      buf += ' ';
      AppendDouble(o.x, &buf);
      buf += ' ';
      AppendDouble(o.y, &buf);
      buf += '\n';
      maybe_flush(false);
    }
    for (const std::vector<double>* block : {&bal.cameras, &bal.points}) {
      for (const double v : *block) {
        AppendDouble(v, &buf);
        buf += '\n';
        maybe_flush(false);
      }
    }
    maybe_flush(true);
    return out ? Status::Ok() : Status::IoError(path.string() + ": write failed");
  });
}

BalProblemIds AddBalToProblem(const BalProblem& bal, const RobustKernel& kernel, Problem* problem) {
  RISE_CHECK(problem != nullptr);
  BalProblemIds ids;
  ids.cameras.reserve(bal.num_cameras());
  ids.points.reserve(bal.num_points());
  // Cameras first, then points: ids then follow the file, and solvers that
  // eliminate points find them in one contiguous block.
  for (int i = 0; i < bal.num_cameras(); ++i) {
    ids.cameras.push_back(problem->AddVariable(Manifold::kBalCamera, VariableRole::kCamera, bal.camera(i), 9));
  }
  for (int i = 0; i < bal.num_points(); ++i) {
    ids.points.push_back(problem->AddVariable(Manifold::kEuclidean, VariableRole::kPoint, bal.point(i), 3));
  }
  for (const BalObservation& o : bal.observations) {
    RISE_CHECK(o.camera >= 0 && o.camera < bal.num_cameras() && o.point >= 0 && o.point < bal.num_points())
        << "observation (camera " << o.camera << ", point " << o.point << ") out of range";
    problem->AddFactor(std::make_unique<BalReprojectionFactor>(
                           ids.cameras[o.camera], ids.points[o.point], Eigen::Vector2d(o.x, o.y), 1.0),
                       kernel);
  }
  return ids;
}

void CopyEstimateToBal(const Problem& problem, const BalProblemIds& ids, BalProblem* bal) {
  RISE_CHECK(bal != nullptr);
  RISE_CHECK(static_cast<int>(ids.cameras.size()) == bal->num_cameras() &&
             static_cast<int>(ids.points.size()) == bal->num_points())
      << "ids for " << ids.cameras.size() << " cameras and " << ids.points.size() << " points, BAL problem has "
      << bal->num_cameras() << " and " << bal->num_points();
  for (int i = 0; i < bal->num_cameras(); ++i) {
    RISE_CHECK(problem.dim(ids.cameras[i]) == 9);
    std::copy_n(problem.values(ids.cameras[i]), 9, bal->camera(i));
  }
  for (int i = 0; i < bal->num_points(); ++i) {
    RISE_CHECK(problem.dim(ids.points[i]) == 3);
    std::copy_n(problem.values(ids.points[i]), 3, bal->point(i));
  }
}

}  // namespace rise
