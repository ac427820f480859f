// Ceres as an independent verifier:
//  1. An L2-regularised logistic regression written in symflow ops is minimised by Ceres
//     (ceres::GradientProblem + LBFGS, gradient from symflow's backward) and by symflow's own SGD
//     with momentum (full batch); both must reach the same optimum.
//  2. ceres::GradientChecker compares the Jacobian of an nn::MLP (rows from symflow's backward)
//     with Ceres's own numeric differentiation.
#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>

#include "nn/init.h"
#include "nn/layers.h"
#include "nn/optim.h"

namespace symflow::nn {
namespace {

using ad::Param;
using ad::Tape;
using ad::Tensor;
using ad::Var;

constexpr int kN = 200, kD = 5;
constexpr double kLambda = 0.05;

// Features x ~ N(0, 1); labels y = sign(x.w* + 0.3 + noise) in {-1, +1}, with label noise so
// that the data are not separable.
struct Data {
  Tensor<double> x{{kN, kD}};
  Tensor<double> y{{kN}};
  Data() {
    Rng rng(2024);
    const double w_true[kD] = {1.5, -2.0, 0.5, 0.0, 1.0};
    for (int n = 0; n < kN; ++n) {
      double z = 0.3;
      for (int d = 0; d < kD; ++d) z += w_true[d] * (x[n * kD + d] = standard_normal(rng));
      y[n] = (z + 1.5 * standard_normal(rng)) > 0 ? 1.0 : -1.0;
    }
  }
};

// loss(w, b) = mean_n log(1 + exp(-y_n (x_n . w + b))) + lambda/2 |w|^2, in symflow ops.
// W (1, D), b (1).
Var<double> logistic_loss(Tape<double>& t, const Data& data, Param<double>& w, Param<double>& b) {
  Var<double> z = ad::reshape(ad::linear(t.constant(data.x), t.param(w), t.param(b)), {kN});
  Var<double> margin = ad::mul(z, t.constant(data.y));
  Var<double> nll = ad::mean(ad::log(ad::add_scalar(ad::exp(ad::scale(margin, -1.0)), 1.0)));
  return ad::add(nll, ad::scale(ad::sum(ad::square(t.param(w))), 0.5 * kLambda));
}

// Ceres's view: x = (w_0..w_{D-1}, b); cost and gradient from the tape.
class LogisticFunction : public ceres::FirstOrderFunction {
 public:
  explicit LogisticFunction(const Data& data) : data_(data) {}
  bool Evaluate(const double* params, double* cost, double* gradient) const override {
    for (int d = 0; d < kD; ++d) w_.value[d] = params[d];
    b_.value[0] = params[kD];
    tape_.clear();
    Var<double> loss = logistic_loss(tape_, data_, w_, b_);
    *cost = tape_.item(loss);
    if (gradient) {
      w_.zero_grad();
      b_.zero_grad();
      tape_.backward(loss);
      for (int d = 0; d < kD; ++d) gradient[d] = w_.grad[d];
      gradient[kD] = b_.grad[0];
    }
    return true;
  }
  int NumParameters() const override { return kD + 1; }

 private:
  const Data& data_;
  mutable Param<double> w_{"w", {1, kD}}, b_{"b", {1}};
  mutable Tape<double> tape_;
};

TEST(CeresCrossCheck, LogisticRegressionOptimumMatchesSymflowSGD) {
  const Data data;
  // Ceres: LBFGS to a tight gradient tolerance.
  std::vector<double> xc(kD + 1, 0.0);
  ceres::GradientProblem problem(new LogisticFunction(data));
  ceres::GradientProblemSolver::Options options;
  options.line_search_direction_type = ceres::LBFGS;
  options.max_num_iterations = 500;
  options.gradient_tolerance = 1e-14;
  options.function_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  ceres::GradientProblemSolver::Summary summary;
  ceres::Solve(options, problem, xc.data(), &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();

  // symflow: full-batch heavy-ball SGD on the same loss.
  Param<double> w("w", {1, kD}), b("b", {1});
  SGD<double> opt({&w, &b}, {.lr = 0.5, .momentum = 0.8});
  Tape<double> tape;
  double g_norm = 1.0;
  for (int it = 0; it < 3000 && g_norm > 1e-13; ++it) {
    tape.clear();
    opt.zero_grad();
    tape.backward(logistic_loss(tape, data, w, b));
    g_norm = grad_norm<double>({&w, &b});
    opt.step();
  }
  EXPECT_LT(g_norm, 1e-10);
  double max_abs = 0;
  for (double v : xc) max_abs = std::max(max_abs, std::abs(v));
  ASSERT_GT(max_abs, 0.5);  // a non-trivial optimum
  for (int d = 0; d < kD; ++d)
    EXPECT_NEAR(w.value[d], xc[d], 1e-6 * std::max(1.0, std::abs(xc[d]))) << "w" << d;
  EXPECT_NEAR(b.value[0], xc[kD], 1e-6 * std::max(1.0, std::abs(xc[kD])));
  // The learned signs follow the generating weights (w_true = 1.5, -2, 0.5, 0, 1).
  EXPECT_GT(xc[0], 0);
  EXPECT_LT(xc[1], 0);
}

// The outputs of an MLP on a fixed batch as Ceres residuals; each parameter is a block. Row r of
// the Jacobian is the gradient of output r, from one backward seeded with e_r.
class MLPResiduals : public ceres::CostFunction {
 public:
  MLPResiduals(MLP<double>& mlp, const Tensor<double>& x, int outputs)
      : mlp_(mlp), x_(x), params_(mlp.parameters()) {
    for (Param<double>* p : params_) mutable_parameter_block_sizes()->push_back(p->value.numel());
    set_num_residuals(outputs);
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    for (size_t k = 0; k < params_.size(); ++k)
      std::copy(parameters[k], parameters[k] + params_[k]->value.numel(), params_[k]->value.data());
    tape_.clear();
    Var<double> y = mlp_.forward(tape_.input(x_));
    const int m = num_residuals();
    std::copy(y.value(), y.value() + m, residuals);
    if (!jacobians) return true;
    std::vector<double> seed(m, 0.0);
    for (int r = 0; r < m; ++r) {
      for (Param<double>* p : params_) p->zero_grad();
      seed.assign(m, 0.0);
      seed[r] = 1.0;
      tape_.backward(y, seed.data());
      for (size_t k = 0; k < params_.size(); ++k) {
        if (!jacobians[k]) continue;
        const int64_t n = params_[k]->value.numel();
        for (int64_t j = 0; j < n; ++j) jacobians[k][r * n + j] = params_[k]->grad[j];
      }
    }
    return true;
  }

 private:
  MLP<double>& mlp_;
  const Tensor<double>& x_;
  ParamList<double> params_;
  mutable Tape<double> tape_;
};

TEST(CeresGradientChecker, MLPJacobianMatchesCeresNumericDiff) {
  Rng rng(5);
  MLP<double> mlp({3, 4, 2}, rng, {.act = ad::Act::kGELUErf});
  Tensor<double> x({3, 3});
  for (int64_t i = 0; i < x.numel(); ++i) x[i] = standard_normal(rng);
  MLPResiduals cost(mlp, x, 6);
  std::vector<const double*> blocks;
  std::vector<std::vector<double>> storage;
  for (Param<double>* p : mlp.parameters())
    storage.emplace_back(p->value.data(), p->value.data() + p->value.numel());
  for (auto& s : storage) blocks.push_back(s.data());
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(
      &cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), nd);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(blocks.data(), 1e-8, &results)) << results.error_log;
  EXPECT_LT(results.maximum_relative_error, 1e-8);
  // The Jacobian is not trivially zero.
  double jmax = 0;
  for (const auto& j : results.jacobians) jmax = std::max(jmax, j.cwiseAbs().maxCoeff());
  EXPECT_GT(jmax, 0.1);
}

}  // namespace
}  // namespace symflow::nn
