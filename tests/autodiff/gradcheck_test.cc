// Finite-difference gradient checks of every op, in double, on random inputs away from kinks.
// Each check asserts the error is within tolerance AND that every checked tensor received a
// non-zero gradient.
#include "autodiff/gradcheck.h"

#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "autodiff/ops.h"

namespace symflow::ad {
namespace {

using P = Param<double>;

// A loss that is sensitive to every output entry: sum(y * c) with fixed random weights c.
Var<double> weighted_sum(Var<double> y, uint64_t seed = 99) {
  Tensor<double> c(y.shape());
  randomize(c, seed, 0.5, 1.5);
  return sum(mul(y, y.tape->constant(c)));
}

P make(const char* name, Shape s, uint64_t seed, double lo = -1, double hi = 1) {
  P p(name, s);
  randomize(p, seed, lo, hi);
  return p;
}

void expect_pass(const GradCheckResult& r) { EXPECT_TRUE(r.passed()) << r.summary(); }

TEST(GradCheck, MatMulAllTransposeFlags) {
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb) {
      P a = make("a", ta ? Shape{4, 3} : Shape{3, 4}, 1);
      P b = make("b", tb ? Shape{5, 4} : Shape{4, 5}, 2);
      expect_pass(gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(matmul(t.param(a), t.param(b), ta != 0, tb != 0));
          },
          {&a, &b}));
    }
}

TEST(GradCheck, BatchedMatMul) {
  for (int ta = 0; ta < 2; ++ta)
    for (int tb = 0; tb < 2; ++tb) {
      P a = make("a", ta ? Shape{2, 4, 3} : Shape{2, 3, 4}, 3);
      P b = make("b", tb ? Shape{2, 5, 4} : Shape{2, 4, 5}, 4);
      expect_pass(gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(bmm(t.param(a), t.param(b), ta != 0, tb != 0));
          },
          {&a, &b}));
    }
}

TEST(GradCheck, LinearEveryActivation2DAnd3D) {
  for (Act act : {Act::kNone, Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh,
                  Act::kSigmoid, Act::kMish}) {
    for (int rank = 2; rank <= 3; ++rank) {
      P x = make("x", rank == 2 ? Shape{5, 4} : Shape{2, 3, 4}, 5);
      P W = make("W", {6, 4}, 6);
      P b = make("b", {6}, 7);
      GradCheckResult r = gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(linear(t.param(x), t.param(W), t.param(b), act));
          },
          {&x, &W, &b});
      EXPECT_TRUE(r.passed()) << act_name(act) << " rank " << rank << ": " << r.summary();
    }
  }
  // No bias.
  P x = make("x", {3, 4}, 8), W = make("W", {2, 4}, 9);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(linear(t.param(x), t.param(W), Var<double>{}, Act::kGELU));
      },
      {&x, &W}));
}

TEST(GradCheck, C2LinearEveryActivationAndItsValue) {
  // x has n0 = 3 invariant and n1 = 4 sign columns; the output is regular^6 in Fourier
  // coordinates (6 invariant, 6 sign) for the activations.
  for (Act act : {Act::kNone, Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh,
                  Act::kSigmoid, Act::kMish}) {
    for (int rank = 2; rank <= 3; ++rank) {
      P x = make("x", rank == 2 ? Shape{5, 7} : Shape{2, 3, 7}, 60);
      P W0 = make("W0", {6, 3}, 61), W1 = make("W1", {6, 4}, 62), b = make("b", {6}, 63);
      GradCheckResult r = gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(c2_linear(t.param(x), t.param(W0), t.param(W1), t.param(b), act));
          },
          {&x, &W0, &W1, &b});
      EXPECT_TRUE(r.passed()) << act_name(act) << " rank " << rank << ": " << r.summary();
      // The value: the two linears, then the activation through the regular basis by hand.
      Tape<double> t;
      Var<double> xv = t.input(x.value);
      Var<double> x2 = reshape(xv, Shape{x.value.numel() / 7, 7});
      Var<double> z0 = linear(slice(x2, 1, 0, 3), t.param(W0), t.param(b));
      Var<double> z1 = linear(slice(x2, 1, 3, 4), t.param(W1), Var<double>{});
      Var<double> want = concat({z0, z1}, 1);
      if (act != Act::kNone) {
        const double h = std::sqrt(0.5);
        Var<double> pu = activation(scale(add(z0, z1), h), act);
        Var<double> pw = activation(scale(sub(z0, z1), h), act);
        want = concat({scale(add(pu, pw), h), scale(sub(pu, pw), h)}, 1);
      }
      Var<double> got = c2_linear(xv, t.param(W0), t.param(W1), t.param(b), act);
      ASSERT_EQ(got.shape().numel(), want.shape().numel());
      EXPECT_EQ(got.shape()[got.shape().rank - 1], 12);
      for (int64_t e = 0; e < want.shape().numel(); ++e)
        EXPECT_NEAR(got.value()[e], want.value()[e], 1e-12) << act_name(act) << " entry " << e;
    }
  }
  // No activation: the blocks may differ in size; with and without bias.
  P x = make("x", {4, 5}, 64), W0 = make("W0", {2, 1}, 65), W1 = make("W1", {3, 4}, 66),
    b = make("b", {2}, 67);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(c2_linear(t.param(x), t.param(W0), t.param(W1), t.param(b)));
      },
      {&x, &W0, &W1, &b}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(c2_linear(t.param(x), t.param(W0), t.param(W1), Var<double>{}));
      },
      {&x, &W0, &W1}));
}

TEST(GradCheck, C2LinearRejectsMismatchedShapes) {
  Tape<double> t;
  P W0 = make("W0", {2, 3}, 70), W1 = make("W1", {3, 4}, 71), b = make("b", {2}, 72);
  Tensor<double> x({4, 6});  // 3 + 4 = 7 columns needed
  auto message = [&](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { c2_linear(t.input(x), t.param(W0), t.param(W1), t.param(b)); })
                .find("c2_linear: x (4, 6) must have W0's + W1's in features = 3 + 4"),
            std::string::npos);
  Tensor<double> x7({4, 7});
  // An activation needs two blocks of the same width (regular^m).
  EXPECT_NE(message([&] {
              c2_linear(t.input(x7), t.param(W0), t.param(W1), t.param(b), Act::kSiLU);
            }).find("same out features"),
            std::string::npos);
  P b3 = make("b3", {3}, 73);
  EXPECT_NE(message([&] { c2_linear(t.input(x7), t.param(W0), t.param(W1), t.param(b3)); })
                .find("bias must be (2)"),
            std::string::npos);
}

TEST(GradCheck, AddSubMulDiv) {
  P a = make("a", {3, 4}, 10), b = make("b", {3, 4}, 11, 0.5, 2.0);
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(add(t.param(a), t.param(b))); },
                        {&a, &b}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(sub(t.param(a), t.param(b))); },
                        {&a, &b}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(mul(t.param(a), t.param(b))); },
                        {&a, &b}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(div(t.param(a), t.param(b))); },
                        {&a, &b}));
}

TEST(GradCheck, RowAndColumnBroadcasts) {
  P a = make("a", {2, 3, 4}, 12), r = make("r", {4}, 13), c = make("c", {2, 3}, 14);
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(add_row(t.param(a), t.param(r))); }, {&a, &r}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(mul_row(t.param(a), t.param(r))); }, {&a, &r}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(add_col(t.param(a), t.param(c))); }, {&a, &c}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(mul_col(t.param(a), t.param(c))); }, {&a, &c}));
  P x = make("x", {2, 4}, 15);
  for (int axis = 0; axis <= 2; ++axis)
    expect_pass(gradcheck(
        [&](Tape<double>& t) { return weighted_sum(repeat(t.param(x), axis, 3)); }, {&x}));
}

TEST(GradCheck, ScalarAndUnaryOps) {
  P x = make("x", {3, 5}, 16);
  P pos = make("pos", {3, 5}, 17, 0.5, 2.0);
  expect_pass(
      gradcheck([&](Tape<double>& t) { return weighted_sum(scale(t.param(x), -1.7)); }, {&x}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(square(add_scalar(t.param(x), 0.3))); }, {&x}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(exp(t.param(x))); }, {&x}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(log(t.param(pos))); }, {&pos}));
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(sqrt(t.param(pos))); }, {&pos}));
  // Activations; relu away from its kink (|x| >= 0.05 is ensured by shifting small entries).
  P xr = make("xr", {3, 5}, 18);
  for (int64_t e = 0; e < xr.value.numel(); ++e)
    if (std::abs(xr.value[e]) < 0.05) xr.value[e] += 0.1;
  for (Act act :
       {Act::kReLU, Act::kSiLU, Act::kGELU, Act::kGELUErf, Act::kTanh, Act::kSigmoid, Act::kMish}) {
    GradCheckResult r = gradcheck(
        [&](Tape<double>& t) { return weighted_sum(activation(t.param(xr), act)); }, {&xr});
    EXPECT_TRUE(r.passed()) << act_name(act) << ": " << r.summary();
  }
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        Var<double> v = t.param(x);
        return weighted_sum(add(add(tanh(v), sigmoid(v)), add(silu(v), add(gelu(v), mish(v)))));
      },
      {&x}));
}

TEST(GradCheck, Reductions) {
  P x = make("x", {2, 3, 4}, 19);
  expect_pass(gradcheck([&](Tape<double>& t) { return sum(square(t.param(x))); }, {&x}));
  expect_pass(gradcheck([&](Tape<double>& t) { return mean(exp(t.param(x))); }, {&x}));
  for (int axis = 0; axis < 3; ++axis) {
    expect_pass(
        gradcheck([&](Tape<double>& t) { return weighted_sum(sum(t.param(x), axis)); }, {&x}));
    expect_pass(
        gradcheck([&](Tape<double>& t) { return weighted_sum(mean(t.param(x), axis)); }, {&x}));
  }
}

TEST(GradCheck, MseAndWeightedMse) {
  P a = make("a", {4, 3}, 20), b = make("b", {4, 3}, 21), w = make("w", {4, 3}, 22, 0.1, 1.0);
  expect_pass(gradcheck([&](Tape<double>& t) { return mse(t.param(a), t.param(b)); }, {&a, &b}));
  expect_pass(
      gradcheck([&](Tape<double>& t) { return weighted_mse(t.param(a), t.param(b), t.param(w)); },
                {&a, &b, &w}));
}

TEST(GradCheck, ReshapeAndTranspose) {
  P x = make("x", {3, 4}, 23);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        // reshape aliases the gradient buffer; mix it with a direct use of x.
        Var<double> v = t.param(x);
        return weighted_sum(add(reshape(square(reshape(v, {2, 6})), {3, 4}), v));
      },
      {&x}));
  expect_pass(
      gradcheck([&](Tape<double>& t) { return weighted_sum(transpose(t.param(x))); }, {&x}));
  P x3 = make("x3", {2, 3, 4}, 24);
  P x4 = make("x4", {2, 3, 2, 3}, 25);
  // Axis pairs as std::pair, not structured bindings: Clang 14 (the sanitizer builds) cannot
  // capture a structured binding in a lambda.
  for (std::pair<int, int> a : {std::pair{0, 1}, std::pair{1, 2}, std::pair{0, 2}}) {
    expect_pass(gradcheck(
        [&](Tape<double>& t) { return weighted_sum(transpose(t.param(x3), a.first, a.second)); },
        {&x3}));
  }
  for (std::pair<int, int> a : {std::pair{1, 2}, std::pair{0, 3}, std::pair{2, 3}}) {
    expect_pass(gradcheck(
        [&](Tape<double>& t) { return weighted_sum(transpose(t.param(x4), a.first, a.second)); },
        {&x4}));
  }
}

TEST(GradCheck, TransposeMovesEntries) {
  Tape<double> t;
  Tensor<double> x({2, 3, 4});
  for (int64_t e = 0; e < x.numel(); ++e) x[e] = static_cast<double>(e);
  Var<double> y = transpose(t.input(x), 0, 2);  // (4, 3, 2)
  ASSERT_EQ(y.shape(), (Shape{4, 3, 2}));
  // y[k, j, i] = x[i, j, k]
  EXPECT_EQ(y.value()[(3 * 3 + 1) * 2 + 1], x[(1 * 3 + 1) * 4 + 3]);
}

TEST(GradCheck, ConcatAndSlice) {
  P a = make("a", {2, 3, 2}, 26), b = make("b", {2, 1, 2}, 27), c = make("c", {2, 2, 2}, 28);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(concat({t.param(a), t.param(b), t.param(c)}, 1));
      },
      {&a, &b, &c}));
  P d = make("d", {1, 3, 2}, 29);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(concat({t.param(a), t.param(d)}, 0));
      },
      {&a, &d}));
  for (int axis = 0; axis < 3; ++axis)
    expect_pass(gradcheck(
        [&](Tape<double>& t) { return weighted_sum(slice(t.param(a), axis, 1, 1)); }, {&a}));
  // Concat of an input that needs no gradient with one that does.
  Tensor<double> k({2, 3, 2});
  randomize(k, 30);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(concat({t.input(k), t.param(a)}, 2));
      },
      {&a}));
}

TEST(GradCheck, IndexSelectScatterAddsRepeatedRows) {
  P x = make("x", {4, 3}, 31);
  const std::vector<int32_t> idx = {2, 0, 2, 3, 2};
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(index_select(t.param(x), idx)); }, {&x}));
  x.zero_grad();
  Tape<double> t;
  t.backward(sum(index_select(t.param(x), idx)));
  EXPECT_DOUBLE_EQ(x.grad[2 * 3], 3.0);  // row 2 selected three times
  EXPECT_DOUBLE_EQ(x.grad[1 * 3], 0.0);  // row 1 never selected
}

TEST(GradCheck, GatherColsWithSigns) {
  P x = make("x", {3, 5}, 32);
  const std::vector<int32_t> perm = {4, 3, 2, 1, 0, 2};
  const std::vector<int8_t> sign = {1, -1, 1, -1, 1, -1};
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(gather_cols(t.param(x), perm, sign)); }, {&x}));
  Tape<double> t;
  Var<double> y = gather_cols(t.input(x.value), perm, sign);
  EXPECT_DOUBLE_EQ(y.value()[1], -x.value[3]);
  EXPECT_DOUBLE_EQ(y.value()[6 + 5], -x.value[5 + 2]);
}

TEST(GradCheck, SoftmaxAndLogSoftmax) {
  P x = make("x", {2, 3, 5}, 33, -2, 2);
  expect_pass(gradcheck([&](Tape<double>& t) { return weighted_sum(softmax(t.param(x))); }, {&x}));
  expect_pass(
      gradcheck([&](Tape<double>& t) { return weighted_sum(log_softmax(t.param(x))); }, {&x}));
}

TEST(GradCheck, RmsNormAndLayerNorm) {
  P x = make("x", {2, 3, 6}, 34, -2, 2), g = make("g", {6}, 35, 0.5, 1.5), b = make("b", {6}, 36);
  expect_pass(gradcheck(
      [&](Tape<double>& t) { return weighted_sum(rms_norm(t.param(x), t.param(g), 1e-5)); },
      {&x, &g}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(layer_norm(t.param(x), t.param(g), t.param(b), 1e-5));
      },
      {&x, &g, &b}));
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(layer_norm(t.param(x), t.param(g), Var<double>{}, 1e-5));
      },
      {&x, &g}));
}

TEST(GradCheck, AttentionPlainMaskedAndCross) {
  const int H = 2;
  P q = make("q", {2, 3, 8}, 37), k = make("k", {2, 4, 8}, 38), v = make("v", {2, 4, 6}, 39);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(attention(t.param(q), t.param(k), t.param(v), H));
      },
      {&q, &k, &v}));
  Tensor<double> m({2, 3, 4});
  randomize(m, 40, -1, 1);
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        return weighted_sum(attention(t.param(q), t.param(k), t.param(v), H, t.constant(m)));
      },
      {&q, &k, &v}));
  // Causal boolean mask on self-attention; the last query row attends to nothing.
  P s = make("s", {2, 3, 8}, 41);
  std::vector<uint8_t> keep = {1, 0, 0, 1, 1, 0, 0, 0, 0};
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        Var<double> x = t.param(s);
        return weighted_sum(attention(x, x, x, H, keep, Shape{3, 3}));
      },
      {&s}));
  Tape<double> t;
  Var<double> x = t.input(s.value);
  Var<double> o = attention(x, x, x, H, keep, Shape{3, 3});
  for (int e = 0; e < 8; ++e) EXPECT_EQ(o.value()[2 * 8 + e], 0.0);  // row 2 fully masked
  // Row 0 attends only to key 0: its output is v_0.
  for (int e = 0; e < 8; ++e) EXPECT_NEAR(o.value()[e], s.value[e], 1e-12);
}

TEST(GradCheck, AttentionCompileTimeHeadSizes) {
  // Head sizes 16, 32 and 64 take specialised kernels.
  for (int64_t dh : {16, 32, 64}) {
    P q = make("q", {1, 3, 2 * dh}, 42), k = make("k", {1, 4, 2 * dh}, 43),
      v = make("v", {1, 4, 2 * dh}, 44);
    GradCheckOptions o;
    o.max_entries_per_param = 24;
    GradCheckResult r = gradcheck(
        [&](Tape<double>& t) {
          return weighted_sum(attention(t.param(q), t.param(k), t.param(v), 2));
        },
        {&q, &k, &v}, o);
    EXPECT_TRUE(r.passed()) << "head size " << dh << ": " << r.summary();
  }
}

TEST(GradCheck, AttentionTransposedKeyKernelsWithMasks) {
  // Fixed head sizes with Tk <= 64 keys take the kernels that hold K (and V) transposed; 19 keys
  // is the flow-matching transformer's sequence, 70 takes the row-by-row kernels again. Both with
  // an additive batched mask and with a boolean mask whose last query row attends to nothing.
  for (int64_t dh : {16, 32}) {
    for (int64_t Tk : {19, 70}) {
      const int64_t Tq = 3;
      P q = make("q", {2, Tq, 2 * dh}, 45), k = make("k", {2, Tk, 2 * dh}, 46),
        v = make("v", {2, Tk, 2 * dh}, 47);
      Tensor<double> m({2, Tq, Tk});
      randomize(m, 48, -2, 2);
      std::vector<uint8_t> keep(size_t(Tq * Tk), 1);
      for (int64_t j = 0; j < Tk; ++j) keep[size_t((Tq - 1) * Tk + j)] = 0;
      keep[1] = 0;
      GradCheckOptions o;
      o.max_entries_per_param = 16;
      const std::string what = "head size " + std::to_string(dh) + ", " + std::to_string(Tk) +
                               " keys";
      GradCheckResult r = gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(
                attention(t.param(q), t.param(k), t.param(v), 2, t.constant(m)));
          },
          {&q, &k, &v}, o);
      EXPECT_TRUE(r.passed()) << what << ", additive mask: " << r.summary();
      r = gradcheck(
          [&](Tape<double>& t) {
            return weighted_sum(
                attention(t.param(q), t.param(k), t.param(v), 2, keep, Shape{Tq, Tk}));
          },
          {&q, &k, &v}, o);
      EXPECT_TRUE(r.passed()) << what << ", boolean mask: " << r.summary();
      Tape<double> t;
      Var<double> out = attention(t.input(q.value), t.input(k.value), t.input(v.value), 2, keep,
                                  Shape{Tq, Tk});
      for (int64_t b = 0; b < 2; ++b)
        for (int64_t e = 0; e < 2 * dh; ++e)
          EXPECT_EQ(out.value()[(b * Tq + Tq - 1) * 2 * dh + e], 0.0) << what;
    }
  }
}

// c2_attention's reference: every head's columns gathered out of the blocks of qkv, attention,
// and the output scattered back into the two blocks [o0 | o1].
Var<double> c2_attention_by_gathers(Var<double> qkv, int H) {
  const int64_t m = qkv.shape()[2] / 6, p = m / H;
  std::vector<int32_t> cols[3], back(size_t(2 * m));
  for (int x = 0; x < 3; ++x)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t blk = 0; blk < 2; ++blk)
        for (int64_t i = 0; i < p; ++i) {
          if (x == 0) back[size_t(blk * m + h * p + i)] = int32_t(cols[0].size());
          cols[x].push_back(int32_t(blk * 3 * m + x * m + h * p + i));
        }
  std::vector<int8_t> ones(cols[0].size(), 1);
  Var<double> q = gather_cols(qkv, std::span<const int32_t>(cols[0]), ones);
  Var<double> k = gather_cols(qkv, std::span<const int32_t>(cols[1]), ones);
  Var<double> v = gather_cols(qkv, std::span<const int32_t>(cols[2]), ones);
  return gather_cols(attention(q, k, v, H), std::span<const int32_t>(back), ones);
}

TEST(GradCheck, C2AttentionEveryKernelAndItsValue) {
  // Head size 2p = 16 and 32 with 5 tokens take the kernels that read the blocks in place
  // (transposed keys); 16 with 70 tokens and 2p = 6 take the row-by-row kernels on copied heads.
  struct Case {
    int64_t p, H, B, T;
  };
  for (const Case& c : {Case{8, 2, 2, 5}, Case{16, 2, 1, 4}, Case{8, 2, 1, 70}, Case{3, 3, 2, 4}}) {
    const int64_t m = c.p * c.H;
    P x = make("qkv", {c.B, c.T, 6 * m}, 70);
    const std::string what = "p " + std::to_string(c.p) + ", " + std::to_string(c.H) +
                             " heads, " + std::to_string(c.T) + " tokens";
    GradCheckOptions o;
    o.max_entries_per_param = 48;
    GradCheckResult r = gradcheck(
        [&](Tape<double>& t) { return weighted_sum(c2_attention(t.param(x), int(c.H))); }, {&x},
        o);
    EXPECT_TRUE(r.passed()) << what << ": " << r.summary();
    // Value and gradient against the gathers.
    Tape<double> t;
    Var<double> a = t.input(x.value, true), b = t.input(x.value, true);
    Var<double> got = c2_attention(a, int(c.H)), want = c2_attention_by_gathers(b, int(c.H));
    ASSERT_EQ(got.shape().str(), want.shape().str()) << what;
    ASSERT_EQ(got.shape()[2], 2 * m) << what;
    for (int64_t e = 0; e < got.numel(); ++e)
      ASSERT_NEAR(got.value()[e], want.value()[e], 1e-12) << what << " entry " << e;
    t.backward(add(weighted_sum(got), weighted_sum(want)));
    for (int64_t e = 0; e < x.value.numel(); ++e)
      ASSERT_NEAR(a.grad()[e], b.grad()[e], 1e-12) << what << " gradient entry " << e;
  }
}

TEST(GradCheck, C2AttentionRejectsBadShapes) {
  Tape<double> t;
  Tensor<double> x({2, 3, 12}), y({2, 3, 10});
  auto message = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message([&] { c2_attention(t.input(x), 3); }).find("must divide the block width"),
            std::string::npos);
  EXPECT_NE(message([&] { c2_attention(t.input(y), 1); }).find("must be (B, T, 6 m)"),
            std::string::npos);
}

TEST(GradCheck, CompositionTransformerBlock) {
  // x -> rms_norm -> q,k,v linears -> attention -> residual -> mlp -> residual, a (2, 4, 8) input.
  P x = make("x", {2, 4, 8}, 50), g = make("g", {8}, 51, 0.5, 1.5);
  P wq = make("wq", {8, 8}, 52), wk = make("wk", {8, 8}, 53), wv = make("wv", {8, 8}, 54);
  P w1 = make("w1", {16, 8}, 55), b1 = make("b1", {16}, 56), w2 = make("w2", {8, 16}, 57);
  GradCheckOptions o;
  o.max_entries_per_param = 12;
  expect_pass(gradcheck(
      [&](Tape<double>& t) {
        Var<double> h = t.param(x);
        Var<double> n = rms_norm(h, t.param(g));
        Var<double> a =
            attention(linear(n, t.param(wq), Var<double>{}), linear(n, t.param(wk), Var<double>{}),
                      linear(n, t.param(wv), Var<double>{}), 2);
        h = add(h, a);
        h = add(
            h, linear(linear(h, t.param(w1), t.param(b1), Act::kGELU), t.param(w2), Var<double>{}));
        return weighted_sum(h);
      },
      {&x, &g, &wq, &wk, &wv, &w1, &b1, &w2}, o));
}

TEST(GradCheck, DetectsAWrongGradient) {
  // Sanity of the checker itself: a loss whose recorded graph disagrees with its value.
  P x = make("x", {3}, 60);
  GradCheckResult r = gradcheck(
      [&](Tape<double>& t) {
        // The value uses x^3 (via the constant factor x^2), the graph only sees a scaled x.
        Tensor<double> x2({3});
        for (int e = 0; e < 3; ++e) x2[e] = x.value[e] * x.value[e];
        return sum(mul(t.param(x), t.constant(x2)));
      },
      {&x});
  EXPECT_FALSE(r.within_tolerance) << r.summary();
  EXPECT_TRUE(r.any_nonzero);
}

}  // namespace
}  // namespace symflow::ad
