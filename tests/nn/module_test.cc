// Modules: naming, modes, forward values against hand-written references, and a gradient check in
// double of every module (parameters and input), each asserting non-zero gradients.
#include <gtest/gtest.h>

#include <cmath>

#include "autodiff/gradcheck.h"
#include "nn/init.h"
#include "nn/layers.h"
#include "nn/transformer.h"

namespace symflow::nn {
namespace {

using ad::Param;
using ad::Tape;
using ad::Tensor;
using ad::Var;

// loss = sum(y * R) with a fixed random R of y's shape, so every output entry matters with its
// own weight (a plain sum would hide errors that cancel).
Var<double> weighted_sum(Var<double> y, uint64_t seed) {
  Tensor<double> r(y.shape());
  ad::randomize(r, seed);
  return ad::sum(ad::mul(y, y.tape->constant(r)));
}

// Softmax is invariant to adding the same number to every score of a query row, and
// q.(k_j + b_k) = q.k_j + q.b_k adds just such a constant: the key bias provably gets a zero
// gradient. It is excluded from the non-zero requirement (and checked to be zero below).
bool is_key_bias(const std::string& name) {
  return name.size() >= 7 && name.compare(name.size() - 7, 7, "wk.bias") == 0;
}

// Runs gradcheck over all parameters of m (but key biases) plus the input x (held in a Param).
ad::GradCheckResult check_module(Module<double>& m, Param<double>& x,
                                 const std::function<Var<double>(Var<double>)>& fwd,
                                 ad::GradCheckOptions opt = {}) {
  ParamList<double> ps;
  for (Param<double>* p : m.parameters())
    if (!is_key_bias(p->name)) ps.push_back(p);
  ps.push_back(&x);
  return ad::gradcheck([&](Tape<double>& t) { return weighted_sum(fwd(t.param(x)), 77); }, ps, opt);
}

Param<double> random_input(ad::Shape s, uint64_t seed) {
  Param<double> x("x", s);
  ad::randomize(x, seed);
  return x;
}

// Perturbs every parameter so that norms' unit gains and zero biases do not hide errors.
void jitter(Module<double>& m, uint64_t seed) {
  Rng rng(seed);
  for (Param<double>* p : m.parameters())
    for (int64_t i = 0; i < p->value.numel(); ++i) p->value[i] += 0.3 * (uniform01(rng) - 0.5);
}

TEST(Module, NamesAreDottedPathsAndCountsAdd) {
  Rng rng(1);
  TransformerEncoder<float> enc({.d_model = 8, .heads = 2, .ffn = 16, .layers = 2}, rng);
  ParamList<float> ps = enc.parameters("enc.");
  std::vector<std::string> names;
  for (auto* p : ps) names.push_back(p->name);
  EXPECT_EQ(names.front(), "enc.blocks.0.norm1.weight");
  EXPECT_NE(std::find(names.begin(), names.end(), "enc.blocks.0.attn.wq.weight"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "enc.blocks.1.linear2.bias"), names.end());
  EXPECT_EQ(names.back(), "enc.norm.bias");
  // per block: 2 LayerNorms (2*16) + 4 projections (4*72) + linear1 (8*16+16) + linear2 (16*8+8)
  const int64_t per_block = 32 + 288 + 144 + 136;
  EXPECT_EQ(enc.num_parameters(), 2 * per_block + 16);
  // Calling parameters() again does not stack prefixes.
  EXPECT_EQ(enc.parameters()[0]->name, "blocks.0.norm1.weight");
  EXPECT_EQ(enc.parameters()[0]->name, "blocks.0.norm1.weight");
  int visited = 0;
  enc.visit_parameters([&](const std::string& n, Param<float>& p) {
    EXPECT_EQ(n, p.name);
    ++visited;
  });
  EXPECT_EQ(visited, static_cast<int>(ps.size()));
}

TEST(Init, SeededAndWithinBounds) {
  Rng a(42), b(42), c(43);
  Linear<float> la(64, 32, a, {.init = LinearInit::kXavierUniform});
  Linear<float> lb(64, 32, b, {.init = LinearInit::kXavierUniform});
  Linear<float> lc(64, 32, c, {.init = LinearInit::kXavierUniform});
  const double bound = std::sqrt(6.0 / 96);
  double max_abs = 0;
  int differ = 0;
  for (int64_t i = 0; i < la.weight().value.numel(); ++i) {
    EXPECT_EQ(la.weight().value[i], lb.weight().value[i]);
    differ += la.weight().value[i] != lc.weight().value[i];
    max_abs = std::max(max_abs, std::abs(static_cast<double>(la.weight().value[i])));
  }
  EXPECT_LE(max_abs, bound);
  EXPECT_GT(max_abs, 0.9 * bound);
  EXPECT_GT(differ, 2000);
  EXPECT_EQ(la.bias()->value[0], 0.0f);

  Tensor<double> t({200, 100});
  Rng r(7);
  init_kaiming_normal(t, 100, r);
  double s2 = 0;
  for (int64_t i = 0; i < t.numel(); ++i) s2 += t[i] * t[i];
  EXPECT_NEAR(s2 / t.numel(), 2.0 / 100, 0.002);  // variance gain^2 / fan_in
}

TEST(Linear, ForwardMatchesReferenceAndGradchecks) {
  Rng rng(3);
  Linear<double> lin(3, 4, rng, {.act = ad::Act::kTanh});
  Param<double> x = random_input({5, 3}, 11);
  Tape<double> tape;
  Var<double> y = lin.forward(tape.input(x.value));
  ASSERT_EQ(y.shape(), (ad::Shape{5, 4}));
  for (int n = 0; n < 5; ++n)
    for (int o = 0; o < 4; ++o) {
      double z = lin.bias()->value[o];
      for (int i = 0; i < 3; ++i) z += x.value[n * 3 + i] * lin.weight().value[o * 3 + i];
      EXPECT_NEAR(y.value()[n * 4 + o], std::tanh(z), 1e-14);
    }
  auto r = check_module(lin, x, [&](Var<double> v) { return lin.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
  EXPECT_THROW(lin.forward(tape.input(Tensor<double>({5, 4}))), std::invalid_argument);
}

TEST(MLP, ShapesNamesAndGradcheckOnTokens) {
  Rng rng(4);
  MLP<double> mlp({6, 10, 10, 3}, rng, {.act = ad::Act::kSiLU});
  EXPECT_EQ(mlp.num_layers(), 3);
  EXPECT_EQ(mlp.parameters().back()->name, "layers.2.bias");
  EXPECT_EQ(mlp.num_parameters(), 6 * 10 + 10 + 10 * 10 + 10 + 10 * 3 + 3);
  Param<double> x = random_input({2, 3, 6}, 12);  // (B, T, D) works on the last axis
  auto r = check_module(mlp, x, [&](Var<double> v) { return mlp.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
}

TEST(RMSNorm, NormalisesRowsAndGradchecks) {
  RMSNorm<double> norm(6);
  Param<double> x = random_input({4, 6}, 13);
  Tape<double> tape;
  Var<double> y = norm.forward(tape.input(x.value));
  for (int n = 0; n < 4; ++n) {
    double ms = 0;
    for (int i = 0; i < 6; ++i) ms += y.value()[n * 6 + i] * y.value()[n * 6 + i];
    EXPECT_NEAR(ms / 6, 1.0, 1e-4);  // unit RMS (up to eps)
  }
  jitter(norm, 5);
  auto r = check_module(norm, x, [&](Var<double> v) { return norm.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
}

TEST(LayerNorm, StandardisesRowsAndGradchecks) {
  LayerNorm<double> norm(5);
  Param<double> x = random_input({2, 3, 5}, 14);
  Tape<double> tape;
  Var<double> y = norm.forward(tape.input(x.value));
  for (int n = 0; n < 6; ++n) {
    double m = 0, v = 0;
    for (int i = 0; i < 5; ++i) m += y.value()[n * 5 + i] / 5;
    for (int i = 0; i < 5; ++i) v += std::pow(y.value()[n * 5 + i] - m, 2) / 5;
    EXPECT_NEAR(m, 0.0, 1e-12);
    EXPECT_NEAR(v, 1.0, 1e-3);
  }
  jitter(norm, 6);
  auto r = check_module(norm, x, [&](Var<double> v) { return norm.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
  EXPECT_EQ(parse_norm("rmsnorm"), NormLayer::kRMSNorm);
  EXPECT_THROW(parse_norm("batchnorm"), std::invalid_argument);
}

// Reference multi-head self-attention in plain loops: x (B, T, D).
std::vector<double> reference_mha(MultiHeadAttention<double>& m, const Tensor<double>& x, int B,
                                  int T, int D) {
  const int H = m.heads(), dh = D / H;
  auto proj = [&](Linear<double>& l, const double* in, int rows) {
    std::vector<double> out(rows * D);
    for (int r = 0; r < rows; ++r)
      for (int o = 0; o < D; ++o) {
        double z = l.bias()->value[o];
        for (int i = 0; i < D; ++i) z += in[r * D + i] * l.weight().value[o * D + i];
        out[r * D + o] = z;
      }
    return out;
  };
  const auto q = proj(m.wq(), x.data(), B * T), k = proj(m.wk(), x.data(), B * T),
             v = proj(m.wv(), x.data(), B * T);
  std::vector<double> a(B * T * D, 0.0);
  for (int b = 0; b < B; ++b)
    for (int h = 0; h < H; ++h)
      for (int i = 0; i < T; ++i) {
        std::vector<double> s(T);
        double mx = -1e300, z = 0;
        for (int j = 0; j < T; ++j) {
          double d = 0;
          for (int c = 0; c < dh; ++c)
            d += q[(b * T + i) * D + h * dh + c] * k[(b * T + j) * D + h * dh + c];
          s[j] = d / std::sqrt(static_cast<double>(dh));
          mx = std::max(mx, s[j]);
        }
        for (int j = 0; j < T; ++j) z += (s[j] = std::exp(s[j] - mx));
        for (int j = 0; j < T; ++j)
          for (int c = 0; c < dh; ++c)
            a[(b * T + i) * D + h * dh + c] += s[j] / z * v[(b * T + j) * D + h * dh + c];
      }
  return proj(m.wo(), a.data(), B * T);
}

TEST(MultiHeadAttention, MatchesReferenceAndGradchecks) {
  Rng rng(5);
  MultiHeadAttention<double> mha(8, 2, rng);
  jitter(mha, 7);  // non-zero biases
  Param<double> x = random_input({2, 3, 8}, 15);
  Tape<double> tape;
  Var<double> y = mha.forward(tape.input(x.value));
  const std::vector<double> ref = reference_mha(mha, x.value, 2, 3, 8);
  ASSERT_EQ(y.numel(), static_cast<int64_t>(ref.size()));
  for (size_t i = 0; i < ref.size(); ++i) EXPECT_NEAR(y.value()[i], ref[i], 1e-12) << i;
  auto r = check_module(mha, x, [&](Var<double> v) { return mha.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
  // The key bias's gradient vanishes (see is_key_bias); the value bias's does not.
  for (Param<double>* p : mha.parameters()) p->zero_grad();
  tape.clear();
  tape.backward(weighted_sum(mha.forward(tape.input(x.value)), 77));
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(mha.wk().bias()->grad[i], 0.0, 1e-12);
  double vb = 0;
  for (int i = 0; i < 8; ++i) vb += std::abs(mha.wv().bias()->grad[i]);
  EXPECT_GT(vb, 1e-3);
  EXPECT_THROW(MultiHeadAttention<double>(10, 3, rng), std::invalid_argument);
}

TEST(MultiHeadAttention, CrossAttentionGradchecks) {
  Rng rng(6);
  MultiHeadAttention<double> mha(4, 2, rng);
  jitter(mha, 8);
  Param<double> x = random_input({2, 3, 4}, 16), c = random_input({2, 5, 4}, 17);
  ParamList<double> ps;
  for (Param<double>* p : mha.parameters())
    if (!is_key_bias(p->name)) ps.push_back(p);
  ps.push_back(&x);
  ps.push_back(&c);
  auto r = ad::gradcheck(
      [&](Tape<double>& t) { return weighted_sum(mha.forward(t.param(x), t.param(c)), 3); }, ps);
  EXPECT_TRUE(r.passed()) << r.summary();
}

TEST(TransformerEncoderLayer, GradchecksWithLayerNormAndRMSNorm) {
  for (NormLayer kind : {NormLayer::kLayerNorm, NormLayer::kRMSNorm}) {
    Rng rng(8);
    TransformerEncoderLayer<double> layer({.d_model = 8, .heads = 2, .ffn = 12, .norm = kind}, rng);
    jitter(layer, 9);
    Param<double> x = random_input({2, 4, 8}, 18);
    auto r = check_module(layer, x, [&](Var<double> v) { return layer.forward(v); });
    EXPECT_TRUE(r.passed()) << (kind == NormLayer::kRMSNorm ? "rmsnorm: " : "layernorm: ")
                            << r.summary();
  }
}

TEST(TransformerEncoder, StackGradchecksAndIsPermutationEquivariant) {
  Rng rng(9);
  TransformerEncoder<double> enc(
      {.d_model = 8, .heads = 2, .ffn = 12, .norm = NormLayer::kRMSNorm, .layers = 2}, rng);
  jitter(enc, 10);
  Param<double> x = random_input({1, 4, 8}, 19);
  auto r = check_module(enc, x, [&](Var<double> v) { return enc.forward(v); },
                        {.max_entries_per_param = 24});
  EXPECT_TRUE(r.passed()) << r.summary();
  // Without positions, swapping tokens 0 and 2 swaps the outputs.
  Tensor<double> xs = x.value;
  for (int c = 0; c < 8; ++c) std::swap(xs[0 * 8 + c], xs[2 * 8 + c]);
  Tape<double> tape;
  Var<double> y = enc.forward(tape.input(x.value));
  Var<double> ys = enc.forward(tape.input(xs));
  for (int c = 0; c < 8; ++c) {
    EXPECT_NEAR(y.value()[0 * 8 + c], ys.value()[2 * 8 + c], 1e-12);
    EXPECT_NEAR(y.value()[1 * 8 + c], ys.value()[1 * 8 + c], 1e-12);
  }
}

TEST(SinusoidalTimeEmbedding, MatchesFormulaAndGradchecksInTime) {
  SinusoidalTimeEmbedding<double> dp(8, {.scale = 100.0});  // Diffusion Policy: i / (h - 1)
  SinusoidalTimeEmbedding<double> anchor(8, {.scale = 100.0, .half_minus_one = false});
  EXPECT_NEAR(dp.frequencies()[3], 100.0 * std::exp(-std::log(10000.0) * 3 / 3), 1e-12);
  EXPECT_NEAR(anchor.frequencies()[3], 100.0 * std::exp(-std::log(10000.0) * 3 / 4), 1e-12);
  Param<double> t("t", {3});
  t.value[0] = 0.1;
  t.value[1] = 0.55;
  t.value[2] = 0.93;
  Tape<double> tape;
  Var<double> y = dp.forward(tape.input(t.value));
  ASSERT_EQ(y.shape(), (ad::Shape{3, 8}));
  for (int b = 0; b < 3; ++b)
    for (int i = 0; i < 4; ++i) {
      const double a = t.value[b] * dp.frequencies()[i];
      EXPECT_NEAR(y.value()[b * 8 + i], std::sin(a), 1e-15);
      EXPECT_NEAR(y.value()[b * 8 + 4 + i], std::cos(a), 1e-15);
    }
  // Smaller scale so that finite differences of sin(100 t) stay accurate.
  SinusoidalTimeEmbedding<double> slow(6, {.scale = 3.0});
  auto r = ad::gradcheck(
      [&](Tape<double>& tp) { return weighted_sum(slow.forward(tp.param(t)), 4); }, {&t});
  EXPECT_TRUE(r.passed()) << r.summary();
  Tape<double> t2;
  EXPECT_THROW(dp.forward(t2.input(Tensor<double>({3, 2}))), std::invalid_argument);
  EXPECT_THROW(SinusoidalTimeEmbedding<double>(7), std::invalid_argument);
}

TEST(LearnedPositionalEmbedding, AddsPerTokenAndGradchecks) {
  Rng rng(10);
  LearnedPositionalEmbedding<double> pos(3, 4, rng, 0.5);
  Param<double> x = random_input({2, 3, 4}, 20);
  Tape<double> tape;
  Var<double> y = pos.forward(tape.input(x.value));
  for (int b = 0; b < 2; ++b)
    for (int i = 0; i < 12; ++i)
      EXPECT_DOUBLE_EQ(y.value()[b * 12 + i], x.value[b * 12 + i] + pos.weight().value[i]);
  auto r = check_module(pos, x, [&](Var<double> v) { return pos.forward(v); });
  EXPECT_TRUE(r.passed()) << r.summary();
}

}  // namespace
}  // namespace symflow::nn
