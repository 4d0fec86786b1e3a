// SPDX-License-Identifier: BSD-3-Clause
// Python bindings (pybind11): read and write BAL, pose graphs and COLMAP text
// models, build problems from numpy arrays, solve them with any method, run
// the incremental solver, and ask for marginal covariances. Problems live in
// C++; Python holds them by reference, so a solve copies nothing per
// iteration (a callback sees only the iteration's record).
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "rise/core/timer.h"
#include "rise/io/bal.h"
#include "rise/io/colmap_text.h"
#include "rise/io/pose_graph.h"
#include "rise/io/synthetic_bal.h"
#include "rise/model/bal_reprojection_factor.h"
#include "rise/model/problem.h"
#include "rise/model/se3_factors.h"
#include "rise/solve/covariance.h"
#include "rise/solve/incremental.h"
#include "rise/solve/method.h"
#include "rise/online/solve.h"
#include "rise/sfm/calibration.h"
#include "rise/sfm/features.h"
#include "rise/sfm/frame_source.h"
#include "rise/sfm/incremental_sfm.h"

namespace py = pybind11;

namespace rise::python {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// A Status that is not OK becomes the Python exception a user expects:
// OSError for files, RuntimeError for numerical trouble, ValueError else.
void Check(const Status& s) {
  if (s.ok()) return;
  if (s.code() == Status::Code::kIoError) {
    PyErr_SetString(PyExc_OSError, s.message().c_str());
    throw py::error_already_set();
  }
  if (s.code() == Status::Code::kNumerical) throw std::runtime_error(s.message());
  throw py::value_error(s.message());
}
template <typename T>
T Take(Result<T> r) {
  if (!r.ok()) Check(r.status());
  return std::move(r).value();
}

RobustKernel Kernel(const std::string& loss, double scale, const std::string& mode) {
  RobustKernel k;
  k.type = Take(ParseLossType(loss));
  k.scale = scale;
  if (mode == "component") {
    k.mode = KernelMode::kPerComponent;
  } else if (mode != "block") {
    throw py::value_error("kernel mode '" + mode + "': expected block or component");
  }
  Check(k.Validate());
  return k;
}

Manifold ParseManifold(const std::string& name) {
  if (name == "euclidean") return Manifold::kEuclidean;
  if (name == "bal_camera") return Manifold::kBalCamera;
  if (name == "se3") return Manifold::kSe3;
  throw py::value_error("manifold '" + name + "': expected euclidean, bal_camera or se3");
}
VariableRole ParseRole(const std::string& name) {
  std::string names;
  for (int r = 0; r < kNumVariableRoles; ++r) {
    const VariableRole role = static_cast<VariableRole>(r);
    if (name == VariableRoleName(role)) return role;
    names += std::string(r == 0 ? "" : ", ") + VariableRoleName(role);
  }
  throw py::value_error("role '" + name + "': expected one of " + names);
}

Eigen::VectorXd Vector(const py::array_t<double, py::array::c_style | py::array::forcecast>& a, int size,
                       const char* what) {
  if (a.ndim() != 1 || (size >= 0 && a.shape(0) != size)) {
    throw py::value_error(std::string(what) + ": expected a vector of " +
                          (size >= 0 ? std::to_string(size) : std::string("any")) + " values");
  }
  return Eigen::Map<const Eigen::VectorXd>(a.data(), a.shape(0));
}

// Factor construction shared by Problem and IncrementalSolver: ids are
// checked here, so a bad one is a ValueError, never a RISE_CHECK abort.
void CheckVariable(const Problem& p, int v, int dim, const char* what) {
  if (v < 0 || v >= p.num_variables()) {
    throw py::value_error(std::string(what) + " " + std::to_string(v) + ": the problem has " +
                          std::to_string(p.num_variables()) + " variables");
  }
  if (dim > 0 && p.dim(v) != dim) {
    throw py::value_error(std::string(what) + " " + std::to_string(v) + " has dimension " + std::to_string(p.dim(v)) +
                          ", expected " + std::to_string(dim));
  }
}
std::unique_ptr<Factor> BalObservation(const Problem& p, int camera, int point, double x, double y, double sigma) {
  CheckVariable(p, camera, 9, "camera variable");
  CheckVariable(p, point, 3, "point variable");
  if (!(sigma > 0.0) || !std::isfinite(x) || !std::isfinite(y)) {
    throw py::value_error("observation: x, y must be finite and sigma_px > 0");
  }
  return std::make_unique<BalReprojectionFactor>(camera, point, Eigen::Vector2d(x, y), sigma);
}
Matrix6d SqrtInformation(const py::object& s) {
  if (s.is_none()) return Matrix6d::Identity();
  const Matrix6d m = s.cast<Matrix6d>();
  if (!m.allFinite()) throw py::value_error("sqrt_information must be finite");
  return m;
}
std::unique_ptr<Factor> Se3Between(const Problem& p, int i, int j, const py::array_t<double>& z,
                                   const py::object& sqrt_information) {
  CheckVariable(p, i, 6, "pose variable");
  CheckVariable(p, j, 6, "pose variable");
  if (i == j) throw py::value_error("an SE(3) between factor needs two different poses");
  const Vector6d measured = Vector(z, 6, "measurement");
  return std::make_unique<Se3BetweenFactor>(i, j, measured, SqrtInformation(sqrt_information));
}
std::unique_ptr<Factor> Se3Prior(const Problem& p, int i, const py::array_t<double>& z,
                                 const py::object& sqrt_information) {
  CheckVariable(p, i, 6, "pose variable");
  const Vector6d measured = Vector(z, 6, "measurement");
  return std::make_unique<Se3PriorFactor>(i, measured, SqrtInformation(sqrt_information));
}

// A Python callback(record) for a solver run with the GIL released: it takes
// the GIL for the call; returning False stops the solve (None goes on). It
// holds `callback` by reference (the caller's outlives the solve), so the
// solver's copies of it never touch a Python reference count without the GIL.
IterationCallback IterationCallbackOf(const std::function<py::object(const IterationRecord&)>& callback) {
  if (!callback) return nullptr;
  return [&callback](const IterationRecord& r) {
    py::gil_scoped_acquire gil;
    const py::object go_on = callback(r);
    return go_on.is_none() || go_on.cast<bool>();
  };
}

py::dict CovarianceDict(const Covariance& c) {
  py::dict d;
  for (size_t i = 0; i < c.variables.size(); ++i) d[py::int_(c.variables[i])] = c.blocks[i];
  return d;
}
CovarianceOptions CovarianceOptionsOf(const std::string& gauge, int threads) {
  CovarianceOptions o;
  if (gauge == "min-norm") {
    o.gauge = CovarianceGauge::kMinimumNorm;
  } else if (gauge != "constant") {
    throw py::value_error("gauge '" + gauge + "': expected constant or min-norm");
  }
  o.num_threads = threads;
  return o;
}

RowMatrix CamerasOf(const BalProblem& b) {
  return Eigen::Map<const RowMatrix>(b.cameras.data(), b.num_cameras(), 9);
}
RowMatrix PointsOf(const BalProblem& b) { return Eigen::Map<const RowMatrix>(b.points.data(), b.num_points(), 3); }

BalProblem MakeBal(const RowMatrix& cameras, const RowMatrix& points, const std::vector<int>& camera_index,
                   const std::vector<int>& point_index, const RowMatrix& xy) {
  if (cameras.cols() != 9 || points.cols() != 3 || xy.cols() != 2) {
    throw py::value_error("BalProblem: cameras must be (C, 9), points (P, 3), observations (N, 2)");
  }
  const size_t n = camera_index.size();
  if (point_index.size() != n || static_cast<size_t>(xy.rows()) != n) {
    throw py::value_error("BalProblem: camera_index, point_index and observations must have one row per observation");
  }
  BalProblem b;
  b.cameras.assign(cameras.data(), cameras.data() + cameras.size());
  b.points.assign(points.data(), points.data() + points.size());
  for (size_t k = 0; k < n; ++k) {
    if (camera_index[k] < 0 || camera_index[k] >= cameras.rows() || point_index[k] < 0 ||
        point_index[k] >= points.rows()) {
      throw py::value_error("BalProblem: observation " + std::to_string(k) + " names camera " +
                            std::to_string(camera_index[k]) + ", point " + std::to_string(point_index[k]) +
                            " (there are " + std::to_string(cameras.rows()) + " cameras, " +
                            std::to_string(points.rows()) + " points)");
    }
    b.observations.push_back({camera_index[k], point_index[k], xy(k, 0), xy(k, 1)});
  }
  if (!cameras.allFinite() || !points.allFinite() || !xy.allFinite()) {
    throw py::value_error("BalProblem: every value must be finite");
  }
  return b;
}

// The adders Problem and IncrementalSolver share (both take variables and
// factors the same way); ids are checked against the problem they grow.
const Problem& ProblemOf(const Problem& p) { return p; }
const Problem& ProblemOf(const IncrementalSolver& s) { return s.problem(); }

template <typename Target>
void DefineAdders(py::class_<Target>* c) {
  c->def(
       "add_variable",
       [](Target& t, const std::string& manifold, const std::string& role,
          const py::array_t<double, py::array::c_style | py::array::forcecast>& values) {
         const Manifold mf = ParseManifold(manifold);
         const Eigen::VectorXd v = Vector(values, -1, "values");
         if ((mf == Manifold::kBalCamera && v.size() != 9) || (mf == Manifold::kSe3 && v.size() != 6) ||
             v.size() == 0) {
           throw py::value_error("values: " + std::to_string(v.size()) + " values do not fit manifold " + manifold);
         }
         return t.AddVariable(mf, ParseRole(role), v.data(), static_cast<int>(v.size()));
       },
       py::arg("manifold"), py::arg("role"), py::arg("values"),
       "Adds a variable ('euclidean' | 'bal_camera' | 'se3'; 'camera' | 'point' | 'pose' | 'other' | 'intrinsics'); returns its id")
      .def(
          "add_bal_observation",
          [](Target& t, int camera, int point, double x, double y, const std::string& loss, double scale,
             double sigma_px) {
            return t.AddFactor(BalObservation(ProblemOf(t), camera, point, x, y, sigma_px),
                               Kernel(loss, scale, "block"));
          },
          py::arg("camera"), py::arg("point"), py::arg("x"), py::arg("y"), py::arg("loss") = "none",
          py::arg("scale") = 1.0, py::arg("sigma_px") = 1.0, "A BAL reprojection factor; returns its id")
      .def(
          "add_se3_between",
          [](Target& t, int i, int j, const py::array_t<double>& z, const py::object& s, const std::string& loss,
             double scale, const std::string& mode) {
            return t.AddFactor(Se3Between(ProblemOf(t), i, j, z, s), Kernel(loss, scale, mode));
          },
          py::arg("i"), py::arg("j"), py::arg("measurement"), py::arg("sqrt_information") = py::none(),
          py::arg("loss") = "none", py::arg("scale") = 1.0, py::arg("mode") = "component",
          "r = S Log(Z^-1 T_i^-1 T_j), (w, t) order; returns its id")
      .def(
          "add_se3_prior",
          [](Target& t, int i, const py::array_t<double>& z, const py::object& s) {
            return t.AddFactor(Se3Prior(ProblemOf(t), i, z, s));
          },
          py::arg("i"), py::arg("measurement"), py::arg("sqrt_information") = py::none())
      .def(
          "set_constant",
          [](Target& t, int v, bool constant) {
            CheckVariable(ProblemOf(t), v, 0, "variable");
            t.SetConstant(v, constant);
          },
          py::arg("variable"), py::arg("constant") = true)
      .def(
          "values",
          [](const Target& t, int v) {
            const Problem& p = ProblemOf(t);
            CheckVariable(p, v, 0, "variable");
            return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(p.values(v), p.dim(v)));
          },
          py::arg("variable"), "A copy of the variable's current values");
}

}  // namespace

PYBIND11_MODULE(_rise, m) {
  m.doc() = "rise: robust incremental least squares (RISE), bundle adjustment and pose graphs";

  py::class_<IterationRecord>(m, "IterationRecord", "One solver iteration (cost = objective / 2, Ceres's)")
      .def_readonly("iteration", &IterationRecord::iteration)
      .def_readonly("cost", &IterationRecord::cost)
      .def_readonly("cost_change", &IterationRecord::cost_change)
      .def_readonly("gradient_max_norm", &IterationRecord::gradient_max_norm)
      .def_readonly("step_norm", &IterationRecord::step_norm)
      .def_readonly("radius", &IterationRecord::radius)
      .def_readonly("rho", &IterationRecord::rho)
      .def_readonly("accepted", &IterationRecord::accepted)
      .def_property_readonly("step_kind", [](const IterationRecord& r) { return StepKindName(r.step_kind); })
      .def_readonly("iteration_time_s", &IterationRecord::iteration_time_s)
      .def_readonly("cumulative_time_s", &IterationRecord::cumulative_time_s);

  py::class_<Summary>(m, "Summary", "What a solve did (the fields of rise bal --report)")
      .def_readonly("method", &Summary::method)
      .def_property_readonly("termination", [](const Summary& s) { return TerminationTypeName(s.termination); })
      .def_readonly("message", &Summary::message)
      .def_readonly("warnings", &Summary::warnings)
      .def_readonly("initial_cost", &Summary::initial_cost)
      .def_readonly("final_cost", &Summary::final_cost)
      .def_readonly("iterations", &Summary::iterations)
      .def_readonly("accepted_steps", &Summary::accepted_steps)
      .def_readonly("num_threads", &Summary::num_threads)
      .def_readonly("total_time_s", &Summary::total_time_s)
      .def_readonly("records", &Summary::records)
      .def_property_readonly("usable", &Summary::IsSolutionUsable)
      .def("brief_report", &Summary::BriefReport)
      .def("__repr__", &Summary::BriefReport);

  py::class_<BalProblem>(m, "BalProblem", "A BAL file's cameras (C, 9), points (P, 3) and observations")
      .def(py::init(&MakeBal), py::arg("cameras"), py::arg("points"), py::arg("camera_index"),
           py::arg("point_index"), py::arg("observations"),
           "From numpy arrays: cameras (C, 9) angle-axis, t, f, k1, k2; points (P, 3); per observation its camera, "
           "its point and (x, y) in BAL's convention")
      .def_property_readonly("num_cameras", &BalProblem::num_cameras)
      .def_property_readonly("num_points", &BalProblem::num_points)
      .def_property_readonly("num_observations", &BalProblem::num_observations)
      .def_property(
          "cameras", &CamerasOf,
          [](BalProblem& b, const RowMatrix& c) {
            if (c.rows() != b.num_cameras() || c.cols() != 9) throw py::value_error("cameras: expected (C, 9)");
            b.cameras.assign(c.data(), c.data() + c.size());
          })
      .def_property(
          "points", &PointsOf,
          [](BalProblem& b, const RowMatrix& p) {
            if (p.rows() != b.num_points() || p.cols() != 3) throw py::value_error("points: expected (P, 3)");
            b.points.assign(p.data(), p.data() + p.size());
          })
      .def_property_readonly("camera_index",
                             [](const BalProblem& b) {
                               std::vector<int> v;
                               for (const auto& o : b.observations) v.push_back(o.camera);
                               return py::array_t<int>(v.size(), v.data());
                             })
      .def_property_readonly("point_index",
                             [](const BalProblem& b) {
                               std::vector<int> v;
                               for (const auto& o : b.observations) v.push_back(o.point);
                               return py::array_t<int>(v.size(), v.data());
                             })
      .def_property_readonly("observations", [](const BalProblem& b) {
        RowMatrix xy(b.num_observations(), 2);
        for (int k = 0; k < b.num_observations(); ++k) xy.row(k) << b.observations[k].x, b.observations[k].y;
        return xy;
      });
  m.def("read_bal", [](const std::filesystem::path& p) { return Take(ReadBal(p)); }, py::arg("path"),
        "Reads a BAL file (text or bzip2); errors name the file and line");
  m.def("write_bal", [](const BalProblem& b, const std::filesystem::path& p) { Check(WriteBal(b, p)); },
        py::arg("bal"), py::arg("path"), "Writes BAL text atomically (%.16e)");
  m.def(
      "synthetic_bal",
      [](int cameras, int points, double noise, double outliers, std::uint64_t seed) {
        SyntheticBalOptions o;
        o.num_cameras = cameras;
        o.num_points = points;
        o.pixel_noise = noise;
        o.outlier_fraction = outliers;
        o.seed = seed;
        Check(o.Validate());
        SyntheticBal s = MakeSyntheticBal(o);
        return py::make_tuple(s.problem, s.truth);
      },
      py::arg("cameras") = 12, py::arg("points") = 400, py::arg("noise") = 0.5, py::arg("outliers") = 0.02,
      py::arg("seed") = 1, "A ring of cameras around a cloud: (noisy problem, ground truth)");

  py::class_<PoseGraph>(m, "PoseGraph", "Poses (N, 6) as (w, t) and edges with measurements and sqrt information")
      .def(py::init([](const RowMatrix& poses, const std::vector<int>& i, const std::vector<int>& j,
                       const RowMatrix& measurements, const std::vector<Matrix6d>& sqrt_information) {
             if (poses.cols() != 6 || measurements.cols() != 6) {
               throw py::value_error("PoseGraph: poses and measurements must be (N, 6) and (E, 6) as (w, t)");
             }
             const size_t e = i.size();
             if (j.size() != e || static_cast<size_t>(measurements.rows()) != e ||
                 (!sqrt_information.empty() && sqrt_information.size() != e)) {
               throw py::value_error("PoseGraph: i, j, measurements (and sqrt_information) need one row per edge");
             }
             PoseGraph g;
             g.has_initial_poses = true;
             for (Eigen::Index k = 0; k < poses.rows(); ++k) {
               std::array<double, 6> p;
               for (int c = 0; c < 6; ++c) p[c] = poses(k, c);
               g.poses.push_back(p);
             }
             for (size_t k = 0; k < e; ++k) {
               if (i[k] < 0 || j[k] < 0 || i[k] >= poses.rows() || j[k] >= poses.rows() || i[k] == j[k]) {
                 throw py::value_error("PoseGraph: edge " + std::to_string(k) + " (" + std::to_string(i[k]) + ", " +
                                       std::to_string(j[k]) + ") does not join two of the " +
                                       std::to_string(poses.rows()) + " poses");
               }
               PoseGraph::Edge edge;
               edge.i = i[k];
               edge.j = j[k];
               for (int c = 0; c < 6; ++c) edge.measurement[c] = measurements(k, c);
               if (!sqrt_information.empty()) edge.sqrt_information = sqrt_information[k];
               g.edges.push_back(edge);
             }
             return g;
           }),
           py::arg("poses"), py::arg("i"), py::arg("j"), py::arg("measurements"),
           py::arg("sqrt_information") = std::vector<Matrix6d>())
      .def_property_readonly("num_poses", &PoseGraph::num_poses)
      .def_property_readonly("num_edges", &PoseGraph::num_edges)
      .def_property_readonly("poses",
                             [](const PoseGraph& g) {
                               RowMatrix p(g.num_poses(), 6);
                               for (int k = 0; k < g.num_poses(); ++k) {
                                 for (int c = 0; c < 6; ++c) p(k, c) = g.poses[k][c];
                               }
                               return p;
                             })
      .def_property_readonly("edges", [](const PoseGraph& g) {
        std::vector<int> i, j;
        RowMatrix z(g.num_edges(), 6);
        std::vector<Matrix6d> s;
        for (int k = 0; k < g.num_edges(); ++k) {
          i.push_back(g.edges[k].i);
          j.push_back(g.edges[k].j);
          for (int c = 0; c < 6; ++c) z(k, c) = g.edges[k].measurement[c];
          s.push_back(g.edges[k].sqrt_information);
        }
        return py::make_tuple(i, j, z, s);
      });
  m.def(
      "read_pose_graph", [](const std::filesystem::path& p) { return Take(ReadPoseGraph(p)); }, py::arg("path"),
      "Reads EDGE3/VERTEX3 (TORO, iSAM) or g2o SE3:QUAT text");
  m.def(
      "write_pose_graph",
      [](const PoseGraph& g, const std::filesystem::path& p) { Check(WritePoseGraphG2o(g, p)); }, py::arg("graph"),
      py::arg("path"), "Writes g2o text atomically");

  py::class_<ColmapCamera>(m, "ColmapCamera")
      .def(py::init<>())
      .def_readwrite("camera_id", &ColmapCamera::camera_id)
      .def_readwrite("model", &ColmapCamera::model)
      .def_readwrite("width", &ColmapCamera::width)
      .def_readwrite("height", &ColmapCamera::height)
      .def_readwrite("params", &ColmapCamera::params);
  py::class_<ColmapPoint2D>(m, "ColmapPoint2D")
      .def(py::init<>())
      .def_readwrite("xy", &ColmapPoint2D::xy)
      .def_readwrite("point3d_id", &ColmapPoint2D::point3d_id);
  py::class_<ColmapImage>(m, "ColmapImage", "cam_from_world: X_cam = R(qvec) X_world + tvec, qvec = (qw, qx, qy, qz)")
      .def(py::init<>())
      .def_readwrite("image_id", &ColmapImage::image_id)
      .def_readwrite("qvec", &ColmapImage::qvec)
      .def_readwrite("tvec", &ColmapImage::tvec)
      .def_readwrite("camera_id", &ColmapImage::camera_id)
      .def_readwrite("name", &ColmapImage::name)
      .def_readwrite("points2d", &ColmapImage::points2d);
  py::class_<ColmapTrackElement>(m, "ColmapTrackElement")
      .def(py::init<>())
      .def_readwrite("image_id", &ColmapTrackElement::image_id)
      .def_readwrite("point2d_idx", &ColmapTrackElement::point2d_idx);
  py::class_<ColmapPoint3D>(m, "ColmapPoint3D")
      .def(py::init<>())
      .def_readwrite("point3d_id", &ColmapPoint3D::point3d_id)
      .def_readwrite("xyz", &ColmapPoint3D::xyz)
      .def_property(
          "rgb", [](const ColmapPoint3D& p) { return std::vector<int>{p.rgb[0], p.rgb[1], p.rgb[2]}; },
          [](ColmapPoint3D& p, const std::vector<int>& c) {
            if (c.size() != 3) throw py::value_error("rgb: expected three values");
            for (int k = 0; k < 3; ++k) {
              if (c[k] < 0 || c[k] > 255) throw py::value_error("rgb: values must be in 0..255");
              p.rgb[k] = static_cast<uint8_t>(c[k]);
            }
          })
      .def_readwrite("error", &ColmapPoint3D::error)
      .def_readwrite("track", &ColmapPoint3D::track);
  py::class_<ColmapModel>(m, "ColmapModel", "A COLMAP text model (lists are copied: assign whole lists back)")
      .def(py::init<>())
      .def_readwrite("cameras", &ColmapModel::cameras)
      .def_readwrite("images", &ColmapModel::images)
      .def_readwrite("points", &ColmapModel::points);
  m.def(
      "read_colmap_text", [](const std::filesystem::path& d) { return Take(ReadColmapText(d)); },
      py::arg("directory"), "Reads cameras.txt, images.txt and points3D.txt and validates the model");
  m.def(
      "write_colmap_text",
      [](const ColmapModel& model, const std::filesystem::path& d) {
        Check(ValidateColmapModel(model));
        Check(WriteColmapText(model, d));
      },
      py::arg("model"), py::arg("directory"), "Writes the three files atomically into an existing directory");

  py::class_<Problem> problem_class(m, "Problem", "Variables and factors (each with its robust kernel)");
  DefineAdders(&problem_class);
  problem_class.def(py::init<>())
      .def(
          "remove_factor",
          [](Problem& p, int f) {
            if (f < 0 || f >= p.num_factors()) throw py::value_error("factor " + std::to_string(f) + " does not exist");
            p.RemoveFactor(f);
          },
          py::arg("factor"))
      .def("is_constant", &Problem::IsConstant)
      .def_property_readonly("num_variables", &Problem::num_variables)
      .def_property_readonly("num_factors", &Problem::num_factors)
      .def("dim", &Problem::dim)
      .def("role", [](const Problem& p, int v) { return VariableRoleName(p.role(v)); })
      .def("variable_name", &Problem::VariableName)
      .def(
          "set_values",
          [](Problem& p, int v, const py::array_t<double, py::array::c_style | py::array::forcecast>& a) {
            CheckVariable(p, v, 0, "variable");
            const Eigen::VectorXd x = Vector(a, p.dim(v), "values");
            Eigen::Map<Eigen::VectorXd>(p.mutable_values(v), p.dim(v)) = x;
          },
          py::arg("variable"), py::arg("values"))
      .def_property_readonly("parameters",
                             [](const Problem& p) {
                               return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(
                                   p.parameters().data(), static_cast<Eigen::Index>(p.parameters().size())));
                             })
      .def("objective", [](const Problem& p, int threads) { return p.Objective(threads); }, py::arg("threads") = 1,
           "S = sum of C(|r_i|) (the paper's objective)")
      .def("cost", [](const Problem& p, int threads) { return p.Cost(threads); }, py::arg("threads") = 1,
           "S / 2 (Ceres's cost)");

  m.def(
      "bal_problem",
      [](const BalProblem& bal, const std::string& loss, double scale) {
        auto problem = std::make_unique<Problem>();
        const BalProblemIds ids = AddBalToProblem(bal, Kernel(loss, scale, "block"), problem.get());
        return py::make_tuple(std::move(problem), ids.cameras, ids.points);
      },
      py::arg("bal"), py::arg("loss") = "pseudo-huber", py::arg("scale") = 1.0,
      "(Problem, camera ids, point ids): every observation a BAL reprojection factor with the kernel");
  m.def(
      "copy_estimate_to_bal",
      [](const Problem& problem, const std::vector<int>& cameras, const std::vector<int>& points, BalProblem* bal) {
        if (static_cast<int>(cameras.size()) != bal->num_cameras() ||
            static_cast<int>(points.size()) != bal->num_points()) {
          throw py::value_error("copy_estimate_to_bal: one id per camera and per point of the BalProblem");
        }
        for (int c : cameras) CheckVariable(problem, c, 9, "camera variable");
        for (int p : points) CheckVariable(problem, p, 3, "point variable");
        CopyEstimateToBal(problem, BalProblemIds{cameras, points}, bal);
      },
      py::arg("problem"), py::arg("cameras"), py::arg("points"), py::arg("bal"));
  m.def(
      "pose_graph_problem",
      [](const PoseGraph& graph, const std::string& loss, double scale, const std::string& mode) {
        auto problem = std::make_unique<Problem>();
        const PoseGraphIds ids = AddPoseGraphToProblem(graph, Kernel(loss, scale, mode), problem.get());
        // Each part's first pose holds the 6-DoF gauge, as rise posegraph does.
        for (const std::vector<int>& part : PoseGraphComponents(graph)) problem->SetConstant(ids.poses[part[0]], true);
        return py::make_tuple(std::move(problem), ids.poses);
      },
      py::arg("graph"), py::arg("loss") = "none", py::arg("scale") = 1.0, py::arg("mode") = "component",
      "(Problem, pose ids): one SE(3) between factor per edge, each part's first pose held constant");

  m.def(
      "solve",
      [](Problem* problem, const std::string& method, int max_iterations, int threads, bool paper_preset,
         const std::string& linear_solver, const std::function<py::object(const IterationRecord&)>& callback) {
        SolveOptions o;
        o.method = Take(ParseMethod(method));
        o.max_iterations = max_iterations;
        o.num_threads = threads;
        o.paper_preset = paper_preset;
        if (linear_solver == "sparse-qr") {
          o.linear_solver.type = LinearSolverType::kSparseQr;
        } else if (linear_solver != "schur") {
          throw py::value_error("linear_solver '" + linear_solver + "': expected schur or sparse-qr");
        }
        o.callback = IterationCallbackOf(callback);
        Summary s;
        {
          py::gil_scoped_release release;
          s = Solve(o, problem);
        }
        return s;
      },
      py::arg("problem"), py::arg("method") = "dogleg", py::arg("max_iterations") = -1, py::arg("threads") = 1,
      py::arg("paper_preset") = false, py::arg("linear_solver") = "schur", py::arg("callback") = nullptr,
      "Refines the problem in place with a batch method (dogleg, gn, lm, ceres-lm, ceres-dogleg); callback(record) "
      "after each iteration, returning False stops. On failure the estimate is unchanged");

  m.def(
      "solve_bal",
      [](BalProblem* bal, const std::string& method, const std::string& loss, double scale, int threads,
         int max_iterations, const std::vector<int>& constant_cameras,
         const std::function<py::object(const IterationRecord&)>& callback) {
        BalSolveOptions o;
        o.solve.method = Take(ParseMethod(method));
        o.solve.max_iterations = max_iterations;
        o.solve.num_threads = threads;
        o.kernel = Kernel(loss, scale, "block");
        for (int c : constant_cameras) {
          if (c < 0 || c >= bal->num_cameras()) {
            throw py::value_error("constant camera " + std::to_string(c) + ": the problem has " +
                                  std::to_string(bal->num_cameras()) + " cameras");
          }
        }
        o.constant_cameras = constant_cameras;
        o.solve.callback = IterationCallbackOf(callback);
        py::gil_scoped_release release;
        return Solve(o, bal);
      },
      py::arg("bal"), py::arg("method") = "dogleg", py::arg("loss") = "pseudo-huber", py::arg("scale") = 1.0,
      py::arg("threads") = 1, py::arg("max_iterations") = -1, py::arg("constant_cameras") = std::vector<int>(),
      py::arg("callback") = nullptr,
      "rise bal in a call: refines the BalProblem in place with any method, rise and isam camera by camera "
      "(their online defaults); use the estimate only if the summary is usable");
  m.def(
      "solve_pose_graph",
      [](const PoseGraph& graph, const std::string& method, const std::string& loss, double scale, int threads,
         bool paper_preset) {
        PoseGraphSolveOptions o;
        o.solve.paper_preset = paper_preset;  // as rise posegraph: BA-style defaults unless asked
        o.solve.method = Take(ParseMethod(method));
        o.solve.num_threads = threads;
        o.kernel = Kernel(loss, scale, "component");
        Result<PoseGraphRun> run = Status::InvalidArgument("not run");
        {
          py::gil_scoped_release release;
          run = Solve(o, graph);
        }
        PoseGraphRun r = Take(std::move(run));
        PoseGraph solved = graph;
        solved.poses = r.estimate;
        py::dict d;
        d["summary"] = r.summary;
        d["objective"] = r.objective;
        d["initial_objective"] = r.initial_objective;
        d["failed"] = r.failed;
        d["termination"] = r.termination;
        d["time_s"] = r.time_s;
        d["graph"] = solved;
        return d;
      },
      py::arg("graph"), py::arg("method") = "dogleg", py::arg("loss") = "none", py::arg("scale") = 1.0,
      py::arg("threads") = 1, py::arg("paper_preset") = false,
      "rise posegraph in a call: batch, or rise / isam one pose per update; returns summary, objective S, "
      "termination and the solved graph");

  m.def(
      "covariance",
      [](const Problem& problem, const std::optional<std::vector<int>>& variables, const std::string& gauge,
         int threads) {
        const CovarianceOptions o = CovarianceOptionsOf(gauge, threads);
        Result<Covariance> r = Status::InvalidArgument("not computed");
        {
          py::gil_scoped_release release;
          r = ComputeCovariance(problem, variables.value_or(std::vector<int>()), o);
        }
        return CovarianceDict(Take(std::move(r)));
      },
      py::arg("problem"), py::arg("variables") = py::none(), py::arg("gauge") = "constant", py::arg("threads") = 1,
      "{variable: tangent-space covariance block} at the estimate, in the gauge of the constant variables "
      "('constant') or the pseudo-inverse ('min-norm')");

  m.def(
      "sfm",
      [](const py::object& images, const std::optional<std::filesystem::path>& calibration,
         const std::string& features, int max_features, int max_dim, int window, int loop_candidates,
         double min_angle, const std::string& refine_intrinsics, bool final_batch, int threads,
         const std::function<void(py::dict)>& progress, bool ignore_two_view_tracks, double admit_max_error,
         bool final_least_squares, int local_cameras) {
        SfmOptions o;
        o.incremental.local_cameras = local_cameras;
        o.ignore_two_view_tracks = ignore_two_view_tracks;
        o.admit_max_error_px = admit_max_error;
        o.final_least_squares = final_least_squares;
        o.features.type = Take(ParseFeatureType(features));
        o.features.max_features = max_features;
        o.features.max_dim = max_dim;
        o.window = window;
        o.loop_candidates = loop_candidates;
        o.min_angle_deg = min_angle;
        o.final_batch = final_batch;
        o.incremental.num_threads = threads;
        std::optional<CameraCalibration> calib;
        if (calibration) calib = Take(ReadCalibration(*calibration));
        // As rise sfm: a calibration is trusted, a guess is refined (f, k1).
        o.refine_intrinsics = refine_intrinsics == "auto"
                                  ? (calib ? IntrinsicsRefinement::kNone : IntrinsicsRefinement::kFocalRadial)
                                  : Take(ParseIntrinsicsRefinement(refine_intrinsics));
        Check(o.Validate());
        IncrementalSfm sfm(o);
        if (calib) sfm.SetCalibration(*calib);
        // The views: a folder's images in name order, or the paths given,
        // each read and detected on the source's thread while the previous
        // one is registered, as rise sfm does.
        FrameSourceOptions source_options;
        source_options.detect = o.features;
        FrameSource source = (py::isinstance<py::str>(images) || py::hasattr(images, "__fspath__"))
                                 ? Take(FrameSource::Folder(py::cast<std::filesystem::path>(images), source_options))
                                 : Take(FrameSource::Files(py::cast<std::vector<std::filesystem::path>>(images),
                                                           source_options));
        py::list views;
        for (;;) {
          SfmViewReport r;
          {
            py::gil_scoped_release release;
            std::optional<Frame> frame = source.Next();
            if (!frame) break;
            if (!frame->image.ok()) {
              r = sfm.SkipView(frame->name, frame->image.status().message());
            } else {
              r = sfm.AddView(frame->name, std::move(frame->features), frame->features_time_s, frame->exif_focal_px);
            }
          }
          py::dict v;
          v["view"] = r.view;
          v["name"] = r.name;
          v["skipped"] = r.skipped;
          v["registered"] = r.registered;
          v["message"] = r.message;
          v["features"] = r.features;
          v["matches"] = r.matches;
          v["loop_views"] = r.loop_views;
          v["registered_views"] = r.registered_views;
          v["points"] = r.points;
          v["observations"] = r.observations;
          v["observations_removed"] = r.observations_removed;
          v["observations_guided"] = r.observations_guided;
          v["points_merged"] = r.points_merged;
          v["rms_px"] = r.rms_px;
          v["update_time_s"] = r.time_update_s;
          views.append(v);
          if (progress) progress(v);
        }
        Summary summary;
        {
          py::gil_scoped_release release;
          summary = sfm.Finish();
        }
        const SfmReconstruction rec = sfm.Reconstruction();
        py::list cameras, out_images;
        for (const SfmReconstruction::Camera& c : rec.cameras) {
          py::dict d;
          d["intrinsics"] = Eigen::VectorXd(c.intrinsics);
          d["width"] = c.width;
          d["height"] = c.height;
          cameras.append(d);
        }
        for (const SfmReconstruction::View& im : rec.views) {
          py::dict d;
          d["name"] = im.name;
          d["registered"] = im.registered;
          d["camera"] = im.camera;
          d["cam_from_world"] = Eigen::VectorXd(im.cam_from_world);
          out_images.append(d);
        }
        RowMatrix xyz(rec.points.size(), 3);
        Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor> rgb(rec.points.size(), 3);
        std::vector<int> track;
        for (size_t k = 0; k < rec.points.size(); ++k) {
          xyz.row(k) = rec.points[k].X.transpose();
          for (int c = 0; c < 3; ++c) rgb(k, c) = rec.points[k].rgb[c];
          track.push_back(static_cast<int>(rec.points[k].observations.size()));
        }
        py::dict out;
        out["views"] = views;
        out["registered"] = sfm.num_registered();
        out["cameras"] = cameras;
        out["images"] = out_images;
        out["points"] = xyz;
        out["colors"] = rgb;
        out["track_lengths"] = track;
        out["points_two_view_removed"] = sfm.two_view_points_removed();
        out["summary"] = summary;
        return out;
      },
      py::arg("images"), py::arg("calibration") = py::none(), py::arg("features") = "sift",
      py::arg("max_features") = 8000, py::arg("max_dim") = FeatureOptions().max_dim, py::arg("window") = SfmOptions().window,
      py::arg("loop_candidates") = SfmOptions().loop_candidates, py::arg("min_angle") = SfmOptions().min_angle_deg,
      py::arg("refine_intrinsics") = "auto", py::arg("final_batch") = false, py::arg("threads") = 1,
      py::arg("progress") = nullptr, py::arg("ignore_two_view_tracks") = SfmOptions().ignore_two_view_tracks,
      py::arg("admit_max_error") = SfmOptions().admit_max_error_px,
      py::arg("final_least_squares") = SfmOptions().final_least_squares,
      py::arg("local_cameras") = IncrementalOptions().local_cameras,
      "Incremental SfM as rise sfm runs it on a folder (or a list of image paths): RISE refines after every view. "
      "Returns views (the per-view reports), registered, cameras, images (cam_from_world (w, t)), points (N, 3), "
      "colors, track_lengths, points_two_view_removed (ignore_two_view_tracks: COLMAP's default, on) and the "
      "summary; progress(view_report) after each view. admit_max_error: PnP's threshold in pixels (COLMAP's "
      "abs_pose_max_error); final_least_squares: end with the inliers' least-squares fit (COLMAP's global BA)");

  py::class_<UpdateSummary>(m, "UpdateSummary", "One incremental update")
      .def_readonly("update", &UpdateSummary::update)
      .def_readonly("new_variables", &UpdateSummary::new_variables)
      .def_readonly("new_factors", &UpdateSummary::new_factors)
      .def_readonly("relinearized", &UpdateSummary::relinearized)
      .def_property_readonly("step_kind", [](const UpdateSummary& u) { return StepKindName(u.step_kind); })
      .def_readonly("accepted", &UpdateSummary::accepted)
      .def_readonly("rho", &UpdateSummary::rho)
      .def_readonly("radius", &UpdateSummary::radius)
      .def_readonly("step_norm", &UpdateSummary::step_norm)
      .def_readonly("objective", &UpdateSummary::objective)
      .def_readonly("failed", &UpdateSummary::failed)
      .def_readonly("message", &UpdateSummary::message)
      .def_readonly("rows_touched", &UpdateSummary::rows_touched)
      .def_readonly("rows_solved", &UpdateSummary::rows_solved)
      .def_readonly("local_step", &UpdateSummary::local_step)
      .def_readonly("local_variables", &UpdateSummary::local_variables)
      .def_readonly("variables_moved", &UpdateSummary::variables_moved)
      .def_readonly("factors_evaluated", &UpdateSummary::factors_evaluated)
      .def_readonly("time_s", &UpdateSummary::time_s);

  py::class_<IncrementalSolver> solver_class(m, "IncrementalSolver",
                                             "RISE (or iSAM) online: add variables and factors, then update() per time step");
  DefineAdders(&solver_class);
  solver_class.def(py::init([](const std::string& method, const std::string& preset, int relinearize_every, int threads,
                               int local_cameras) {
             IncrementalOptions o;  // the online BA configuration
             if (preset == "pose_graph") {
               o = IncrementalOptions::PoseGraph();
             } else if (preset != "bundle_adjustment") {
               throw py::value_error("preset '" + preset + "': expected pose_graph or bundle_adjustment");
             }
             const Method chosen = Take(ParseMethod(method));
             if (!IsIncremental(chosen)) throw py::value_error("method '" + method + "': expected rise or isam");
             o.method = IncrementalMethodOf(chosen);
             if (relinearize_every > 0) o.relinearize_every = relinearize_every;
             if (local_cameras < -1) {
               throw py::value_error("local_cameras = " + std::to_string(local_cameras) +
                                     ": expected >= 0 (or -1: the preset's)");
             }
             if (local_cameras >= 0) o.local_cameras = local_cameras;
             o.num_threads = threads;
             auto solver = std::make_unique<IncrementalSolver>(o);
             Check(solver->status());
             return solver;
           }),
           py::arg("method") = "rise", py::arg("preset") = "pose_graph", py::arg("relinearize_every") = 0,
           py::arg("threads") = 1, py::arg("local_cameras") = -1)
      .def("update", &IncrementalSolver::Update, py::call_guard<py::gil_scoped_release>(),
           "One time step with everything added since the last call")
      .def("relinearize", &IncrementalSolver::Relinearize, py::call_guard<py::gil_scoped_release>())
      .def(
          "remove_factor", [](IncrementalSolver& s, int f) { Check(s.RemoveFactor(f)); }, py::arg("factor"))
      .def_property_readonly("problem", &IncrementalSolver::problem, py::return_value_policy::reference_internal)
      .def_property_readonly("estimate",
                             [](const IncrementalSolver& s) {
                               return Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(
                                   s.estimate().data(), static_cast<Eigen::Index>(s.estimate().size())));
                             })
      .def_property_readonly("objective", &IncrementalSolver::objective)
      .def_property_readonly("failed", &IncrementalSolver::failed)
      .def_property_readonly("summary", &IncrementalSolver::summary)
      .def(
          "covariance",
          [](const IncrementalSolver& s, const std::optional<std::vector<int>>& variables, const std::string& gauge) {
            return CovarianceDict(
                Take(s.ComputeCovariance(variables.value_or(std::vector<int>()), CovarianceOptionsOf(gauge, 1))));
          },
          py::arg("variables") = py::none(), py::arg("gauge") = "constant",
          "{variable: covariance block} after any update (row-sparse: from the solver's R)");
}

}  // namespace rise::python
