// Tape mechanics: leaves, requires-grad propagation, param accumulation, seeds, allocation-free
// re-recording, errors.
#include "autodiff/tape.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"

namespace symflow::ad {
namespace {

TEST(Tape, LinearMseForwardMatchesHandComputation) {
  Tape<double> t;
  Param<double> W("W", {2, 3}), b("b", {2});
  for (int e = 0; e < 6; ++e) W.value[e] = 0.1 * (e + 1);
  b.value[0] = 0.5;
  b.value[1] = -0.5;
  const double x[3] = {1, 2, 3};
  const double target[2] = {0, 0};
  Var<double> y = linear(t.input(x, {1, 3}), t.param(W), t.param(b), Act::kNone);
  // y0 = .1+.4+.9+.5 = 1.9, y1 = .4+1+1.8-.5 = 2.7.
  EXPECT_NEAR(y.value()[0], 1.9, 1e-12);
  EXPECT_NEAR(y.value()[1], 2.7, 1e-12);
  Var<double> loss = mse(y, t.constant(target, {1, 2}));
  EXPECT_NEAR(t.item(loss), (1.9 * 1.9 + 2.7 * 2.7) / 2, 1e-12);
  t.backward(loss);
  // dL/dy = y; dW = y x^T, db = y.
  EXPECT_NEAR(b.grad[0], 1.9, 1e-12);
  EXPECT_NEAR(b.grad[1], 2.7, 1e-12);
  EXPECT_NEAR(W.grad[5], 2.7 * 3, 1e-12);
}

// ops.h's contract for softmax: a row of -inf has no softmax and gives NaN (whatever start the
// compiler's OpenMP max reduction takes); a row with one finite entry among -inf gives a one-hot
// row. Both widths: a row shorter and longer than a vector.
TEST(Tape, SoftmaxOfAnAllMinusInfinityRowIsNaN) {
  for (int D : {3, 37}) {
    SCOPED_TRACE(D);
    const float inf = std::numeric_limits<float>::infinity();
    std::vector<float> x(2 * size_t(D), -inf);
    x[size_t(D) + 1] = 0.5f;  // row 1: one finite entry
    Tape<float> t;
    Var<float> y = softmax(t.input(x.data(), {2, D}));
    for (int j = 0; j < D; ++j) {
      EXPECT_TRUE(std::isnan(y.value()[j])) << j;
      EXPECT_EQ(y.value()[D + j], j == 1 ? 1.0f : 0.0f) << j;
    }
  }
}

TEST(Tape, ParamGradientsAccumulateAcrossBackwardCalls) {
  Tape<double> t;
  Param<double> w("w", {3});
  randomize(w, 3);
  auto step = [&] {
    t.clear();
    t.backward(sum(square(t.param(w))));
  };
  step();
  std::vector<double> g1(w.grad.data(), w.grad.data() + 3);
  step();
  for (int e = 0; e < 3; ++e) {
    EXPECT_NEAR(g1[e], 2 * w.value[e], 1e-12);
    EXPECT_NEAR(w.grad[e], 2 * g1[e], 1e-12);
  }
}

TEST(Tape, InputsAndConstantsGetNoGradient) {
  Tape<float> t;
  Param<float> w("w", {4});
  const float x[4] = {1, 2, 3, 4};
  Var<float> vx = t.input(x, {4});
  Var<float> vc = t.constant(x, {4});
  Var<float> y = mul(add(vx, vc), t.param(w));
  EXPECT_FALSE(t.requires_grad(vx));
  EXPECT_FALSE(t.requires_grad(vc));
  EXPECT_TRUE(t.requires_grad(y));
  EXPECT_EQ(vx.grad(), nullptr);
  t.backward(sum(y));
  EXPECT_FLOAT_EQ(w.grad[2], 6.f);
}

// detach: the same values, and backward stops there; the graph under it keeps its own gradient.
TEST(Tape, DetachCopiesTheValueAndStopsTheGradient) {
  Tape<double> t;
  Param<double> w("w", {3});
  randomize(w, 7);
  Var<double> x = square(t.param(w));
  Var<double> d = detach(x);
  EXPECT_FALSE(t.requires_grad(d));
  EXPECT_NE(d.value(), x.value()) << "a copy, not an alias";
  for (int e = 0; e < 3; ++e) EXPECT_EQ(d.value()[e], x.value()[e]);
  // y = sum(x * detach(x)): dy/dw = 2 w * x (only the first factor), not 4 w * x.
  t.backward(sum(mul(x, d)));
  for (int e = 0; e < 3; ++e) EXPECT_NEAR(w.grad[e], 2 * w.value[e] * x.value()[e], 1e-12) << e;
}

TEST(Tape, ParamLeafPointsAtParamStorage) {
  Tape<float> t;
  Param<float> w("w", {2, 2});
  Var<float> v = t.param(w);
  EXPECT_EQ(v.value(), w.value.data());
  EXPECT_EQ(v.grad(), w.grad.data());
}

TEST(Tape, InputWithRequiresGradReceivesGradient) {
  Tape<double> t;
  const double x[3] = {1, -2, 3};
  Var<double> v = t.input(x, {3}, /*requires_grad=*/true);
  t.backward(sum(scale(v, 3.0)));
  for (int e = 0; e < 3; ++e) EXPECT_DOUBLE_EQ(v.grad()[e], 3.0);
}

TEST(Tape, SeededBackwardOfNonScalarOutput) {
  Tape<double> t;
  Param<double> a("a", {2, 2});
  randomize(a, 5);
  Var<double> y = scale(t.param(a), 2.0);
  const double seed[4] = {1, 0, 0, -1};
  t.backward(y, seed);
  EXPECT_DOUBLE_EQ(a.grad[0], 2.0);
  EXPECT_DOUBLE_EQ(a.grad[1], 0.0);
  EXPECT_DOUBLE_EQ(a.grad[3], -2.0);
  EXPECT_THROW(t.backward(y), std::invalid_argument);  // not scalar
}

TEST(Tape, GradModeOffRecordsNoGradients) {
  Tape<float> t;
  Param<float> w("w", {3});
  t.set_grad_enabled(false);
  Var<float> y = sum(t.param(w));
  EXPECT_FALSE(t.requires_grad(y));
  EXPECT_THROW(t.backward(y), std::invalid_argument);
}

TEST(Tape, ShapeErrorsNameOpAndShapes) {
  Tape<float> t;
  Tensor<float> a({2, 3}), b({3, 2});
  try {
    add(t.input(a), t.input(b));
    FAIL() << "expected a throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("add"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("(2, 3)"), std::string::npos);
  }
  EXPECT_THROW(matmul(t.input(a), t.input(a)), std::invalid_argument);
  Tape<float> other;
  EXPECT_THROW(add(t.input(a), other.input(a)), std::invalid_argument);
}

TEST(Tape, LazyGradientInitialisationEdgeCases) {
  // One input feeding two linears (first dX GEMM overwrites, the second accumulates), a matmul
  // of a tensor with itself, a reshape alias, and a branch that does not reach the loss.
  Param<double> W1("W1", {3, 4}), W2("W2", {2, 4});
  randomize(W1, 1);
  randomize(W2, 2);
  Tensor<double> xv({5, 4});
  randomize(xv, 3);
  Tape<double> t;
  Var<double> x = t.input(xv, /*requires_grad=*/true);
  Var<double> a = linear(x, t.param(W1), Var<double>{});
  Var<double> b = linear(x, t.param(W2), Var<double>{});
  Var<double> unused = scale(x, 5.0);  // requires grad, not on the path to the loss
  Var<double> loss = add(sum(a), sum(b));
  t.backward(loss);
  // d/dx of sum(x W1^T) + sum(x W2^T) = column sums of W1 and W2, same for every row.
  for (int64_t r = 0; r < 5; ++r)
    for (int64_t c = 0; c < 4; ++c) {
      double expect = 0;
      for (int64_t o = 0; o < 3; ++o) expect += W1.value[o * 4 + c];
      for (int64_t o = 0; o < 2; ++o) expect += W2.value[o * 4 + c];
      EXPECT_NEAR(x.grad()[r * 4 + c], expect, 1e-12);
    }
  for (int64_t e = 0; e < unused.numel(); ++e) EXPECT_EQ(unused.grad()[e], 0.0);
  // A second backward on the same tape recomputes (does not double) non-param gradients.
  const double g0 = x.grad()[0];
  t.backward(loss);
  EXPECT_DOUBLE_EQ(x.grad()[0], g0);

  Param<double> m("m", {3, 3});
  randomize(m, 4);
  {
    GradCheckResult r = gradcheck(
        [&](Tape<double>& tt) {
          Var<double> v = tt.param(m);
          Var<double> r2 = reshape(v, {9});
          return add(sum(matmul(v, v, false, true)), sum(square(r2)));
        },
        {&m});
    EXPECT_TRUE(r.passed()) << r.summary();
  }
}

// Records one training step of a small MLP; returns the loss.
float mlp_step(Tape<float>& t, Param<float>& W1, Param<float>& b1, Param<float>& W2,
               Param<float>& b2, const Tensor<float>& x, const Tensor<float>& y) {
  t.clear();
  Var<float> h = linear(t.input(x), t.param(W1), t.param(b1), Act::kSiLU);
  Var<float> o = linear(h, t.param(W2), t.param(b2), Act::kNone);
  Var<float> loss = mse(o, t.constant(y));
  t.backward(loss);
  return t.item(loss);
}

TEST(Tape, VarFromBeforeClearIsRefused) {
  Tape<float> tape;
  const float x[4] = {1, 2, 3, 4};
  Var<float> old = tape.input(x, {2, 2});
  Var<float> kept = scale(old, 2.0);
  EXPECT_FLOAT_EQ(kept.value()[3], 8.0f);
  tape.clear();
  // The same ids exist again after re-recording, so only the generation can tell them apart.
  Var<float> fresh = tape.input(x, {2, 2});
  Var<float> y = scale(fresh, 3.0);
  ASSERT_EQ(fresh.id, old.id);
  ASSERT_EQ(y.id, kept.id);
  for (Var<float> stale : {old, kept}) {
    try {
      (void)stale.value();
      FAIL() << "a Var from before clear() was read";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("before Tape::clear()"), std::string::npos) << e.what();
    }
    EXPECT_THROW(scale(stale, 1.0), std::invalid_argument);
    EXPECT_THROW(add(stale, fresh), std::invalid_argument);
    EXPECT_THROW((void)stale.shape(), std::invalid_argument);
  }
  EXPECT_FLOAT_EQ(y.value()[3], 12.0f);  // the current generation still works
}

TEST(Tape, DefaultVarIsRefusedBeforeAnyDereference) {
  Var<float> none;
  EXPECT_THROW((void)none.shape(), std::invalid_argument);
  EXPECT_THROW((void)none.value(), std::invalid_argument);
  EXPECT_THROW(scale(none, 2.0), std::invalid_argument);
  EXPECT_THROW(reshape(none, Shape{1}), std::invalid_argument);
  EXPECT_THROW(matmul(none, none), std::invalid_argument);
  EXPECT_THROW(sum(none), std::invalid_argument);
  EXPECT_THROW(softmax(none), std::invalid_argument);
  const Var<float> list[2] = {none, none};
  EXPECT_THROW(concat(std::span<const Var<float>>(list, 2), 0), std::invalid_argument);
}

TEST(Tape, ParamLeafIsReadOnlyAndGradModeOffLeavesTheParamUntouched) {
  Tape<float> tape;
  const Param<float> p("w", {3});  // const: a model shared by inference threads
  tape.set_grad_enabled(false);
  Var<float> w = tape.param(p);
  EXPECT_EQ(w.value(), p.value.data());
  EXPECT_THROW(tape.mutable_value(w), std::invalid_argument);
  const float* grad_before = p.grad.data();
  (void)scale(w, 2.0);
  EXPECT_EQ(p.grad.data(), grad_before);  // nothing reallocated or written
}

TEST(Tape, ReRecordingTheSameGraphAllocatesNothing) {
  Param<float> W1("W1", {64, 16}), b1("b1", {64}), W2("W2", {8, 64}), b2("b2", {8});
  for (Param<float>* p : {&W1, &b1, &W2, &b2}) randomize(p->value, 7, -0.3, 0.3);
  Tensor<float> x({32, 16}), y({32, 8});
  randomize(x, 1);
  randomize(y, 2);
  // A tiny first arena block forces growth (several blocks) on the first step.
  Tape<float> t(/*node_capacity=*/4, /*arena_elems=*/256);
  mlp_step(t, W1, b1, W2, b2, x, y);
  const TapeStats first = t.stats();
  EXPECT_GT(first.arena_allocations, 1);
  mlp_step(t, W1, b1, W2, b2, x, y);  // clear() merged the blocks into one
  const TapeStats second = t.stats();
  std::vector<const float*> ptrs;
  for (int step = 0; step < 3; ++step) {
    mlp_step(t, W1, b1, W2, b2, x, y);
    const TapeStats s = t.stats();
    EXPECT_EQ(s.arena_allocations, second.arena_allocations);
    EXPECT_EQ(s.arena_capacity, second.arena_capacity);
    EXPECT_EQ(s.node_capacity, second.node_capacity);
    EXPECT_EQ(s.list_capacity, second.list_capacity);
    EXPECT_EQ(s.heap_growths, second.heap_growths);
    EXPECT_EQ(s.arena_used, second.arena_used);
    // Every node's value lands at the same address as in the previous step.
    std::vector<const float*> now;
    for (int32_t id = 0; id < t.size(); ++id) now.push_back(t.node(id).value);
    if (step > 0) {
      EXPECT_EQ(now, ptrs);
    }
    ptrs = now;
  }
  EXPECT_EQ(second.arena_allocations, first.arena_allocations + 1);
}

}  // namespace
}  // namespace symflow::ad
