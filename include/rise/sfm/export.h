// SPDX-License-Identifier: BSD-3-Clause
#ifndef RISE_SFM_EXPORT_H_
#define RISE_SFM_EXPORT_H_

#include <filesystem>
#include <string>

#include "rise/core/status.h"
#include "rise/io/atomic_file.h"
#include "rise/io/bal.h"
#include "rise/io/colmap_text.h"
#include "rise/sfm/image.h"
#include "rise/sfm/incremental_sfm.h"

namespace rise {

// COLMAP's text model of the registered images (ids from 1 in input order;
// every keypoint listed, POINT3D_ID -1 where it is no point's observation),
// each camera as ColmapCameraFromPinhole, 2-D points shifted into COLMAP's
// pixel convention.
ColmapModel ToColmapModel(const SfmReconstruction& reconstruction);

// A BAL problem that `rise bal` can refine: one BAL camera per registered
// image (rotation and translation flipped into BAL's -z viewing direction,
// f = fx, no distortion) with the observations undistorted onto that ideal
// camera (y up, from the principal point).
BalProblem ToBalProblem(const SfmReconstruction& reconstruction);

// Binary PLY with the points in their colours and the registered cameras'
// centres in red, staged in `transaction`.
Status StageColouredPly(const SfmReconstruction& reconstruction, const std::filesystem::path& path,
                        FileTransaction* transaction);

// PNG bytes of the tracks over registered image `image_index` of the
// reconstruction, drawn on `pixels` (that image as read): each point it sees
// as a line through its keypoints in the other images (their own pixel
// positions, overlaid), ending in a dot at its keypoint here. What
// `rise sfm --output` writes as tracks.png. InvalidArgument for an empty or
// invalid image or an index out of range; IoError if encoding fails.
Result<std::string> TracksPng(const SfmReconstruction& reconstruction, const Image& pixels, int image_index);

}  // namespace rise

#endif  // RISE_SFM_EXPORT_H_
