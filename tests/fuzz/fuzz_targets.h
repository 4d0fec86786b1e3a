// SPDX-License-Identifier: BSD-3-Clause
// Fuzz targets for every reader of user files. Each takes arbitrary bytes as
// the file's content, reads it through the public reader, and checks the
// reader's contract: either a value that satisfies what the header promises
// (finite numbers, indices in range) or an error that names the file. A broken
// contract aborts with a message, which both libFuzzer and ctest report.
#ifndef RISE_TESTS_FUZZ_FUZZ_TARGETS_H_
#define RISE_TESTS_FUZZ_FUZZ_TARGETS_H_

#include <cstddef>
#include <cstdint>

namespace rise::fuzz {

// BAL text or bzip2 (ReadBal), then the problem built and evaluated once.
int FuzzBal(const uint8_t* data, size_t size);
// TORO/iSAM and g2o pose graphs (ReadPoseGraph); the first byte picks the
// information convention, the rest is the file.
int FuzzPoseGraph(const uint8_t* data, size_t size);
// A COLMAP text model (ReadColmapText): the input holds cameras.txt,
// images.txt and points3D.txt in that order, separated by lines "@@@".
int FuzzColmapText(const uint8_t* data, size_t size);
// An OpenCV FileStorage calibration (ReadCalibration), YAML, XML or JSON.
int FuzzCalibration(const uint8_t* data, size_t size);

}  // namespace rise::fuzz

#endif  // RISE_TESTS_FUZZ_FUZZ_TARGETS_H_
