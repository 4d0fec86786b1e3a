// SPDX-License-Identifier: BSD-3-Clause
// IncrementalSolver's step phases (Algorithm 4, lines 13-24): the dog-leg or
// Gauss-Newton step from R, the objective at the proposal, acceptance and the
// trust region, and the record of the update. The policy that separates RISE
// from iSAM is internal::PolicyOf (incremental_state.h).
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "incremental_state.h"
#include "rise/core/check.h"
#include "rise/core/parallel.h"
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
// Jacobian scaling).
void JacobianScale(const std::vector<double>& column_sq, bool scaling, Eigen::VectorXd* scale) {
  const int n = static_cast<int>(column_sq.size());
  scale->setOnes(n);
  if (!scaling) return;
  for (int i = 0; i < n; ++i) (*scale)[i] = 1.0 / (1.0 + std::sqrt(column_sq[i]));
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
  JacobianScale(R.column_squared_norms(), options_.jacobian_scaling, &scale);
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
  JacobianScale(F.column_squared_norms(), options_.jacobian_scaling, &scale);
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
  JacobianScale(R.column_squared_norms(), options_.jacobian_scaling, &scale);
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

// Phase 5 (Algorithm 4, lines 17-18): the proposal and its gain ratio. Only
// factors whose variables moved (or that are new) are evaluated again; with
// a wildfire threshold (kSchur) a variable whose step barely changed keeps
// its estimate, and the model reduction is that of the step taken.
void IncrementalSolver::EvaluateProposal(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  Timer t_eval;
  const int n_vars = problem_.num_variables();
  const int m = problem_.num_factors();
  const std::vector<double>& estimate = problem_.parameters();
  const VariableThresholds& tau = options_.wildfire_threshold;
  const bool wildfire = st.system->fluid() && (tau.point > 0.0 || tau.other > 0.0 || tau.intrinsics > 0.0);
  p->moved.assign(n_vars, 0);
  p->moved_variables.clear();
  // A local step's h equals delta outside its variables: only they can move.
  auto for_each_stepped = [&](auto&& visit) {
    if (p->local) {
      for (int v : st.local_roots) visit(v);
      for (int v : st.local_points) visit(v);
    } else {
      for (int v = 0; v < n_vars; ++v) visit(v);
    }
  };
  p->taken_where_moved = wildfire;
  if (!wildfire) {
    // The estimate is x_lin [+] delta: a variable whose step equals delta
    // (after a partial back-substitution, most of them) stays where it is.
    p->proposed = estimate;
    p->h_taken = p->h;
    for_each_stepped([&](int v) {
      const int col = st.system->column(v);
      if (col < 0 || problem_.IsConstant(v)) return;
      bool same = true;
      for (int i = 0; i < problem_.dim(v) && same; ++i) same = p->h[col + i] == st.delta[col + i];
      if (same) return;
      const int off = problem_.parameter_offset(v);
      Problem::Plus(problem_.manifold(v), problem_.dim(v), st.x_lin.data() + off, p->h.data() + col,
                    p->proposed.data() + off);
      for (int i = 0; i < problem_.dim(v); ++i) {
        if (!std::isfinite(p->proposed[off + i])) p->finite = false;
        if (p->proposed[off + i] != estimate[off + i]) p->moved[v] = 1;
      }
      if (p->moved[v]) p->moved_variables.push_back(v);
    });
  } else {
    p->proposed = estimate;
    p->h_taken = st.delta;
    bool held_back = false;
    for_each_stepped([&](int v) {
      const int col = st.system->column(v);
      if (col < 0) return;
      const double t = tau.For(problem_.role(v));
      double change = 0.0;
      for (int i = 0; i < problem_.dim(v); ++i) {
        change = std::max(change, std::abs(p->h[col + i] - st.delta[col + i]) / p->scale[col + i]);
      }
      if (!(change > t) && !(t == 0.0 && change > 0.0) && std::isfinite(change)) {
        held_back = held_back || change > 0.0;
        return;
      }
      const int off = problem_.parameter_offset(v);
      Problem::Plus(problem_.manifold(v), problem_.dim(v), st.x_lin.data() + off, p->h.data() + col,
                    p->proposed.data() + off);
      p->h_taken.segment(col, problem_.dim(v)) = p->h.segment(col, problem_.dim(v));
      p->moved[v] = 1;
      p->moved_variables.push_back(v);
      for (int i = 0; i < problem_.dim(v); ++i) {
        if (!std::isfinite(p->proposed[off + i])) p->finite = false;
      }
    });
    if (held_back && p->local) {
      // The local model's reduction for the step taken.
      const SchurSquareRootFactor::LocalModel& lm = p->model;
      Eigen::VectorXd s(lm.b.size());
      for (int i = 0; i < s.size(); ++i) s[i] = p->h_taken[p->local_columns[i]] - st.delta[p->local_columns[i]];
      p->predicted = 2.0 * lm.b.dot(s) - st.system->schur()->LocalSquaredNorm(lm, s);
    } else if (held_back && p->from_estimate) {
      const SquareRootInformation& R = st.system->factor();
      const Eigen::VectorXd Rs = p->Rs - R.Multiply(p->h - p->h_taken);
      p->predicted = 2.0 * p->b.dot(p->h_taken - st.delta) - Rs.squaredNorm();
    } else if (held_back) {
      // L(0) - L(h) = 2 d.Rh - |Rh|^2 for the step actually taken. h and
      // h_taken differ only on held-back variables (in BA mostly points, each
      // its own block of R), so R h_taken = R h - R (h - h_taken) costs a
      // product with a sparse vector, not a pass over all of R.
      const SquareRootInformation& R = st.system->factor();
      const Eigen::VectorXd Rh = p->Rh - R.Multiply(p->h - p->h_taken);
      p->predicted = 2.0 * R.d().dot(Rh) - Rh.squaredNorm();
    }
  }
  u->variables_moved = static_cast<int>(p->moved_variables.size());
  // Only the factors of moved variables, and those not yet evaluated at the
  // estimate (new ones), are evaluated at the proposal; the rest keep theirs.
  std::vector<int>& eval = p->evaluate;
  eval.clear();
  ++st.stamp_value;
  const int live = m - problem_.num_removed_factors();
  int live_stamped = 0;
  // Only this update's new factors lack S_f at the estimate: every update
  // (and a relinearization, a batch refinement) leaves the others valid.
  for (int f = st.first_new_factor; f < m; ++f) {
    if (!st.factor_valid[f]) st.stamp[f] = st.stamp_value, eval.push_back(f), live_stamped += problem_.IsRemoved(f) ? 0 : 1;
  }
  // Cameras and poses first: their long factor lists often cover every
  // factor (in BA each update moves every camera), and then the points'
  // lists, one scattered allocation each, need not be read at all.
  for (int pass = 0; pass < 2 && live_stamped < live; ++pass) {
    const bool points = pass == 1;
    for (size_t k = 0; k < p->moved_variables.size() && live_stamped < live; ++k) {
      const int v = p->moved_variables[k];
      if ((problem_.role(v) == VariableRole::kPoint) != points) continue;
      for (int f : problem_.factors_of(v)) {
        if (st.stamp[f] != st.stamp_value) st.stamp[f] = st.stamp_value, eval.push_back(f), ++live_stamped;
      }
    }
  }
  // Gathered variable by variable, the factors come in no memory order: a
  // camera's observations scatter over the whole point array. Evaluated in
  // id order (BAL: point order), they read factors and points sequentially;
  // when most factors are evaluated, one scan of the stamps yields that order.
  if (eval.size() > static_cast<size_t>(m) / 8) {
    eval.clear();
    for (int f = 0; f < m; ++f) {
      if (st.stamp[f] == st.stamp_value) eval.push_back(f);
    }
  } else {
    std::sort(eval.begin(), eval.end());
  }
  if (p->local || p->from_estimate) {
    // A local step's gain is measured from the estimate: S there needs the
    // new factors' S there too (the rest is cached).
    for (int f = st.first_new_factor; f < m; ++f) {
      if (!st.factor_valid[f]) {
        st.factor_objective[f] = problem_.IsRemoved(f) ? 0.0 : problem_.FactorObjective(f, estimate.data());
        st.factor_valid[f] = 1;
      }
    }
  }
  // S at the estimate over the factors known before this update is a
  // running sum (objective_), and the new factors that have S_f there (the
  // above, or a relinearization's) join it; the evaluated factors change it
  // by what they change, without a pass over every factor.
  double before = objective_;
  for (int f = st.first_new_factor; f < m; ++f) before += st.factor_valid[f] ? st.factor_objective[f] : 0.0;
  p->objective_before = before;
  const int ne = static_cast<int>(eval.size());
  p->trial.resize(ne);
  std::vector<double> change(NumChunks(ne, options_.num_threads), 0.0);
  ParallelFor(ne, options_.num_threads, [&](int begin, int end, int thread) {
    double sum = 0.0;
    for (int k = begin; k < end; ++k) {
      const int f = eval[k];
      p->trial[k] = problem_.FactorObjective(f, p->proposed.data());
      sum += p->trial[k] - (st.factor_valid[f] ? st.factor_objective[f] : 0.0);
    }
    change[thread] = sum;
  });
  p->objective = before;
  for (double c : change) p->objective += c;
  u->factors_evaluated = static_cast<int>(eval.size());
  p->actual = (p->local || p->from_estimate ? p->objective_before : st.objective_lin) - p->objective;
  u->rho = GainRatio(p->actual, p->predicted);
  u->evaluate_time_s = t_eval.ElapsedSeconds();
}

// Phase 6 (Algorithm 4, lines 19-24): accept or keep the last estimate, and
// the trust radius (Algorithm 2).
Status IncrementalSolver::Conclude(Proposal* p, UpdateSummary* u) {
  State& st = *state_;
  const MethodPolicy policy = PolicyOf(options_.method);
  if (!policy.reject) {
    if (!p->finite) return Status::Numerical("early termination: the Gauss-Newton step made the estimate non-finite");
    if (!std::isfinite(p->objective)) {
      // Name the factor: the estimate is finite, the model left its domain.
      size_t k = 0;
      while (k < p->trial.size() && std::isfinite(p->trial[k])) ++k;
      if (k == p->trial.size()) {
        return Status::Numerical("early termination: the objective overflows at the Gauss-Newton step's estimate");
      }
      return Status::Numerical("early termination: " + problem_.FactorDescription(p->evaluate[k]) +
                               " is undefined or not finite at the Gauss-Newton step's estimate");
    }
    u->accepted = true;
  } else {
    u->accepted = p->finite && u->rho > 0.0;  // Algorithm 4, line 20.
    if (p->degenerate && p->finite) {
      // A zero or rounding-level step (an exact fit, or nothing new to fit):
      // its gain ratio measures rounding, so Delta stays.
      u->degenerate_step = true;
      ++st.degenerate_steps;
    } else {
      st.radius = std::min(UpdateTrustRadius(u->rho, u->step_norm, st.radius), options_.max_radius);
    }
    u->radius = st.radius;
  }
  const int m = problem_.num_factors();
  if (u->accepted) {
    if (p->local) st.stepped_locally = true;
    // The proposal differs from the estimate at the moved variables alone,
    // and (wildfire) h_taken from delta there too: a local step copies what
    // it moved, not the whole estimate.
    for (int v : p->moved_variables) {
      std::copy_n(p->proposed.data() + problem_.parameter_offset(v), problem_.dim(v), problem_.mutable_values(v));
    }
    if (p->taken_where_moved) {
      for (int v : p->moved_variables) {
        const int col = st.system->column(v);
        st.delta.segment(col, problem_.dim(v)) = p->h_taken.segment(col, problem_.dim(v));
      }
    } else {
      st.delta = p->h_taken;
    }
    for (size_t k = 0; k < p->evaluate.size(); ++k) {
      st.factor_objective[p->evaluate[k]] = p->trial[k];
      st.factor_valid[p->evaluate[k]] = 1;  // every factor not yet valid was evaluated.
    }
    objective_ = p->objective;
    for (int v : p->moved_variables) st.last_moved[v] = st.updates;
  } else {
    // Keep the last accepted estimate (new variables at their initial
    // values); only the new factors have no cached objective there yet.
    Timer t_reval;
    const std::vector<double>& estimate = problem_.parameters();
    for (int f = st.first_new_factor; f < m; ++f) {
      if (!st.factor_valid[f]) {
        st.factor_objective[f] = problem_.FactorObjective(f, estimate.data());
        st.factor_valid[f] = 1;
      }
      objective_ += st.factor_objective[f];
    }
    u->evaluate_time_s += t_reval.ElapsedSeconds();
  }
  if (!std::isfinite(objective_)) return Status::Numerical("the objective is not finite at the estimate");
  u->objective = objective_;
  if (u->accepted && !p->degenerate && policy.reject && !st.system->fluid() && options_.relinearize_model_error > 0.0 &&
      options_.robustification == Robustification::kSqrtCost && options_.regularization == 0.0 &&
      st.robust_factors == 0) {
    // |r + J h|^2 = |e|^2 + |d - R h|^2 with |r|^2 = S(x_lin) = |e|^2 + |d|^2,
    // so S(x_lin) - predicted is the model's S at the estimate.
    constexpr double kExactFitPerRow = 1e-16;
    const double error = std::abs(p->actual - p->predicted);
    const double floor = kExactFitPerRow * static_cast<double>(st.residual_rows);
    st.model_stale = error > options_.relinearize_model_error * std::max(objective_, floor);
    u->model_stale = st.model_stale;
  }
  return Status::Ok();
}

void IncrementalSolver::Record(const Proposal& p, UpdateSummary* u) {
  State& st = *state_;
  const Eigen::VectorXd& g = st.system->gradient();
  IterationRecord rec;
  rec.iteration = u->update;
  rec.cost = 0.5 * objective_;
  rec.cost_change = u->accepted ? 0.5 * p.actual : 0.0;
  rec.gradient_max_norm = g.size() > 0 ? g.cwiseAbs().maxCoeff() : 0.0;
  rec.step_norm = u->step_norm;
  rec.radius = u->radius;
  rec.rho = u->rho;
  rec.accepted = u->accepted;
  rec.step_kind = u->step_kind;
  rec.iteration_time_s = u->time_s;
  summary_.total_time_s += u->time_s;
  rec.cumulative_time_s = summary_.total_time_s;
  if (summary_.iterations == 0) summary_.initial_cost = 0.5 * st.objective_lin;
  summary_.iterations = u->update;
  summary_.accepted_steps += u->accepted ? 1 : 0;
  summary_.linear_solves += 1;
  summary_.final_cost = 0.5 * objective_;
  summary_.linearize_time_s += u->linearize_time_s;
  summary_.linear_solve_time_s += u->factor_time_s + u->solve_time_s;
  summary_.evaluate_time_s += u->evaluate_time_s;
  summary_.message = std::to_string(u->update) + " updates, last step " + (u->accepted ? "accepted" : "rejected");
  if (st.degenerate_steps > 0) {
    summary_.message += "; " + std::to_string(st.degenerate_steps) + " rounding-level steps left Delta unchanged";
  }
  if (st.radius_floors > 0) {
    summary_.message += "; Delta raised to its floor " + std::to_string(st.radius_floors) + " times";
  }
  summary_.records.push_back(rec);
  updates_.push_back(*u);
}

}  // namespace rise
