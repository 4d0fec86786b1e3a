// SPDX-License-Identifier: BSD-3-Clause
// --covariance FILE of rise bal and rise posegraph: marginal covariances at
// the solved estimate, as JSON (fields in README.md).
#include <string>
#include <vector>

#include "commands.h"
#include "rise/solve/covariance.h"

namespace rise::app {

Result<CovarianceGauge> ParseCovarianceGauge(const std::string& name) {
  if (name == "constant") return CovarianceGauge::kConstantVariables;
  if (name == "min-norm") return CovarianceGauge::kMinimumNorm;
  return Status::InvalidArgument("--covariance-gauge '" + name + "': expected constant or min-norm");
}

Status StageCovariance(const Problem& problem, CovarianceGauge gauge, int threads, const std::string& path,
                       FileTransaction* outputs, nlohmann::json* report) {
  CovarianceOptions o;
  o.gauge = gauge;
  o.num_threads = threads;
  Result<Covariance> c = ComputeCovariance(problem, {}, o);
  if (!c.ok()) return c.status();
  // Each variable by its role and its index among that role ("camera 3" is
  // BAL's camera 3, "pose 7" the graph's pose 7).
  std::vector<int> role_index(problem.num_variables());
  int counts[kNumVariableRoles] = {};
  for (int v = 0; v < problem.num_variables(); ++v) role_index[v] = counts[static_cast<int>(problem.role(v))]++;
  nlohmann::json blocks = nlohmann::json::array();
  for (size_t i = 0; i < c->variables.size(); ++i) {
    const int v = c->variables[i];
    const Eigen::MatrixXd& m = c->blocks[i];
    nlohmann::json rows = nlohmann::json::array();
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      std::vector<double> row(m.cols());
      for (Eigen::Index k = 0; k < m.cols(); ++k) row[k] = m(r, k);
      rows.push_back(row);
    }
    blocks.push_back({{"role", VariableRoleName(problem.role(v))},
                      {"index", role_index[v]},
                      {"covariance", rows}});
  }
  nlohmann::json j;
  j["gauge"] = c->gauge;
  j["source"] = c->source;
  j["num_parameters"] = c->num_parameters;
  j["factor_nonzeros"] = c->factor_nonzeros;
  j["time_s"] = c->time_s;
  j["blocks"] = blocks;
  if (report != nullptr) {
    *report = {{"file", path},
               {"gauge", c->gauge},
               {"blocks", c->variables.size()},
               {"num_parameters", c->num_parameters},
               {"time_s", c->time_s}};
  }
  // nlohmann writes doubles to round-trip: a covariance read back is the one computed.
  return outputs->AddText(path, j.dump() + "\n");
}

}  // namespace rise::app
