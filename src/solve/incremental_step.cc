// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSolver's step (Algorithm 4, lines 13-16): the dog-leg or
// Gauss-Newton step from R, from x_lin, local, or global from the estimate.
// The proposal it leads to, acceptance and the record of the update are in
// incremental_proposal.cc. The policy that separates RISE from iSAM is
// internal::PolicyOf (incremental_state.h).
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "incremental_state.h"
#include "rise/core/check.h"
#include "rise/core/timer.h"
#include "rise/solve/trust_region.h"

namespace rise {
namespace {

using internal::MethodPolicy;
using internal::PolicyOf;

std::string Format(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

bool AllFinite(const Eigen::VectorXd& v) { return v.allFinite(); }

// Delta is kept at least this fraction of the scaled Gauss-Newton step.
constexpr double kRadiusFloorFraction = 1e-6;

// The trust-region metric: h = s .* h~, s_i = 1 / (1 + |R e_i|) (1 without
// Jacobian scaling). s_i is computed again only where |R e_i| changed since
// `seen`: a local step changes the root's columns and its re-eliminated
// points', and a square root and a division on every column took 0.1 ms of a
// late ladybug-73 update.
void JacobianScale(const std::vector<double>& column_sq, bool scaling, std::vector<double>* seen,
                   Eigen::VectorXd* scale) {
  const int n = static_cast<int>(column_sq.size());
  if (!scaling) {
    scale->setOnes(n);
    seen->clear();
    return;
  }
  // Both are truncated or extended together, so s_i = f(seen_i) throughout.
  const int kept = std::min<int>(n, std::min<int>(static_cast<int>(seen->size()), static_cast<int>(scale->size())));
  seen->resize(kept);
  scale->conservativeResize(n);
  for (int i = 0; i < kept; ++i) {
    if (column_sq[i] == (*seen)[i]) continue;
    (*seen)[i] = column_sq[i];
    (*scale)[i] = 1.0 / (1.0 + std::sqrt(column_sq[i]));
  }
  for (int i = kept; i < n; ++i) {
    seen->push_back(column_sq[i]);
    (*scale)[i] = 1.0 / (1.0 + std::sqrt(column_sq[i]));
  }
}

// iSAM's early termination on a singular R, naming the column.
Status SingularFailure(const SquareRootInformation& R, double ratio) {
  const int zero = R.FirstZeroDiagonal();
  return Status::Numerical("early termination: R is singular (min |R_ii| / |R e_i| = " + Format(ratio) +
                           (zero >= 0 ? ", zero diagonal at column " + std::to_string(zero) : std::string()) +
                           "): rank-deficient Jacobian");
}

// A dog-leg step in the scaled variables, h~ = a h~_sd + beta h~_gn, so that
// R h follows from R h_sd and R h_gn without another pass over R.
struct Blend {
  Eigen::VectorXd h_scaled;
  double a = 0.0, beta = 1.0;
};

// The dog-leg between the scaled steepest-descent and Gauss-Newton steps
// within Delta (the Cauchy point alone when R is singular), for every kind
// of step (from x_lin, local, global from the estimate).
Blend DogLegWithin(const Eigen::VectorXd& h_gn_scaled, const Eigen::VectorXd& h_sd_scaled, bool singular,
                          double ratio, double* radius, int* radius_floors, UpdateSummary* u,
                          std::vector<std::string>* warnings) {
  Blend out;
  const double sd_norm = h_sd_scaled.norm();
  if (singular) {
    // No Gauss-Newton step: fall back to the Cauchy point along -g.
    out.a = sd_norm > *radius ? *radius / sd_norm : 1.0;
    out.beta = 0.0;
    out.h_scaled = out.a * h_sd_scaled;
    u->step_kind = StepKind::kSteepestDescent;
    u->message = "R is singular (min |R_ii| / |R e_i| = " + Format(ratio) + "): steepest-descent step";
    warnings->push_back("update " + std::to_string(u->update) + ": " + u->message);
  } else {
    // Delta below a millionth of the step the current model asks for is a
    // collapsed region, not a measured one: online, the model changes with
    // every update, and a radius that shrank through a stretch of bad or
    // rounding-level steps would otherwise never let the estimate move again.
    const double floor = kRadiusFloorFraction * h_gn_scaled.norm();
    if (*radius < floor) {
      if (!u->message.empty()) u->message += "; ";
      u->message += "trust radius " + Format(*radius) + " raised to its floor " + Format(floor) +
                    " (1e-6 of the Gauss-Newton step)";
      *radius = floor;
      ++*radius_floors;
    }
    DogLegStep step = ComputeDogLegStep(h_gn_scaled, h_sd_scaled, *radius);
    u->step_kind = step.kind;
    if (step.kind == StepKind::kSteepestDescent) {
      out.a = sd_norm > 0.0 ? step.h.norm() / sd_norm : 0.0;
      out.beta = 0.0;
    } else if (step.kind == StepKind::kBlend) {
      out.a = 1.0 - step.beta;
      out.beta = step.beta;
    }
    out.h_scaled = std::move(step.h);
  }
  u->step_norm = out.h_scaled.norm();
  return out;
}

}  // namespace

// Phase 4 (Algorithm 4, lines 13-16): h_gn from R h = d; alpha = |g|^2 /
// |R g|^2 (eq. 30); the dog-leg step (RISE) or h_gn (iSAM); the exact model
// reduction L(0) - L(h) = |d|^2 - |d - R h|^2.
Status IncrementalSolver::ComputeStep(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  const MethodPolicy policy = PolicyOf(options_.method);
  Timer t_solve;
  const SquareRootInformation& R = st.system->factor();
  const Eigen::VectorXd& g = st.system->gradient();
  const int n = R.size();
  // Vectors over the columns live in the Proposal, kept across updates.
  Eigen::VectorXd& scale = p->scale;
  JacobianScale(R.column_squared_norms(), options_.jacobian_scaling, &p->scale_column_sq, &scale);
  // Steepest descent in the scaled variables: h~_sd = -alpha s.*g, i.e.
  // h_sd = -alpha q with q = s.*s.*g, alpha = |s.*g|^2 / |R q|^2 (eq. 30).
  Eigen::VectorXd& q = p->q;
  q = scale.cwiseProduct(scale).cwiseProduct(g);
  Eigen::VectorXd& h_gn = p->h_gn;
  Eigen::VectorXd& Rq = p->Rq;
  if (st.system->kind() == IncrementalFactorization::kRowSparse) {
    // h_gn and R q are updated from the rows that changed (partial
    // back-substitution); in full after a relinearization.
    Eigen::VectorXd& tolerance = p->tolerance;
    tolerance.resize(n);
    const std::vector<double>& column_sq = R.column_squared_norms();
    const VariableThresholds& tau = options_.back_substitution_threshold;
    for (int v = 0; v < problem_.num_variables(); ++v) {
      const int col = st.system->column(v);
      if (col < 0) continue;
      const double t = tau.For(problem_.role(v));
      for (int i = col; i < col + problem_.dim(v); ++i) tolerance[i] = t / (1.0 + std::sqrt(column_sq[i]));
    }
    internal::StepVectors& sv = st.step_vectors;
    const bool updated = st.system->UpdateStepVectors(q, tolerance, policy.dog_leg, &sv);
    RISE_CHECK(updated);
    h_gn = sv.h_gn;
    if (policy.dog_leg) Rq = sv.Rq;
    u->rows_solved = sv.rows_solved;
  } else {
    // The Schur factor's passes are parallel over points themselves, and
    // read each point's block once for both.
    if (policy.dog_leg) {
      R.SolveAndMultiply(q, &h_gn, &Rq);
    } else {
      h_gn = R.Solve();
    }
  }
  const double ratio = R.DiagonalRatio();
  const bool singular = !(ratio > options_.singular_tolerance) || !AllFinite(h_gn);
  Eigen::VectorXd& h = p->h;
  // h = a h_sd + b h_gn, so R h = -a alpha R q + b d needs no third pass.
  double a = 0.0, b = 1.0, alpha = 0.0;
  if (!policy.dog_leg) {
    if (singular) return SingularFailure(R, ratio);
    h = h_gn;
    u->step_kind = StepKind::kGaussNewton;
    u->step_norm = h.norm();
  } else {
    alpha = SteepestDescentScale(scale.cwiseProduct(g).squaredNorm(), Rq.squaredNorm());
    const Eigen::VectorXd h_sd_scaled = -alpha * scale.cwiseProduct(g);
    const Eigen::VectorXd h_gn_scaled = singular ? Eigen::VectorXd() : Eigen::VectorXd(h_gn.cwiseQuotient(scale));
    const Blend blend = DogLegWithin(h_gn_scaled, h_sd_scaled, singular, ratio, &st.radius, &st.radius_floors, u,
                                     &summary_.warnings);
    a = blend.a;
    b = blend.beta;
    h = scale.cwiseProduct(blend.h_scaled);
  }
  // Exact model reduction L(0) - L(h) = |d|^2 - |d - R h|^2 = 2 d.Rh - |Rh|^2.
  Eigen::VectorXd& Rh = p->Rh;
  Rh = b * R.d();
  if (a != 0.0) Rh -= (a * alpha) * Rq;
  p->predicted = 2.0 * R.d().dot(Rh) - Rh.squaredNorm();
  p->degenerate = !(p->predicted > 0.0) || AtRoundingLevel(h);
  st.last_step = h;
  st.last_step_radius = st.radius;
  st.scale = scale;  // the metric the next update's relinearization test reads.
  u->solve_time_s = t_solve.ElapsedSeconds();
  return Status::Ok();
}

// Phase 4, local (IncrementalOptions::local_cameras): the same dog-leg on the
// model of the local variables alone, every other one held at its estimate
// (SchurSquareRootFactor::BuildLocalModel), from the estimate x_lin [+]
// delta: s from h_gn = argmin |e - R s|^2 and the steepest descent along
// b = R^T e, e = d - R delta; its model reduction is |e|^2 - |e - R s|^2 =
// 2 b.s - |R s|^2.
Status IncrementalSolver::ComputeLocalStep(Proposal* p, UpdateSummary* u, bool* local) {
  State& st = *state_;
  const MethodPolicy policy = PolicyOf(options_.method);
  Timer t_solve;
  *local = false;
  const internal::IncrementalSystem& sys = *st.system;
  const SchurSquareRootFactor& F = *sys.schur();
  std::vector<int>& roots = st.ids;
  roots.clear();
  for (int v : st.local_roots) roots.push_back(sys.schur_index(v));
  std::vector<int> points;
  points.reserve(st.local_points.size());
  for (int v : st.local_points) points.push_back(sys.schur_index(v));
  SchurSquareRootFactor::LocalModel& m = p->model;
  if (!F.BuildLocalModel(roots, points, st.delta, &m).ok()) return Status::Ok();  // the caller steps globally.
  const int k = static_cast<int>(m.b.size());
  Eigen::VectorXd& scale = p->scale;
  JacobianScale(F.column_squared_norms(), options_.jacobian_scaling, &p->scale_column_sq, &scale);
  std::vector<int>& cols = p->local_columns;
  cols.resize(k);
  Eigen::VectorXd sl(k);
  for (size_t j = 0; j < m.variables.size(); ++j) {
    const int col = F.column(m.variables[j]);
    for (int x = 0; x < F.dim(m.variables[j]); ++x) {
      cols[m.offset[j] + x] = col + x;
      sl[m.offset[j] + x] = scale[col + x];
    }
  }
  if (!m.h_gn.allFinite()) return Status::Ok();
  // |R s|^2 without another pass: s = a alpha q + beta s_gn, and on the local
  // columns R^T R s_gn = b (s_gn minimizes |e - R s|^2), so R q.R s_gn = q.b
  // and |R s_gn|^2 = s_gn.b.
  const double gn_b = m.h_gn.dot(m.b);
  Eigen::VectorXd s;
  double Rs2 = gn_b;
  if (!policy.dog_leg) {
    s = m.h_gn;
    u->step_kind = StepKind::kGaussNewton;
    u->step_norm = s.norm();
  } else {
    const Eigen::VectorXd q = sl.cwiseProduct(sl).cwiseProduct(m.b);
    const double Rq2 = F.LocalSquaredNorm(m, q);
    const double alpha = SteepestDescentScale(sl.cwiseProduct(m.b).squaredNorm(), Rq2);
    const Eigen::VectorXd h_sd_scaled = alpha * sl.cwiseProduct(m.b);
    const Blend blend = DogLegWithin(m.h_gn.cwiseQuotient(sl), h_sd_scaled, false, 1.0, &st.radius,
                                     &st.radius_floors, u, &summary_.warnings);
    s = sl.cwiseProduct(blend.h_scaled);
    const double c = blend.a * alpha;
    Rs2 = c * c * Rq2 + 2.0 * c * blend.beta * q.dot(m.b) + blend.beta * blend.beta * gn_b;
  }
  p->predicted = 2.0 * m.b.dot(s) - Rs2;
  p->local_origin.resize(k);
  for (int i = 0; i < k; ++i) p->local_origin[i] = st.delta[cols[i]];
  p->h = st.delta;
  p->h_gn = st.delta;
  for (int i = 0; i < k; ++i) {
    p->h[cols[i]] += s[i];
    p->h_gn[cols[i]] += m.h_gn[i];
  }
  p->degenerate = !(p->predicted > 0.0) || AtRoundingLevel(p->h, &st.delta, /*local=*/true);
  p->local = true;
  st.last_step = p->h;
  st.last_step_radius = st.radius;
  st.scale = scale;
  u->local_step = !st.local_all;
  u->local_variables = static_cast<int>(m.variables.size());
  u->solve_time_s = t_solve.ElapsedSeconds();
  *local = true;
  return Status::Ok();
}

// Phase 4, global from the estimate (local steps on, every global_step_every
// updates): the dog-leg of the model |e - R s|^2, e = d - R delta, over every
// variable. h_gn from x_lin is the same as in ComputeStep (s_gn = h_gn -
// delta); the steepest descent follows b = R^T e, the model's at the
// estimate, and Delta bounds s, as in the local steps between.
Status IncrementalSolver::ComputeStepFromEstimate(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  const MethodPolicy policy = PolicyOf(options_.method);
  Timer t_solve;
  const SchurSquareRootFactor& R = *st.system->schur();
  Eigen::VectorXd& scale = p->scale;
  JacobianScale(R.column_squared_norms(), options_.jacobian_scaling, &p->scale_column_sq, &scale);
  Eigen::VectorXd& h_gn = p->h_gn;
  Eigen::VectorXd& e = p->Rh;  // scratch: d - R delta.
  R.SolveAndMultiply(st.delta, &h_gn, &e);
  e = R.d() - e;
  p->b = R.MultiplyTransposed(e);
  const Eigen::VectorXd s_gn = h_gn - st.delta;
  const double ratio = R.DiagonalRatio();
  const bool singular = !(ratio > options_.singular_tolerance) || !AllFinite(h_gn);
  Eigen::VectorXd s;
  if (!policy.dog_leg) {
    if (singular) return SingularFailure(R, ratio);
    s = s_gn;
    p->Rs = e;  // R s_gn = R h_gn - R delta = e.
    u->step_kind = StepKind::kGaussNewton;
    u->step_norm = s.norm();
  } else {
    p->q = scale.cwiseProduct(scale).cwiseProduct(p->b);
    p->Rq = R.Multiply(p->q);
    const double alpha = SteepestDescentScale(scale.cwiseProduct(p->b).squaredNorm(), p->Rq.squaredNorm());
    const Eigen::VectorXd h_sd_scaled = alpha * scale.cwiseProduct(p->b);
    const Eigen::VectorXd s_gn_scaled = singular ? Eigen::VectorXd() : Eigen::VectorXd(s_gn.cwiseQuotient(scale));
    const Blend blend = DogLegWithin(s_gn_scaled, h_sd_scaled, singular, ratio, &st.radius, &st.radius_floors, u,
                                     &summary_.warnings);
    s = scale.cwiseProduct(blend.h_scaled);
    p->Rs = blend.beta * e;
    if (blend.a != 0.0) p->Rs += (blend.a * alpha) * p->Rq;
  }
  p->predicted = 2.0 * p->b.dot(s) - p->Rs.squaredNorm();
  p->origin = st.delta;
  p->h = st.delta + s;
  p->degenerate = !(p->predicted > 0.0) || AtRoundingLevel(s);
  p->from_estimate = true;
  st.last_step = p->h;
  st.last_step_radius = st.radius;
  st.scale = scale;
  u->solve_time_s = t_solve.ElapsedSeconds();
  return Status::Ok();
}

// A step that changes every variable by at most a few units in the last
// place of its largest coordinate cannot change S beyond rounding either.
bool IncrementalSolver::AtRoundingLevel(const Eigen::VectorXd& to, const Eigen::VectorXd* from, bool local) const {
  const State& st = *state_;
  constexpr double kUlps = 16.0 * std::numeric_limits<double>::epsilon();
  auto moves = [&](int v) {
    const int col = st.system->column(v);
    if (col < 0 || problem_.IsConstant(v)) return false;
    const int off = problem_.parameter_offset(v);
    double size = 0.0, step = 0.0;
    for (int i = 0; i < problem_.dim(v); ++i) {
      size = std::max(size, std::abs(st.x_lin[off + i]));
      step = std::max(step, std::abs(from != nullptr ? to[col + i] - (*from)[col + i] : to[col + i]));
    }
    return !(step <= kUlps * size);
  };
  if (local) {
    return std::none_of(st.local_roots.begin(), st.local_roots.end(), moves) &&
           std::none_of(st.local_points.begin(), st.local_points.end(), moves);
  }
  for (int v = 0; v < problem_.num_variables(); ++v) {
    if (moves(v)) return false;
  }
  return true;
}

}  // namespace rise
