// SPDX-License-Identifier: BSD-3-Clause
// Numerical faults (issue 11): a factor whose residual or Jacobian is NaN
// mid-solve leaves the estimate untouched and is reported by its index and
// variables, by the batch and the incremental solvers alike.
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "rise/model/problem.h"
#include "rise/solve/batch_solvers.h"
#include "rise/solve/incremental.h"

namespace rise {
namespace {

// r = x - target (2-D), with a fault: a NaN residual beyond `cliff`, or a NaN
// Jacobian once the factor has been linearized `clean_linearizations` times.
class FaultyPrior final : public Factor {
 public:
  enum class Fault { kResidualBeyondCliff, kJacobianAfter };
  FaultyPrior(int x, double target, Fault fault, double cliff, int clean_linearizations)
      : Factor(2, {x}), target_(target), fault_(fault), cliff_(cliff), clean_(clean_linearizations) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    const double* x = values[0];
    residual[0] = 10.0 * (x[0] - target_);
    residual[1] = 10.0 * (x[1] - target_);
    if (fault_ == Fault::kResidualBeyondCliff && x[0] > cliff_) residual[0] = std::numeric_limits<double>::quiet_NaN();
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      double* J = jacobians[0];
      J[0] = 10.0, J[1] = 0.0, J[2] = 0.0, J[3] = 10.0;
      if (fault_ == Fault::kJacobianAfter && linearizations_++ >= clean_) J[0] = std::numeric_limits<double>::quiet_NaN();
    }
    return true;
  }

 private:
  double target_;
  Fault fault_;
  double cliff_;
  int clean_;
  mutable int linearizations_ = 0;
};

// A smooth factor beside the faulty one: x pulled towards (2, 2) too.
class Prior final : public Factor {
 public:
  Prior(int x, double target) : Factor(2, {x}), target_(target) {}
  bool Evaluate(const double* const* values, double* residual, double* const* jacobians) const override {
    residual[0] = values[0][0] - target_;
    residual[1] = values[0][1] - target_;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      jacobians[0][0] = 1.0, jacobians[0][1] = 0.0, jacobians[0][2] = 0.0, jacobians[0][3] = 1.0;
    }
    return true;
  }

 private:
  double target_;
};

std::unique_ptr<Factor> MakeFault(int x, FaultyPrior::Fault fault, int clean_linearizations) {
  return std::make_unique<FaultyPrior>(x, 1.0, fault, 0.5, clean_linearizations);
}

Summary SolveBatch(const std::string& method, Problem* p) {
  if (method == "dogleg") return SolveDogLeg(DogLegOptions(), p);
  if (method == "gn") return SolveGaussNewton(GaussNewtonOptions(), p);
  return SolveLevenbergMarquardt(LevenbergMarquardtOptions(), p);
}

const std::vector<double> kStart = {0.0, 0.0};

// A residual that is NaN beyond x0 = 0.5, where both factors pull: the trust
// region methods stop at the edge of the domain; Gauss-Newton's full step
// lands outside it and fails, naming the factor, with the input untouched.
TEST(NumericalFaultTest, BatchSolversStayInsideAFactorsDomain) {
  for (const std::string method : {"dogleg", "gn", "lm"}) {
    SCOPED_TRACE(method);
    Problem p;
    const int x = p.AddVariable(Manifold::kEuclidean, VariableRole::kOther, kStart.data(), 2);
    p.AddFactor(MakeFault(x, FaultyPrior::Fault::kResidualBeyondCliff, 0));
    p.AddFactor(std::make_unique<Prior>(x, 2.0));
    const Summary s = SolveBatch(method, &p);
    if (method == "gn") {
      EXPECT_EQ(s.termination, TerminationType::kFailure);
      EXPECT_NE(s.message.find("factor 0 (variable 0)"), std::string::npos) << s.message;
      EXPECT_EQ(p.parameters(), kStart);
    } else {
      ASSERT_TRUE(s.IsSolutionUsable()) << s.BriefReport();
      EXPECT_LE(p.parameters()[0], 0.5);
      EXPECT_GT(p.parameters()[0], 0.4);  // it got there.
      EXPECT_TRUE(std::isfinite(p.Objective()));
      EXPECT_LT(s.final_cost, s.initial_cost);
    }
  }
}

// A Jacobian that turns NaN at the second linearization: every batch solver
// stops with a failure that names the factor (not a "singular system"), and
// the problem keeps its input values.
TEST(NumericalFaultTest, BatchSolversNameTheFactorWhoseJacobianIsNotFinite) {
  for (const std::string method : {"dogleg", "gn", "lm"}) {
    SCOPED_TRACE(method);
    Problem p;
    const int x = p.AddVariable(Manifold::kEuclidean, VariableRole::kOther, kStart.data(), 2);
    p.AddFactor(std::make_unique<Prior>(x, 2.0));
    p.AddFactor(MakeFault(x, FaultyPrior::Fault::kJacobianAfter, 1));
    const Summary s = SolveBatch(method, &p);
    EXPECT_EQ(s.termination, TerminationType::kFailure) << s.BriefReport();
    EXPECT_NE(s.message.find("factor 1 (variable 0)"), std::string::npos) << s.message;
    EXPECT_NE(s.message.find("Jacobian"), std::string::npos) << s.message;
    EXPECT_EQ(p.parameters(), kStart);
  }
}

// The same faults online. A NaN residual at a proposal: RISE rejects the step
// and stays inside the domain; iSAM, which must take it, stops naming the
// factor, with the estimate and the summary's costs those it started from.
// A NaN Jacobian at a relinearization: both stop naming the factor, and the
// estimate is that of the last good update.
TEST(NumericalFaultTest, IncrementalSolversReportTheFaultyFactorAndKeepTheEstimate) {
  for (const IncrementalMethod method : {IncrementalMethod::kRise, IncrementalMethod::kIsam}) {
    SCOPED_TRACE(IncrementalMethodName(method));
    IncrementalOptions o = IncrementalOptions::PoseGraph();
    o.method = method;
    o.relinearize_every = 1;
    {
      IncrementalSolver s(o);
      const int x = s.AddVariable(Manifold::kEuclidean, VariableRole::kOther, kStart.data(), 2);
      s.AddFactor(MakeFault(x, FaultyPrior::Fault::kResidualBeyondCliff, 0), RobustKernel());
      s.AddFactor(std::make_unique<Prior>(x, 2.0), RobustKernel());
      for (int k = 0; k < 8; ++k) {
        const UpdateSummary u = s.Update();
        if (method == IncrementalMethod::kRise) {
          ASSERT_FALSE(u.failed) << u.message;
          EXPECT_LE(s.estimate()[0], 0.5);
          EXPECT_TRUE(std::isfinite(u.objective));
        } else {
          ASSERT_TRUE(u.failed);
          EXPECT_NE(u.message.find("factor 0 (variable 0)"), std::string::npos) << u.message;
          EXPECT_EQ(s.estimate(), kStart);
          EXPECT_EQ(s.summary().termination, TerminationType::kFailure);
          EXPECT_DOUBLE_EQ(s.summary().initial_cost, 0.5 * (100.0 * 2.0 + 4.0 * 2.0));
          EXPECT_DOUBLE_EQ(s.summary().final_cost, s.summary().initial_cost);
          break;
        }
      }
      if (method == IncrementalMethod::kRise) {
        EXPECT_GT(s.estimate()[0], 0.3);  // it got there.
      }
    }
    {
      IncrementalSolver s(o);
      const int x = s.AddVariable(Manifold::kEuclidean, VariableRole::kOther, kStart.data(), 2);
      s.AddFactor(std::make_unique<Prior>(x, 2.0), RobustKernel());
      s.AddFactor(MakeFault(x, FaultyPrior::Fault::kJacobianAfter, 1), RobustKernel());
      ASSERT_FALSE(s.Update().failed);
      const std::vector<double> good = s.estimate();
      const UpdateSummary u = s.Update();
      ASSERT_TRUE(u.failed);
      EXPECT_NE(u.message.find("factor 1 (variable 0)"), std::string::npos) << u.message;
      EXPECT_NE(u.message.find("Jacobian"), std::string::npos) << u.message;
      EXPECT_EQ(s.estimate(), good);
      for (double v : good) EXPECT_TRUE(std::isfinite(v));
    }
  }
}

}  // namespace
}  // namespace rise
