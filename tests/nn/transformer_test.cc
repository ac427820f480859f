// The token network of the transformer velocity field in double: Linear embedding -> learned
// positions -> pre-norm TransformerEncoder (RMSNorm, tanh-GELU, final norm) -> Linear head,
// gradient-checked end to end (parameters and input), and the positions really break the
// permutation symmetry of the tokens (without them the action tokens of a chunk would be
// interchangeable).
#include "nn/transformer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "autodiff/gradcheck.h"
#include "autodiff/ops.h"
#include "nn/layers.h"

namespace ad = symflow::ad;
namespace nn = symflow::nn;

namespace {

// Input D = 6 per token, T = 5 tokens, width 8 (2 heads), 2 blocks, 3 outputs per token.
struct TokenNet : nn::Module<double> {
  nn::Linear<double> embed;
  nn::LearnedPositionalEmbedding<double> pos;
  nn::TransformerEncoder<double> enc;
  nn::Linear<double> head;
  explicit TokenNet(nn::Rng& rng)
      : embed(6, 8, rng),
        pos(5, 8, rng, 0.5),
        enc(nn::TransformerOptions{.d_model = 8,
                                   .heads = 2,
                                   .ffn = 16,
                                   .ffn_act = ad::Act::kGELU,
                                   .norm = nn::NormLayer::kRMSNorm,
                                   .layers = 2,
                                   .final_norm = true},
            rng),
        head(8, 3, rng) {
    add_module("embed", &embed);
    add_module("pos", &pos);
    add_module("encoder", &enc);
    add_module("head", &head);
  }
  ad::Var<double> forward(ad::Var<double> x) {
    return head.forward(enc.forward(pos.forward(embed.forward(x))));
  }
};

}  // namespace

TEST(TransformerTokenNet, GradchecksEndToEndInDouble) {
  nn::Rng rng(4);
  TokenNet net(rng);
  ad::Param<double> x("x", {2, 5, 6});
  ad::randomize(x, 5);
  std::vector<double> w(2 * 5 * 3);
  for (size_t i = 0; i < w.size(); ++i) w[i] = std::sin(1.7 * double(i) + 0.3);
  auto params = net.parameters();
  std::vector<ad::Param<double>*> checked(params.begin(), params.end());
  checked.push_back(&x);
  // sum(w . y): every output entry enters the loss with its own weight.
  auto loss = [&](ad::Tape<double>& t) {
    ad::Var<double> y = net.forward(t.param(x));
    return ad::sum(ad::mul(y, t.constant(w.data(), y.shape())));
  };
  ad::GradCheckResult r = ad::gradcheck(loss, checked, {.max_entries_per_param = 12});
  EXPECT_TRUE(r.within_tolerance) << r.summary();
  EXPECT_GT(r.entries_checked, 200);
  // Every parameter gets a gradient except the key bias, which softmax cannot see (adding
  // q . b_k to every score of a row changes nothing): asserted zero instead.
  for (size_t i = 0; i < checked.size(); ++i) {
    const std::string& name = checked[i]->name;
    const bool key_bias =
        name.find("wk.") != std::string::npos && name.find("bias") != std::string::npos;
    EXPECT_EQ(bool(r.param_nonzero[i]), !key_bias) << name;
  }
}

TEST(TransformerTokenNet, PositionsBreakTokenPermutationSymmetry) {
  nn::Rng rng(6);
  TokenNet net(rng);
  ad::Tensor<double> x({1, 5, 6});
  ad::randomize(x, 7);
  ad::Tensor<double> xs = x;
  for (int c = 0; c < 6; ++c) std::swap(xs[0 * 6 + c], xs[3 * 6 + c]);
  ad::Tape<double> tape;
  ad::Var<double> y = net.forward(tape.input(x));
  ad::Var<double> ys = net.forward(tape.input(xs));
  // With positions, output 3 of the swapped input is not output 0 of the original.
  double diff = 0;
  for (int c = 0; c < 3; ++c) diff = std::max(diff, std::abs(y.value()[c] - ys.value()[3 * 3 + c]));
  EXPECT_GT(diff, 1e-3);
  // Zeroing the positions restores the symmetry exactly (the check can see a swap).
  net.pos.weight().value.fill(0.0);
  ad::Var<double> y0 = net.forward(tape.input(x));
  ad::Var<double> ys0 = net.forward(tape.input(xs));
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(y0.value()[c], ys0.value()[3 * 3 + c], 1e-12);
}
