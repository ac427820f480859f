// Jacobians of ops and compositions probed with ceres::GradientChecker.
//
// Each op is wrapped as a ceres::DynamicCostFunction: the parameter blocks are the op's inputs,
// the residuals are its outputs, and Jacobian row r is the backward pass seeded with the one-hot
// vector e_r. The checker compares every entry with Ceres' own finite differences.
#include <ceres/dynamic_cost_function.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <vector>

#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace symflow::ad {
namespace {

using BuildFn = std::function<Var<double>(Tape<double>&, const std::vector<Var<double>>&)>;

class TapeCost : public ceres::DynamicCostFunction {
 public:
  TapeCost(std::vector<Shape> inputs, BuildFn build) : shapes_(std::move(inputs)), build_(build) {
    for (const Shape& s : shapes_) AddParameterBlock(static_cast<int>(s.numel()));
    Tape<double> t;
    std::vector<Var<double>> in;
    std::vector<double> zeros;
    for (const Shape& s : shapes_) {
      zeros.assign(s.numel(), 0.5);
      in.push_back(t.input(zeros.data(), s));
    }
    SetNumResiduals(static_cast<int>(build_(t, in).numel()));
  }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    tape_.clear();
    std::vector<Var<double>> in;
    for (std::size_t k = 0; k < shapes_.size(); ++k)
      in.push_back(tape_.input(parameters[k], shapes_[k], /*requires_grad=*/jacobians != nullptr));
    Var<double> out = build_(tape_, in);
    const int64_t m = out.numel();
    for (int64_t r = 0; r < m; ++r) residuals[r] = out.value()[r];
    if (!jacobians) return true;
    std::vector<double> seed(m, 0.0);
    for (int64_t r = 0; r < m; ++r) {
      seed[r] = 1.0;
      tape_.backward(out, seed.data());  // zeroes the input gradients first
      seed[r] = 0.0;
      for (std::size_t k = 0; k < shapes_.size(); ++k) {
        if (!jacobians[k]) continue;
        const int64_t n = shapes_[k].numel();
        for (int64_t c = 0; c < n; ++c) jacobians[k][r * n + c] = in[k].grad()[c];
      }
    }
    return true;
  }

 private:
  std::vector<Shape> shapes_;
  BuildFn build_;
  mutable Tape<double> tape_;
};

// Probes the op at random inputs in [lo, hi); returns whether Ceres accepted every entry.
bool probe(std::vector<Shape> shapes, BuildFn build, std::string* log, double lo = -1,
           double hi = 1, uint64_t seed = 1) {
  TapeCost cost(shapes, build);
  std::vector<std::vector<double>> values;
  std::vector<const double*> ptrs;
  for (std::size_t k = 0; k < shapes.size(); ++k) {
    Tensor<double> t(shapes[k]);
    randomize(t, seed + k, lo, hi);
    values.emplace_back(t.data(), t.data() + t.numel());
  }
  for (auto& v : values) ptrs.push_back(v.data());
  ceres::NumericDiffOptions nd;
  ceres::GradientChecker checker(
      &cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), nd);
  ceres::GradientChecker::ProbeResults results;
  const bool ok = checker.Probe(ptrs.data(), 1e-6, &results);
  if (log) *log = results.error_log;
  // The checker must have compared real numbers: some Jacobian entry is non-zero.
  double maxabs = 0;
  for (const auto& J : results.jacobians) maxabs = std::max(maxabs, J.cwiseAbs().maxCoeff());
  EXPECT_GT(maxabs, 1e-8) << "all-zero Jacobian";
  return ok && results.return_value;
}

void expect_probe(std::vector<Shape> shapes, BuildFn fn) {
  std::string log;
  EXPECT_TRUE(probe(shapes, fn, &log)) << log;
}

using Vs = const std::vector<Var<double>>&;

TEST(CeresGradientChecker, MatrixProducts) {
  expect_probe((std::vector<Shape>{{3, 4}, {4, 2}}),
               [](Tape<double>&, Vs v) { return matmul(v[0], v[1]); });
  expect_probe((std::vector<Shape>{{4, 3}, {2, 4}}),
               [](Tape<double>&, Vs v) { return matmul(v[0], v[1], true, true); });
  expect_probe((std::vector<Shape>{{2, 3, 4}, {2, 4, 2}}),
               [](Tape<double>&, Vs v) { return bmm(v[0], v[1]); });
  for (Act act : {Act::kNone, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh, Act::kMish}) {
    expect_probe((std::vector<Shape>{{3, 4}, {5, 4}, {5}}),
                 [act](Tape<double>&, Vs v) { return linear(v[0], v[1], v[2], act); });
  }
}

TEST(CeresGradientChecker, ElementwiseAndBroadcasts) {
  expect_probe((std::vector<Shape>{{3, 4}, {3, 4}}), [](Tape<double>&, Vs v) {
    return div(mul(v[0], v[1]), add_scalar(exp(v[1]), 1.0));
  });
  expect_probe((std::vector<Shape>{{3, 4}, {4}, {3}}),
               [](Tape<double>&, Vs v) { return mul_col(add_row(v[0], v[1]), v[2]); });
  expect_probe((std::vector<Shape>{{2, 5}}), [](Tape<double>&, Vs v) {
    return add(sigmoid(v[0]), sqrt(add_scalar(square(v[0]), 1.0)));
  });
}

TEST(CeresGradientChecker, NormsSoftmaxAttention) {
  expect_probe((std::vector<Shape>{{2, 5}}), [](Tape<double>&, Vs v) { return softmax(v[0]); });
  expect_probe((std::vector<Shape>{{2, 5}}), [](Tape<double>&, Vs v) { return log_softmax(v[0]); });
  expect_probe((std::vector<Shape>{{3, 4}, {4}}),
               [](Tape<double>&, Vs v) { return rms_norm(v[0], v[1], 1e-5); });
  expect_probe((std::vector<Shape>{{3, 4}, {4}, {4}}),
               [](Tape<double>&, Vs v) { return layer_norm(v[0], v[1], v[2], 1e-5); });
  expect_probe((std::vector<Shape>{{1, 3, 4}, {1, 2, 4}, {1, 2, 4}}),
               [](Tape<double>&, Vs v) { return attention(v[0], v[1], v[2], 2); });
}

TEST(CeresGradientChecker, ShapeOpsAndSignedGather) {
  expect_probe((std::vector<Shape>{{2, 3}, {2, 2}}), [](Tape<double>&, Vs v) {
    return transpose(concat({v[0], v[1]}, 1));
  });
  expect_probe((std::vector<Shape>{{3, 4}}), [](Tape<double>&, Vs v) {
    static const std::vector<int32_t> perm = {1, 0, 3, 2};
    static const std::vector<int8_t> sign = {-1, 1, 1, -1};
    return gather_cols(slice(v[0], 0, 1, 2), perm, sign);
  });
  expect_probe((std::vector<Shape>{{3, 2}}), [](Tape<double>&, Vs v) {
    static const std::vector<int32_t> idx = {2, 2, 0};
    return square(index_select(v[0], idx));
  });
}

// A test-only op, y = sigmoid(x), whose backward is deliberately wrong (it uses y instead of
// y (1 - y)). The checker must reject it.
void wrong_sigmoid_backward(Tape<double>& t, int32_t id, const void*) {
  const Node<double>& n = t.node(id);
  Node<double>& x = t.node(n.in[0]);
  for (int64_t e = 0; e < n.shape.numel(); ++e) x.grad[e] += n.grad[e] * n.value[e];
}
void right_sigmoid_backward(Tape<double>& t, int32_t id, const void*) {
  const Node<double>& n = t.node(id);
  Node<double>& x = t.node(n.in[0]);
  for (int64_t e = 0; e < n.shape.numel(); ++e)
    x.grad[e] += n.grad[e] * n.value[e] * (1 - n.value[e]);
}
Var<double> custom_sigmoid(Var<double> x, CustomBackwardFn<double> bw) {
  Var<double> y = x.tape->custom({x}, x.shape(), bw, nullptr);
  for (int64_t e = 0; e < x.numel(); ++e)
    x.tape->mutable_value(y)[e] = 1 / (1 + std::exp(-x.value()[e]));
  return y;
}

TEST(CeresGradientChecker, CatchesADeliberatelyWrongBackward) {
  std::string log;
  EXPECT_TRUE(probe(
      {{2, 3}}, [](Tape<double>&, Vs v) { return custom_sigmoid(v[0], right_sigmoid_backward); },
      &log))
      << log;
  EXPECT_FALSE(probe(
      {{2, 3}}, [](Tape<double>&, Vs v) { return custom_sigmoid(v[0], wrong_sigmoid_backward); },
      &log));
  EXPECT_FALSE(log.empty());
  // The in-library finite-difference checker catches it too.
  Param<double> p("x", {2, 3});
  randomize(p, 3);
  GradCheckResult r = gradcheck(
      [&](Tape<double>& t) { return sum(custom_sigmoid(t.param(p), wrong_sigmoid_backward)); },
      {&p});
  EXPECT_FALSE(r.passed());
}

}  // namespace
}  // namespace symflow::ad
