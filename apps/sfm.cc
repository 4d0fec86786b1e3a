// SPDX-License-Identifier: BSD-3-Clause
// rise sfm: incremental structure from motion from a folder of images or a
// video, refined online by RISE as each view arrives.
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "commands.h"
#include "external_tool.h"
#include "rise/core/so3.h"
#include "rise/core/timer.h"
#include "rise/io/atomic_file.h"
#include "rise/io/bal.h"
#include "rise/io/colmap_text.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/export.h"
#include "rise/sfm/frame_source.h"
#include "rise/sfm/incremental_sfm.h"

namespace rise::app {
namespace {

namespace fs = std::filesystem;

struct SfmArgs {
  std::string input;
  std::string calib;
  std::string features = "sift";
  int max_features = 8000;
  int every = 1;
  int max_dim = FeatureOptions().max_dim;
  int window = 8;
  int loop_candidates = SfmOptions().loop_candidates;
  double loop_min_shared = SfmOptions().loop_min_shared;
  double min_angle = SfmOptions().min_angle_deg;
  std::string loss = "pseudo-huber";
  double loss_scale = 1.0;
  std::string refine_intrinsics = "auto";
  bool final_batch = false;
  bool keep_outliers = false;
  double admit_max_error = SfmOptions().admit_max_error_px;
  bool final_least_squares = SfmOptions().final_least_squares;
  bool no_guided_matching = false;
  bool ignore_two_view_tracks = SfmOptions().ignore_two_view_tracks;
  LocalStepArgs local;
  std::string output;
  std::string report;
  std::string plot;
  bool quiet = false;
  int threads = 1;  // set to DefaultThreads() at registration
};

// --plot's data. Per view: what the report's per_view says (registered,
// points, observations, rms_px, the update's time) and, once registered, the
// camera's centre and its down and viewing axes in the world, so a top view
// can find "up" whatever the scene's frame. Views are matched by name.
std::string ViewsCsv(const std::vector<SfmViewReport>& reports, const SfmReconstruction& rec) {
  std::string csv = "view,registered,registered_views,points,observations,rms_px,update_time_s,cx,cy,cz,dx,dy,dz,fx,fy,fz\n";
  char buf[512];
  for (const SfmViewReport& r : reports) {
    const SfmReconstruction::View* im = nullptr;
    for (const SfmReconstruction::View& candidate : rec.views) {
      if (candidate.name == r.name && candidate.registered) im = &candidate;
    }
    Eigen::Vector3d c = Eigen::Vector3d::Constant(NAN), d = c, f = c;
    if (im != nullptr) {
      const Eigen::Matrix3d R = AngleAxisToRotationMatrix(im->cam_from_world.head<3>());
      c = -R.transpose() * im->cam_from_world.tail<3>();
      d = R.transpose().col(1);
      f = R.transpose().col(2);
    }
    std::snprintf(buf, sizeof(buf), "%d,%d,%d,%d,%d,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n",
                  r.view, im != nullptr ? 1 : 0, r.registered_views, r.points, r.observations, r.rms_px,
                  r.time_update_s, c.x(), c.y(), c.z(), d.x(), d.y(), d.z(), f.x(), f.y(), f.z());
    csv += buf;
  }
  return csv;
}

std::string PointsCsv(const SfmReconstruction& rec) {
  std::string csv = "x,y,z,r,g,b\n";
  char buf[160];
  for (const SfmReconstruction::Point& p : rec.points) {
    std::snprintf(buf, sizeof(buf), "%.9g,%.9g,%.9g,%d,%d,%d\n", p.X.x(), p.X.y(), p.X.z(), p.rgb[0], p.rgb[1],
                  p.rgb[2]);
    csv += buf;
  }
  return csv;
}

// --plot FILE also writes FILE.points.csv: the points of the top view.
std::string PointsCsvPath(const std::string& plot) {
  if (plot.empty()) return std::string();
  return fs::path(plot).replace_extension(".points.csv").string();
}

int RunSfm(const SfmArgs& args) {
  const char* kCmd = "sfm";
  Timer total;
  // ---- options (usage errors exit 2) ----
  SfmOptions options;
  Result<FeatureType> type = ParseFeatureType(args.features);
  if (!type.ok()) {
    PrintError(kCmd, "--features: " + type.status().message());
    return 2;
  }
  options.features.type = *type;
  options.features.max_features = args.max_features;
  options.features.max_dim = args.max_dim;
  options.window = args.window;
  options.loop_candidates = args.loop_candidates;
  options.loop_min_shared = args.loop_min_shared;
  options.min_angle_deg = args.min_angle;
  Result<LossType> loss = ParseLossType(args.loss);
  if (!loss.ok()) {
    PrintError(kCmd, "--loss: " + loss.status().message());
    return 2;
  }
  options.kernel.type = *loss;
  options.kernel.scale = args.loss_scale;
  options.final_batch = args.final_batch;
  options.remove_outliers = !args.keep_outliers;
  options.admit_max_error_px = args.admit_max_error;
  options.final_least_squares = args.final_least_squares;
  options.guided_matching = !args.no_guided_matching;
  options.ignore_two_view_tracks = args.ignore_two_view_tracks;
  // RISE's evaluation and re-triangulation, and OpenCV's detection and matching.
  options.incremental.num_threads = args.threads;
  args.local.ApplyTo(&options.incremental);
  SetFeatureThreads(args.threads);
  if (args.refine_intrinsics == "auto") {
    // A calibration is trusted; a guess is not (COLMAP's SIMPLE_RADIAL).
    options.refine_intrinsics = args.calib.empty() ? IntrinsicsRefinement::kFocalRadial : IntrinsicsRefinement::kNone;
  } else {
    Result<IntrinsicsRefinement> r = ParseIntrinsicsRefinement(args.refine_intrinsics);
    if (!r.ok()) {
      PrintError(kCmd, "--refine-intrinsics: " + r.status().message() + " (or auto)");
      return 2;
    }
    options.refine_intrinsics = *r;
  }
  if (Status s = options.Validate(); !s.ok()) {
    PrintError(kCmd, s.message());
    return 2;
  }

  // ---- outputs checked before any work (errors exit 1) ----
  std::error_code ec;
  const bool folder = fs::is_directory(args.input, ec);
  if (!args.output.empty()) {
    if (fs::exists(args.output, ec) && !fs::is_directory(args.output, ec)) {
      PrintError(kCmd, "--output " + args.output + ": exists and is not a folder");
      return 1;
    }
    // Written into the image folder, tracks.png would be read as a view by
    // the next run over the same folder.
    if (folder && fs::equivalent(args.output, args.input, ec)) {
      PrintError(kCmd, "--output " + args.output + ": is the image folder itself; choose another folder (a subfolder is fine)");
      return 1;
    }
    if (Status s = CheckWritableFolder(args.output); !s.ok()) {
      PrintError(kCmd, "--output: " + s.message());
      return 1;
    }
  }
  PlotTool plot;
  if (!args.plot.empty()) {
    if (const int code = PreparePlot(kCmd, args.plot, "plot_sfm.py", &plot); code != 0) return code;
  }
  if (!OutputsWritable(kCmd, {{"--report", args.report},
                              {"--plot", args.plot},
                              {"--plot", PlotCsvPath(args.plot)},
                              {"--plot", PointsCsvPath(args.plot)}})) {
    return 1;
  }

  // ---- input (errors exit 1, nothing written) ----
  // The calibration first: ReadCalibration forks its parser, best done before
  // a video backend or the loader starts threads.
  std::optional<CameraCalibration> calibration;
  if (!args.calib.empty()) {
    Result<CameraCalibration> calib = ReadCalibration(args.calib);
    if (!calib.ok()) {
      PrintError(kCmd, calib.status().message());
      return 1;
    }
    calibration = *calib;
  }
  // The next view is read and its features detected on the source's
  // thread while the current one is matched, registered and refined.
  FrameSourceOptions source_options;
  source_options.every = args.every;
  source_options.detect = options.features;
  Result<FrameSource> source = FrameSource::Open(args.input, source_options);
  if (!source.ok()) {
    PrintError(kCmd, source.status().message());
    return 1;
  }
  IncrementalSfm sfm(options);
  if (calibration) sfm.SetCalibration(*calibration);

  // ---- views ----
  std::vector<SfmViewReport> reports;
  double t_features = 0.0, t_matching = 0.0, t_registration = 0.0, t_update = 0.0;
  if (!args.quiet) {
    std::fprintf(stderr, "rise sfm: %s (%s), %s features (at most %d), window %d, loss %s %.3g px, intrinsics %s\n",
                 args.input.c_str(), source->is_video() ? "video" : "images", args.features.c_str(), args.max_features,
                 args.window, args.loss.c_str(), args.loss_scale, IntrinsicsRefinementName(options.refine_intrinsics));
  }
  Image last_image;
  int last_view = -1;
  auto report_view = [&](const SfmViewReport& r) {
    t_features += r.time_features_s;
    t_matching += r.time_matching_s;
    t_registration += r.time_registration_s;
    t_update += r.time_update_s;
    if (!args.quiet) {
      std::string late;
      for (int v : r.late) late += " +" + std::to_string(v);
      std::fprintf(stderr, "view %4d %-24s %5d features %5d matches  %s  %3d registered %6d points  update %.3f s  %.3f px rms  %s%s\n",
                   r.view, r.name.c_str(), r.features, r.matches, r.skipped ? "skipped   " : r.registered ? "registered" : "pending   ",
                   r.registered_views, r.points, r.time_update_s, r.rms_px, r.message.c_str(),
                   late.empty() ? "" : (" (late:" + late + ")").c_str());
    }
    reports.push_back(r);
  };
  std::vector<std::string> warnings;
  bool calibration_checked = false;  // against the first image read
  while (std::optional<Frame> next = source->Next()) {
    Frame& l = *next;
    if (!l.image.ok()) {
      report_view(sfm.SkipView(l.name, l.image.status().message()));
      continue;
    }
    if (calibration && !calibration_checked) {
      calibration_checked = true;
      warnings = CalibrationWarnings(*calibration, l.image->width, l.image->height);
      for (const std::string& w : warnings) std::fprintf(stderr, "rise sfm: warning: %s: %s\n", args.calib.c_str(), w.c_str());
    }
    const SfmViewReport r = sfm.AddView(l.name, std::move(l.features), l.features_time_s, l.exif_focal_px);
    if (r.registered) last_image = std::move(*l.image), last_view = r.view;
    report_view(r);
  }
  if (source->is_video() && reports.empty()) {
    PrintError(kCmd, args.input + ": the video has no readable frames");
    return 1;
  }
  Timer t_final;
  const Summary summary = sfm.Finish();
  const double final_time = t_final.ElapsedSeconds();
  const SfmReconstruction rec = sfm.Reconstruction();

  // ---- figures ----
  std::vector<double> errors;
  size_t track_sum = 0;
  for (const SfmReconstruction::Point& p : rec.points) {
    track_sum += p.observations.size();
    for (const SfmReconstruction::Observation& ob : p.observations) errors.push_back(ob.error_px);
  }
  const ErrorStats err = DescribeErrors(errors);
  int registered = 0;
  std::vector<std::string> unregistered;
  for (const SfmReconstruction::View& im : rec.views) {
    if (im.registered) ++registered;
    else unregistered.push_back(im.name);
  }
  std::printf("rise sfm: %d of %zu views registered, %zu points, %zu observations, reprojection error mean %.3f px, "
              "median %.3f px, rms %.3f px, %.2f s\n",
              registered, rec.views.size(), rec.points.size(), errors.size(), err.mean, err.median, err.rms,
              total.ElapsedSeconds());
  if (!sfm.initialized()) {
    PrintError(kCmd, "no initial pair: no two views share enough verified matches with enough parallax (no output written)");
    return 1;
  }
  // Cameras without a single point are not a reconstruction (seen with a
  // calibration of k1 = 1e4: every observation ended far above the threshold).
  if (rec.points.empty()) {
    PrintError(kCmd, "no 3-D point in the reconstruction (none triangulated, or none within the reprojection threshold)" +
                         std::string(args.calib.empty() ? "" : "; check the calibration " + args.calib) +
                         " (no output written)");
    return 1;
  }

  // ---- outputs, all or nothing ----
  Timer t_output;
  FileTransaction outputs;
  Status s;
  if (!args.output.empty()) {
    fs::create_directories(args.output, ec);
    if (ec) s = Status::IoError("--output " + args.output + ": cannot create the folder: " + ec.message());
    const fs::path dir(args.output);
    if (s.ok()) s = StageColouredPly(rec, dir / "points.ply", &outputs);
    if (s.ok()) s = StageColmapText(ToColmapModel(rec), dir, &outputs);
    if (s.ok()) s = WriteBal(ToBalProblem(rec), dir / "model.bal", &outputs);
    if (s.ok() && last_view >= 0) {
      Result<std::string> png = TracksPng(rec, last_image, last_view);
      s = png.ok() ? outputs.AddText(dir / "tracks.png", *png, /*binary=*/true) : png.status();
    }
  }
  nlohmann::json j;
  j["input"] = args.input;
  j["views"] = static_cast<int>(rec.views.size());
  j["registered"] = registered;
  j["unregistered"] = unregistered;
  j["points"] = static_cast<int>(rec.points.size());
  j["observations"] = static_cast<int>(errors.size());
  j["reprojection_error_px"] = {{"mean", err.mean}, {"median", err.median}, {"rms", err.rms}};
  j["points_two_view_removed"] = sfm.two_view_points_removed();
  j["mean_track_length"] = rec.points.empty() ? 0.0 : static_cast<double>(track_sum) / rec.points.size();
  j["settings"] = {{"features", args.features}, {"max_features", args.max_features}, {"every", args.every},
                   {"max_dim", args.max_dim}, {"window", args.window}, {"loop_candidates", args.loop_candidates},
                   {"loop_min_shared", args.loop_min_shared}, {"min_angle_deg", args.min_angle}, {"loss", args.loss},
                   {"loss_scale", args.loss_scale}, {"refine_intrinsics", IntrinsicsRefinementName(options.refine_intrinsics)},
                   {"final_batch", args.final_batch}, {"keep_outliers", args.keep_outliers},
                   {"admit_max_error_px", options.admit_max_error_px},
                   {"final_least_squares", args.final_least_squares},
                   {"guided_matching", !args.no_guided_matching},
                   {"ignore_two_view_tracks", args.ignore_two_view_tracks},
                   {"local_cameras", args.local.local_cameras}, {"global_step_every", args.local.global_step_every},
                   {"calibration", args.calib}, {"threads", args.threads}};
  nlohmann::json cams = nlohmann::json::array();
  for (const SfmReconstruction::Camera& c : rec.cameras) {
    cams.push_back({{"width", c.width}, {"height", c.height},
                    {"intrinsics", std::vector<double>(c.intrinsics.data(), c.intrinsics.data() + 9)}});
  }
  j["cameras"] = cams;
  nlohmann::json per_view = nlohmann::json::array();
  for (const SfmViewReport& r : reports) {
    per_view.push_back({{"view", r.view}, {"name", r.name}, {"skipped", r.skipped}, {"message", r.message},
                        {"features", r.features}, {"matches", r.matches}, {"loop_views", r.loop_views},
                        {"registered", r.registered},
                        {"late", r.late}, {"registered_views", r.registered_views}, {"points", r.points},
                        {"observations", r.observations}, {"observations_removed", r.observations_removed},
                        {"observations_guided", r.observations_guided}, {"points_merged", r.points_merged},
                        {"rms_px", r.rms_px},
                        {"time_s", {{"features", r.time_features_s}, {"matching", r.time_matching_s},
                                    {"registration", r.time_registration_s}, {"update", r.time_update_s}}}});
  }
  j["per_view"] = per_view;
  j["solver"] = SummaryToJson(summary);
  for (const std::string& w : warnings) j["solver"]["warnings"].push_back(args.calib + ": " + w);
  j["time_s"] = {{"features", t_features}, {"matching", t_matching}, {"registration", t_registration},
                 {"update", t_update}, {"final", final_time}, {"output", t_output.ElapsedSeconds()},
                 {"total", total.ElapsedSeconds()}};
  const std::string text = j.dump(2) + "\n";
  if (s.ok() && !args.output.empty()) s = outputs.AddText(fs::path(args.output) / "report.json", text);
  if (s.ok() && !args.report.empty()) s = outputs.AddText(args.report, text);
  if (s.ok() && !args.plot.empty()) {
    const std::string views = ViewsCsv(reports, rec);
    const std::string points = PointsCsv(rec);
    s = StagePlot(plot, {views, points}, args.plot, &outputs);
    if (s.ok()) s = outputs.AddText(PlotCsvPath(args.plot), views);
    if (s.ok()) s = outputs.AddText(PointsCsvPath(args.plot), points);
  }
  return CommitOutputs(kCmd, s, &outputs);
}

}  // namespace

void RegisterSfm(CLI::App* app, int* exit_code) {
  auto args = std::make_shared<SfmArgs>();
  args->threads = DefaultThreads();
  CLI::App* cmd = app->add_subcommand("sfm", "Incremental structure from motion from images or a video, refined online by RISE");
  cmd->add_option("INPUT", args->input, "folder of images (sorted by name) or a video file")->required();
  cmd->add_option("--calib", args->calib, "OpenCV calibration (YAML/XML: camera_matrix, distortion_coefficients)");
  cmd->add_option("--features", args->features, "sift (VLFeat, COLMAP's defaults) | orb | akaze | opencv-sift")
      ->capture_default_str();
  cmd->add_option("--max-features", args->max_features,
                  "features kept per image (SIFT: the largest-scale locations, each with its orientations; "
                  "ORB, AKAZE: the strongest)")
      ->check(CLI::Range(16, 1000000))
      ->capture_default_str();
  cmd->add_option("--every", args->every, "use every N-th image or frame")->check(CLI::Range(1, 1000000))->capture_default_str();
  cmd->add_option("--max-dim", args->max_dim,
                  "detect on images downscaled to at most this many pixels a side (0: full size; COLMAP's "
                  "max_image_size)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  cmd->add_option("--window", args->window, "match each view against this many previous views")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--loop-candidates", args->loop_candidates,
                  "also match each view against up to this many older registered views beyond the window that look "
                  "alike (loop detection; 0: off)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  cmd->add_option("--loop-min-shared", args->loop_min_shared,
                  "share of a view's sampled descriptors an older view must match (Lowe's ratio) to be a loop candidate")
      ->check(CLI::Range(1e-9, 1.0))
      ->capture_default_str();
  cmd->add_option("--min-angle", args->min_angle,
                  "degrees: a new point needs two of its rays this far apart, and leaves when an update brings "
                  "them closer (COLMAP's tri_min_angle, filter_min_tri_angle)")
      ->check(CLI::Range(0.0, 90.0))
      ->capture_default_str();
  cmd->add_option("--loss", args->loss, "none | huber | pseudo-huber | cauchy")
      ->check(CLI::IsMember({"none", "huber", "pseudo-huber", "cauchy"}))
      ->capture_default_str();
  cmd->add_option("--loss-scale", args->loss_scale, "robust kernel scale, pixels")
      ->check(PositiveReal())
      ->capture_default_str();
  cmd->add_option("--refine-intrinsics", args->refine_intrinsics,
                  "auto (radial without --calib, none with it) | none | focal | radial (f and k1)")
      ->capture_default_str();
  cmd->add_flag("--final-batch", args->final_batch, "polish with batch dog-leg after the last view");
  cmd->add_flag("--keep-outliers", args->keep_outliers,
                "keep observations above 4 px in the solver (they are still filtered from the outputs)");
  cmd->add_option("--admit-max-error", args->admit_max_error,
                  "pixels: PnP's RANSAC threshold, and how far a keypoint of the view just registered may reproject "
                  "to join a map point; the update and the 4 px filter decide what stays (COLMAP's abs_pose_max_error)")
      ->check(PositiveReal())
      ->capture_default_str();
  cmd->add_flag("--final-least-squares,!--no-final-least-squares", args->final_least_squares,
                "after the robust final rounds, refine the inliers in least squares as COLMAP's global BA does (on, "
                "unless --keep-outliers; --no-final-least-squares ends with the robust fit)")
      ->capture_default_str();
  cmd->add_flag("--no-guided-matching", args->no_guided_matching,
                "do not project map points into a registered view to continue their tracks");
  cmd->add_flag("--ignore-two-view-tracks,!--keep-two-view-tracks", args->ignore_two_view_tracks,
                "before the final rounds, drop points whose tracks span two images only (COLMAP's default, on; "
                "--keep-two-view-tracks keeps them)")
      ->capture_default_str();
  args->local.Register(cmd, "RISE: ", "view");
  cmd->add_option("--threads", args->threads,
                  "threads for feature detection and matching (OpenCV) and RISE (results are deterministic per count)")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  cmd->add_option("--output", args->output,
                  "folder for points.ply, cameras.txt, images.txt, points3D.txt (COLMAP), model.bal, tracks.png, report.json");
  cmd->add_option("--report", args->report, "write the JSON report here too");
  cmd->add_option("--plot", args->plot,
                  "draw points, RMS and update time per view and a top view of the cameras and points (.svg or "
                  ".png; the data as FILE.csv and FILE.points.csv beside it; needs python3 with matplotlib)");
  cmd->add_flag("--quiet", args->quiet, "no progress (header and per-view lines); the result line stays");
  cmd->callback([args, exit_code] { *exit_code = RunSfm(*args); });
}

}  // namespace rise::app
