// Optimisers, the cosine schedule, gradient clipping and EMA against hand-computed values.
#include "nn/optim.h"

#include <gtest/gtest.h>

#include <cmath>

namespace symflow::nn {
namespace {

using ad::Param;

Param<double> make_param(const std::string& name, std::vector<double> v) {
  Param<double> p(name, {static_cast<int64_t>(v.size())});
  for (size_t i = 0; i < v.size(); ++i) p.value[i] = v[i];
  return p;
}

TEST(SGD, PlainStepIsLrTimesGradient) {
  Param<double> p = make_param("w", {1.0, -2.0});
  p.grad[0] = 0.5;
  p.grad[1] = -1.0;
  SGD<double> opt({&p}, {.lr = 0.1});
  opt.step();
  EXPECT_DOUBLE_EQ(p.value[0], 1.0 - 0.05);
  EXPECT_DOUBLE_EQ(p.value[1], -2.0 + 0.1);
  EXPECT_EQ(opt.step_count(), 1);
  EXPECT_TRUE(opt.state().empty());
}

TEST(SGD, MomentumMatchesHandComputedTwoSteps) {
  Param<double> p = make_param("w", {1.0});
  SGD<double> opt({&p}, {.lr = 0.1, .momentum = 0.9, .weight_decay = 0.01});
  // step 1: g = 2 + 0.01*1 = 2.01; buf = 2.01; w = 1 - 0.201 = 0.799
  p.grad[0] = 2.0;
  opt.step();
  EXPECT_NEAR(p.value[0], 0.799, 1e-15);
  // step 2: g = 1 + 0.01*0.799 = 1.00799; buf = 0.9*2.01 + 1.00799 = 2.81699; w -= 0.281699
  p.grad[0] = 1.0;
  opt.step();
  EXPECT_NEAR(p.value[0], 0.799 - 0.281699, 1e-15);
  ASSERT_EQ(opt.state().size(), 1u);
  EXPECT_NEAR((*opt.state()[0].buffer)[0], 2.81699, 1e-15);
}

TEST(SGD, NesterovNeedsMomentum) {
  Param<double> p = make_param("w", {1.0});
  EXPECT_THROW(SGD<double>({&p}, {.nesterov = true}), std::invalid_argument);
}

// Reference Adam written from the paper's formulas (bias-corrected moments).
double adam_reference(double w, const std::vector<double>& grads, double lr, double b1, double b2,
                      double eps, double wd, bool decoupled) {
  double m = 0, v = 0;
  for (size_t t = 1; t <= grads.size(); ++t) {
    double g = grads[t - 1];
    if (decoupled)
      w -= lr * wd * w;
    else
      g += wd * w;
    m = b1 * m + (1 - b1) * g;
    v = b2 * v + (1 - b2) * g * g;
    const double mhat = m / (1 - std::pow(b1, t)), vhat = v / (1 - std::pow(b2, t));
    w -= lr * mhat / (std::sqrt(vhat) + eps);
  }
  return w;
}

TEST(Adam, MatchesReferenceOverSeveralSteps) {
  const std::vector<double> grads = {0.3, -1.2, 0.7, 2.0, -0.1};
  for (bool decoupled : {false, true}) {
    Param<double> p = make_param("w", {0.8});
    std::unique_ptr<Optimizer<double>> opt;
    if (decoupled)
      opt = std::make_unique<AdamW<double>>(ParamList<double>{&p},
                                            AdamWOptions{.lr = 0.01, .weight_decay = 0.1});
    else
      opt = std::make_unique<Adam<double>>(ParamList<double>{&p},
                                           AdamOptions{.lr = 0.01, .weight_decay = 0.1});
    for (double g : grads) {
      p.grad[0] = g;
      opt->step();
    }
    EXPECT_NEAR(p.value[0], adam_reference(0.8, grads, 0.01, 0.9, 0.999, 1e-8, 0.1, decoupled),
                1e-14)
        << opt->kind();
  }
}

TEST(AdamW, DecayIsDecoupledFromTheGradient) {
  // Zero gradient: AdamW only shrinks the weight by (1 - lr wd); Adam's L2 term instead becomes
  // a gradient whose normalised step is about lr.
  Param<double> a = make_param("w", {2.0}), b = make_param("w", {2.0});
  AdamW<double> adamw({&a}, {.lr = 0.1, .weight_decay = 0.5});
  Adam<double> adam({&b}, {.lr = 0.1, .weight_decay = 0.5});
  adamw.step();
  adam.step();
  EXPECT_DOUBLE_EQ(a.value[0], 2.0 * (1 - 0.05));
  EXPECT_NEAR(b.value[0], 2.0 - 0.1, 1e-7);
  EXPECT_STREQ(adamw.kind(), "adamw");
  EXPECT_STREQ(adam.kind(), "adam");
}

TEST(Adam, ConvergesOnAQuadratic) {
  Param<double> p = make_param("w", {5.0, -3.0});
  Adam<double> opt({&p}, {.lr = 0.05});
  for (int it = 0; it < 2000; ++it) {
    opt.zero_grad();
    p.grad[0] = 2 * (p.value[0] - 1.0);
    p.grad[1] = 2 * (p.value[1] + 2.0);
    opt.step();
  }
  EXPECT_NEAR(p.value[0], 1.0, 1e-3);
  EXPECT_NEAR(p.value[1], -2.0, 1e-3);
}

TEST(Optimizer, ZeroGradClearsEveryGradient) {
  Param<float> p("a", {3, 2}), q("b", {4});
  p.grad.fill(1.5f);
  q.grad.fill(-2.0f);
  AdamW<float> opt({&p, &q});
  opt.zero_grad();
  for (int i = 0; i < 6; ++i) EXPECT_EQ(p.grad[i], 0.0f);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(q.grad[i], 0.0f);
}

TEST(Optimizer, StateBuffersAreAllocatedOnce) {
  Param<float> p("a", {64, 64});
  AdamW<float> opt({&p});
  const float* m = opt.state()[0].buffer->data();
  const float* v = opt.state()[1].buffer->data();
  for (int i = 0; i < 5; ++i) {
    p.grad.fill(0.1f * i);
    opt.step();
  }
  EXPECT_EQ(opt.state()[0].buffer->data(), m);
  EXPECT_EQ(opt.state()[1].buffer->data(), v);
  EXPECT_EQ(opt.state()[0].slot, "exp_avg");
  EXPECT_EQ(opt.state()[1].slot, "exp_avg_sq");
}

TEST(Optimizer, RejectsGradientOfWrongShape) {
  Param<float> p("a", {3});
  p.grad.resize({4});
  EXPECT_THROW(AdamW<float>({&p}), std::invalid_argument);
}

TEST(CosineSchedule, WarmupThenCosineToFloor) {
  CosineSchedule s({.base_lr = 1e-3, .warmup_steps = 10, .total_steps = 110, .min_lr = 1e-5});
  EXPECT_DOUBLE_EQ(s.lr(0), 0.0);
  EXPECT_DOUBLE_EQ(s.lr(5), 0.5e-3);
  EXPECT_DOUBLE_EQ(s.lr(10), 1e-3);
  EXPECT_NEAR(s.lr(60), 0.5 * (1e-3 + 1e-5), 1e-15);
  EXPECT_NEAR(s.lr(110), 1e-5, 1e-15);
  EXPECT_NEAR(s.lr(500), 1e-5, 1e-15);
  EXPECT_GT(s.lr(30), s.lr(31));  // strictly decreasing after warm-up
  EXPECT_THROW(CosineSchedule({.warmup_steps = 10, .total_steps = 5}), std::invalid_argument);
}

TEST(ClipGradNorm, ScalesToMaxNormAndReturnsTheOldNorm) {
  Param<double> a = make_param("a", {0.0}), b = make_param("b", {0.0, 0.0});
  a.grad[0] = 3.0;
  b.grad[0] = 0.0;
  b.grad[1] = 4.0;
  EXPECT_DOUBLE_EQ(clip_grad_norm<double>({&a, &b}, 1.0), 5.0);
  EXPECT_NEAR(a.grad[0], 0.6, 1e-6);
  EXPECT_NEAR(b.grad[1], 0.8, 1e-6);
  EXPECT_NEAR(grad_norm<double>({&a, &b}), 1.0, 1e-6);
  // Below the bound nothing changes.
  EXPECT_NEAR(clip_grad_norm<double>({&a, &b}, 10.0), 1.0, 1e-6);
  EXPECT_NEAR(a.grad[0], 0.6, 1e-6);
}

TEST(ClipGradNorm, NormOfLongAndRaggedGradientsEqualsTheDirectSum) {
  // Lengths around the eight partial sums: 0 to 8 full groups plus every remainder.
  for (int n : {1, 7, 8, 9, 15, 16, 17, 1001}) {
    Param<float> a("a", {n}), b("b", {3});
    double want = 0;
    for (int i = 0; i < n; ++i) {
      a.grad[i] = float(std::sin(0.37 * i) * (1 + i % 5));
      want += double(a.grad[i]) * a.grad[i];
    }
    for (int i = 0; i < 3; ++i) {
      b.grad[i] = float(i + 1);
      want += double(b.grad[i]) * b.grad[i];
    }
    EXPECT_NEAR(grad_norm<float>({&a, &b}), std::sqrt(want), 1e-12 * std::sqrt(want)) << n;
  }
}

TEST(ClipGradNorm, NonFiniteGradientThrowsNamingTheParameter) {
  Param<double> a = make_param("layer.weight", {0.0, 0.0});
  a.grad[1] = std::nan("");
  try {
    clip_grad_norm<double>({&a}, 1.0);
    FAIL() << "expected a throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("layer.weight"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("element 1"), std::string::npos) << e.what();
  }
}

TEST(EMA, DecayFollowsDiffusionPolicyWarmup) {
  Param<double> p = make_param("w", {0.0});
  EMA<double> ema({&p}, {.power = 0.75, .max_decay = 0.999});
  // Updates 0 and 1 copy the weights (decay 0); then 1 - (1 + s)^-0.75 with s = updates - 1.
  EXPECT_EQ(ema.decay(), 0.0);
  p.value[0] = 1.0;
  ema.update();
  EXPECT_EQ(ema.state()[0].buffer->data()[0], 1.0);
  EXPECT_EQ(ema.decay(), 0.0);
  ema.update();
  const double d2 = 1 - std::pow(2.0, -0.75);
  EXPECT_DOUBLE_EQ(ema.decay(), d2);
  p.value[0] = 3.0;
  ema.update();
  EXPECT_DOUBLE_EQ((*ema.state()[0].buffer)[0], d2 * 1.0 + (1 - d2) * 3.0);
  ema.set_num_updates(10'000'000);
  EXPECT_DOUBLE_EQ(ema.decay(), 0.999);  // clamped
}

TEST(EMA, CopyToAndSwap) {
  Param<double> p = make_param("w", {1.0, 2.0});
  EMA<double> ema({&p});
  ema.update();  // ema = (1, 2)
  p.value[0] = 10.0;
  ema.swap_with_params();
  EXPECT_EQ(p.value[0], 1.0);
  ema.swap_with_params();
  EXPECT_EQ(p.value[0], 10.0);
  Param<double> q = make_param("w", {0.0, 0.0});
  ema.copy_to({&q});
  EXPECT_EQ(q.value[0], 1.0);
  EXPECT_EQ(q.value[1], 2.0);
  Param<double> wrong = make_param("w", {0.0});
  EXPECT_THROW(ema.copy_to({&wrong}), std::invalid_argument);
}

}  // namespace
}  // namespace symflow::nn
