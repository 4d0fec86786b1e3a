// SPDX-License-Identifier: BSD-3-Clause
// rise bench sfm DIR...: `rise sfm` and COLMAP (feature_extractor,
// sequential_matcher, mapper; CPU) on the same images, side by side. Both run
// as child processes, timed alike; COLMAP's model is read back and its
// reprojection errors recomputed here, over the same kind of observations.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "commands.h"
#include "external_tool.h"
#include "rise/core/timer.h"
#include "rise/io/colmap_text.h"
#include "rise/model/pinhole_reprojection_factor.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/features.h"

namespace rise::app {
namespace {

namespace fs = std::filesystem;

struct BenchSfmArgs {
  std::vector<std::string> inputs;
  std::vector<std::string> calibs;  // DIR=FILE
  std::string colmap = "colmap";
  int threads = 2;
  std::string work_dir;
  bool keep = false;
};

struct Outcome {
  bool ok = false;
  std::string message;
  int views = 0, registered = 0, points = 0, models = 0;
  int two_view_points = 0;  // points observed in two images only,
  long long two_view_observations = 0;  // and their observations (as counted in `observations`).
  long long observations = 0;
  double mean_px = 0.0, median_px = 0.0, rms_px = 0.0, time_s = 0.0;
};

// The last non-empty line of a tool's output, fit for one table cell.
std::string LastLine(const std::string& log) {
  std::string line;
  std::istringstream in(log);
  for (std::string l; std::getline(in, l);) {
    if (l.find_first_not_of(" \t\r") != std::string::npos) line = l;
  }
  std::replace(line.begin(), line.end(), '|', '/');
  line.erase(std::remove(line.begin(), line.end(), '\r'), line.end());
  return line.size() > 120 ? line.substr(line.size() - 120) : line;
}

std::string CalibrationFor(const BenchSfmArgs& args, const std::string& input) {
  for (const std::string& c : args.calibs) {
    const size_t eq = c.find('=');
    if (eq != std::string::npos && c.substr(0, eq) == input) return c.substr(eq + 1);
  }
  return "";
}

// As rise sfm lists a folder.
int CountImages(const fs::path& dir) {
  int n = 0;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) n += e.is_regular_file(ec) && IsImageFile(e.path());
  return n;
}

Status DescribeColmapModel(const fs::path& dir, Outcome* out);

// rise sfm in a child process (this very binary), as a user runs it.
Outcome RunRise(const std::string& input, const std::string& calib, int threads, const fs::path& work) {
  Outcome out;
  const fs::path report = work / "rise_report.json";
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  // With its outputs, as COLMAP writes its model.
  std::vector<std::string> argv = {ec ? "rise" : self.string(), "sfm", input, "--output", (work / "model").string(),
                                   "--report", report.string(), "--quiet", "--threads", std::to_string(threads)};
  if (!calib.empty()) argv.insert(argv.end(), {"--calib", calib});
  std::string log;
  Timer timer;
  const int code = RunTool(argv, &log);
  out.time_s = timer.ElapsedSeconds();
  if (code != 0) {
    out.message = "rise sfm exited with " + std::to_string(code) + ": " + LastLine(log);
    return out;
  }
  std::ifstream in(report);
  nlohmann::json j;
  try {
    in >> j;
    out.views = j.at("views").get<int>();
    out.registered = j.at("registered").get<int>();
    out.points = j.at("points").get<int>();
    out.observations = j.at("observations").get<long long>();
    out.mean_px = j.at("reprojection_error_px").at("mean").get<double>();
    out.median_px = j.at("reprojection_error_px").at("median").get<double>();
    out.rms_px = j.at("reprojection_error_px").at("rms").get<double>();
  } catch (const std::exception& e) {
    out.message = report.string() + ": " + e.what();
    return out;
  }
  // Track lengths from the model it wrote, read as COLMAP's is.
  Outcome model;
  if (Status s = DescribeColmapModel(work / "model", &model); !s.ok()) {
    out.message = s.message();
    return out;
  }
  out.two_view_points = model.two_view_points;
  out.two_view_observations = model.two_view_observations;
  out.models = 1;
  out.ok = true;
  return out;
}

// COLMAP's registered images, points and reprojection errors (recomputed from
// its text model in OpenCV pixels: its 2-D points and principal point are
// +0.5 pixel).
Status DescribeColmapModel(const fs::path& dir, Outcome* out) {
  Result<ColmapModel> model = ReadColmapText(dir);
  if (!model.ok()) return model.status();
  std::unordered_map<int, PinholeIntrinsics> K;  // by camera id.
  for (const ColmapCamera& c : model->cameras) {
    Result<PinholeIntrinsics> k = PinholeFromColmapCamera(c);
    if (!k.ok()) return k.status();
    K[c.camera_id] = *k;
  }
  std::unordered_map<int, const ColmapImage*> image_of;
  for (const ColmapImage& im : model->images) image_of[im.image_id] = &im;
  std::vector<double> errors;
  out->two_view_points = 0;
  out->two_view_observations = 0;
  for (const ColmapPoint3D& p : model->points) {
    const size_t before = errors.size();
    out->two_view_points += p.track.size() == 2 ? 1 : 0;
    for (const ColmapTrackElement& t : p.track) {
      const auto im_it = image_of.find(t.image_id);
      if (im_it == image_of.end()) continue;
      const ColmapImage& im = *im_it->second;
      const auto k_it = K.find(im.camera_id);
      if (k_it == K.end() || t.point2d_idx < 0 || t.point2d_idx >= static_cast<int>(im.points2d.size())) continue;
      const Eigen::AngleAxisd aa(Eigen::Quaterniond(im.qvec[0], im.qvec[1], im.qvec[2], im.qvec[3]).normalized());
      double pose[6];
      const Eigen::Vector3d w = aa.angle() * aa.axis();
      for (int k = 0; k < 3; ++k) pose[k] = w[k], pose[3 + k] = im.tvec[k];
      double px[2];
      if (!ProjectPinholeRadTan(pose, k_it->second.data(), p.xyz.data(), px, nullptr, nullptr, nullptr)) continue;
      const Eigen::Vector2d observed = im.points2d[t.point2d_idx].xy - Eigen::Vector2d(0.5, 0.5);
      errors.push_back((Eigen::Vector2d(px[0], px[1]) - observed).norm());
    }
    if (p.track.size() == 2) out->two_view_observations += static_cast<long long>(errors.size() - before);
  }
  out->registered = static_cast<int>(model->images.size());
  out->points = static_cast<int>(model->points.size());
  out->observations = static_cast<long long>(errors.size());
  const ErrorStats e = DescribeErrors(std::move(errors));
  out->mean_px = e.mean, out->median_px = e.median, out->rms_px = e.rms;
  return Status::Ok();
}

// COLMAP's defaults except: CPU, `threads` threads, one camera for all
// images (as rise assumes for one image size), and the given K if any.
Outcome RunColmap(const BenchSfmArgs& args, const std::string& input, const std::string& calib, const fs::path& work) {
  Outcome out;
  const std::string db = (work / "database.db").string();
  const fs::path sparse = work / "sparse";
  fs::create_directories(sparse);
  const std::string threads = std::to_string(args.threads);
  std::vector<std::string> extract = {args.colmap, "feature_extractor", "--database_path", db, "--image_path", input,
                                      "--ImageReader.single_camera", "1", "--SiftExtraction.use_gpu", "0",
                                      "--SiftExtraction.num_threads", threads};
  if (!calib.empty()) {
    Result<CameraCalibration> c = ReadCalibration(calib);
    if (!c.ok()) {
      out.message = c.status().message();
      return out;
    }
    const PinholeIntrinsics& k = c->intrinsics;
    std::ostringstream params;
    params.precision(17);
    params << k[0] << "," << k[1] << "," << k[2] + 0.5 << "," << k[3] + 0.5;
    extract.insert(extract.end(), {"--ImageReader.camera_model", "PINHOLE", "--ImageReader.camera_params", params.str()});
  }
  const std::vector<std::vector<std::string>> steps = {
      extract,
      {args.colmap, "sequential_matcher", "--database_path", db, "--SiftMatching.use_gpu", "0",
       "--SiftMatching.num_threads", threads},
      {args.colmap, "mapper", "--database_path", db, "--image_path", input, "--output_path", sparse.string(),
       "--Mapper.num_threads", threads},
  };
  Timer timer;
  std::string failure;
  for (const std::vector<std::string>& step : steps) {
    std::string log;
    const int code = RunTool(step, &log);
    if (code != 0) {
      failure = "colmap " + step[1] + " exited with " + std::to_string(code) + " (" + LastLine(log) + ")";
      break;
    }
  }
  out.time_s = timer.ElapsedSeconds();
  // The mapper writes one model per connected reconstruction (sparse/0, 1, ...): the largest counts.
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(sparse, ec)) {
    if (!e.is_directory()) continue;
    const fs::path txt = work / ("model_" + e.path().filename().string());
    fs::create_directories(txt);
    std::string log;
    if (RunTool({args.colmap, "model_converter", "--input_path", e.path().string(), "--output_path", txt.string(),
                 "--output_type", "TXT"},
                &log) != 0) {
      out.message = "colmap model_converter: " + log;
      return out;
    }
    Outcome m;
    if (Status s = DescribeColmapModel(txt, &m); !s.ok()) {
      out.message = s.message();
      return out;
    }
    ++out.models;
    if (m.registered > out.registered) {
      out.registered = m.registered;
      out.points = m.points;
      out.observations = m.observations;
      out.two_view_points = m.two_view_points;
      out.two_view_observations = m.two_view_observations;
      out.mean_px = m.mean_px, out.median_px = m.median_px, out.rms_px = m.rms_px;
    }
  }
  if (out.models == 0) {
    // COLMAP's mapper exits 1 when it finds no initial pair (KITTI, Lund with defaults).
    out.message = failure.empty() ? "no model (the mapper found no initial pair)" : failure + "; no model";
    return out;
  }
  out.message = failure;
  out.ok = true;
  return out;
}

std::string Row(const std::string& name, const std::string& tool, const Outcome& o) {
  char line[512];
  if (!o.ok) {
    std::snprintf(line, sizeof(line), "| %s | %s | %d | 0 (%s) |  |  |  |  |  |  |  | %.1f |\n", name.c_str(), tool.c_str(),
                  o.views, o.message.substr(0, 200).c_str(), o.time_s);
    return line;
  }
  // Observations per point over all points, and over those seen three times or more (COLMAP's mapper
  // leaves two-view tracks out by default; rise keeps them unless --ignore-two-view-tracks).
  const int long_points = o.points - o.two_view_points;
  const double per_point = o.points > 0 ? static_cast<double>(o.observations) / o.points : 0.0;
  const double per_long_point =
      long_points > 0 ? static_cast<double>(o.observations - o.two_view_observations) / long_points : 0.0;
  std::snprintf(line, sizeof(line), "| %s | %s | %d | %d | %d | %lld | %.2f | %d | %.2f | %.3f | %.3f | %.3f | %.1f |\n",
                name.c_str(), tool.c_str(), o.views, o.registered, o.points, o.observations, per_point,
                o.two_view_points, per_long_point, o.rms_px, o.mean_px, o.median_px, o.time_s);
  return line;
}

int RunBenchSfm(const BenchSfmArgs& args) {
  std::string log;
  if (RunTool({args.colmap, "help"}, &log) == 127) {
    PrintError("bench", "'" + args.colmap + "' not found (on Debian: apt-get install colmap)");
    return 1;
  }
  std::printf("rise sfm (defaults) and COLMAP (feature_extractor, sequential_matcher, mapper: defaults, CPU, "
              "%d threads, one shared camera); errors over each model's observations, OpenCV pixels\n\n",
              args.threads);
  std::printf("| images | tool | views | registered | points | observations | obs / point | 2-view points | "
              "obs / point (3+ views) | RMS px | mean px | median px | total s |\n");
  std::printf("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
  std::fflush(stdout);
  std::vector<std::string> ratios;
  int status = 0;
  for (const std::string& input : args.inputs) {
    const std::string calib = CalibrationFor(args, input);
    const fs::path root = args.work_dir.empty() ? fs::temp_directory_path() : fs::path(args.work_dir);
    const fs::path work = root / ("rise-bench-sfm-" + std::to_string(getpid()) + "-" +
                                  std::to_string(&input - args.inputs.data()));
    std::error_code ec;
    fs::remove_all(work, ec);
    fs::create_directories(work / "rise");
    fs::create_directories(work / "colmap");
    std::string name = fs::path(input).filename().string();
    if (name == "images" || name == "image_l") name = fs::path(input).parent_path().filename().string() + "/" + name;
    Outcome r = RunRise(input, calib, args.threads, work / "rise");
    Outcome c = RunColmap(args, input, calib, work / "colmap");
    c.views = CountImages(input);
    if (!r.ok) r.views = c.views;
    std::printf("%s%s", Row(name, "rise", r).c_str(), Row(name, "colmap", c).c_str());
    std::fflush(stdout);
    if (!r.ok) status = 1;  // COLMAP failing is a result; rise failing is not.
    if (r.ok && !c.ok) ratios.push_back(name + ": registered " + std::to_string(r.registered) + " vs 0 (COLMAP: " + c.message + ")");
    if (r.ok && c.ok && r.time_s > 0.0) {
      char line[256];
      std::snprintf(line, sizeof(line), "%s: registered %d vs %d, RMS %.3f vs %.3f px, COLMAP / rise time %.2f",
                    name.c_str(), r.registered, c.registered, r.rms_px, c.rms_px, c.time_s / r.time_s);
      ratios.push_back(line);
    }
    if (!args.keep) fs::remove_all(work, ec);
  }
  std::printf("\n");
  for (const std::string& l : ratios) std::printf("%s\n", l.c_str());
  return status;
}

}  // namespace

void RegisterBenchSfm(CLI::App* bench, int* exit_code) {
  auto args = std::make_shared<BenchSfmArgs>();
  CLI::App* cmd = bench->add_subcommand("sfm", "rise sfm and COLMAP on the same image folders, side by side");
  cmd->add_option("INPUTS", args->inputs, "folders of images")->required()->check(CLI::ExistingDirectory);
  cmd->add_option("--calib", args->calibs, "DIR=FILE: an OpenCV calibration for one of the folders (both tools use it)");
  cmd->add_option("--colmap", args->colmap, "the COLMAP executable")->capture_default_str();
  cmd->add_option("--threads", args->threads, "threads of both rise and COLMAP")->check(CLI::Range(1, 1024))->capture_default_str();
  cmd->add_option("--work-dir", args->work_dir, "where the runs' files go (default: the temp folder)");
  cmd->add_flag("--keep", args->keep, "keep the runs' files");
  cmd->callback([args, exit_code] { *exit_code = RunBenchSfm(*args); });
}

}  // namespace rise::app
