// A training step (batch prep, forward, loss, backward, clipping, AdamW, EMA) allocates nothing
// after the first steps. This binary replaces the C allocation functions (glibc's malloc family,
// which std::aligned_alloc and the GEMM library end in) and operator new with counting wrappers
// around glibc's __libc_* entry points, so every heap allocation in the step is seen, and each is
// attributed to the shared object that called the allocator: the OpenMP runtime (libgomp) and the
// GEMM library (oneDNN) are counted apart from everything else.
#include <gtest/gtest.h>

#include <cmath>

#include "nn/init.h"
#include "nn/layers.h"
#include "nn/optim.h"
#include "nn/transformer.h"
#include "tests/support/counting_allocator.h"

namespace symflow::nn {
namespace {

using ad::Param;
using ad::Tape;
using ad::Var;

// One flow-matching step on a fixed batch: a_k = (1-k) a0 + k a1, target a1 - a0.
template <class Net>
struct Step {
  Net& net;
  ParamList<float> params;
  AdamW<float> opt;
  EMA<float> ema;
  Tape<float> tape;
  int64_t B, D;
  ad::Tensor<float> a1, a0, k, ak, target;
  Rng rng{0};
  Step(Net& n, int64_t batch, int64_t dim)
      : net(n),
        params(n.parameters()),
        opt(params, {.lr = 1e-4}),
        ema(params),
        B(batch),
        D(dim),
        a1({batch, dim}),
        a0({batch, dim}),
        k({batch, 1}),
        ak({batch, dim}),
        target({batch, dim}) {
    init_normal(a1, 0.0, 1.0, rng);
  }
  // fwd(tape, a_k, k) records the network and returns the predicted velocity (B, D).
  template <class F>
  float run(const F& fwd) {
    init_normal(a0, 0.0, 1.0, rng);
    init_uniform(k, 0.0, 1.0, rng);
    for (int64_t b = 0; b < B; ++b)
      for (int64_t d = 0; d < D; ++d) {
        const int64_t i = b * D + d;
        ak[i] = (1 - k[b]) * a0[i] + k[b] * a1[i];
        target[i] = a1[i] - a0[i];
      }
    tape.clear();
    opt.zero_grad();
    Var<float> pred = fwd(tape, ak.data(), k.data());
    Var<float> loss = ad::mse(pred, tape.constant(target.data(), pred.shape()));
    tape.backward(loss);
    clip_grad_norm(params, 1.0);
    opt.step();
    ema.update();
    return tape.item(loss);
  }
};

TEST(TrainingStep, CounterSeesAllocations) {
  auto [all, own] = probe_allocations();
  EXPECT_GE(all, 2);  // the compiler may elide one new/delete pair
  EXPECT_EQ(own, all);
}

TEST(TrainingStep, OptimiserEmaAndClippingAllocateNothing) {
  Rng rng(3);
  MLP<float> mlp({16, 256, 256, 8}, rng);  // the 256x256 weight takes the multi-threaded path
  ParamList<float> ps = mlp.parameters();
  AdamW<float> adamw(ps, {.lr = 1e-3});
  SGD<float> sgd(ps, {.lr = 1e-3, .momentum = 0.9});
  EMA<float> ema(ps);
  auto work = [&] {
    for (auto* p : ps) p->grad.fill(0.01f);
    clip_grad_norm(ps, 0.1);
    adamw.step();
    sgd.step();
    ema.update();
    adamw.zero_grad();
  };
  work();  // first use of the OpenMP thread pool
  auto [all, own] = allocations_during([&] {
    for (int i = 0; i < 5; ++i) work();
  });
  EXPECT_EQ(all, 0) << "allocations in 5 optimiser/EMA/clipping rounds";
  EXPECT_EQ(own, 0);
  EXPECT_NE(mlp.layer(1).weight().value[0], 0.0f);
}

// The whole step: nothing outside the OpenMP runtime and the GEMM library may allocate, and the
// total per step must be the same every step (steady state: no growth, no leak).
template <class Net, class F>
void expect_steady_state(Step<Net>& s, const F& fwd, Param<float>& probe) {
  s.run(fwd);
  s.run(fwd);
  const float* w0 = probe.value.data();
  const float* g0 = probe.grad.data();
  const auto stats = s.tape.stats();
  std::vector<long> per_step_all;
  for (int i = 0; i < 4; ++i) {
    float loss = 0;
    auto [all, own] = allocations_during([&] { loss = s.run(fwd); });
    EXPECT_EQ(own, 0) << "allocations by symflow code in steady-state step " << i;
    EXPECT_TRUE(std::isfinite(loss));
    per_step_all.push_back(all);
  }
  for (long a : per_step_all) EXPECT_EQ(a, per_step_all[0]) << "allocations per step vary";
  // Allocations made inside libgomp/libdnnl on behalf of the step (reported, not asserted zero:
  // they are the GEMM library's scratch and the OpenMP runtime's one-thread teams).
  ::testing::Test::RecordProperty("runtime_allocations_per_step",
                                  static_cast<int>(per_step_all[0]));
  EXPECT_EQ(probe.value.data(), w0);
  EXPECT_EQ(probe.grad.data(), g0);
  EXPECT_EQ(s.tape.stats().arena_allocations, stats.arena_allocations);
  EXPECT_EQ(s.tape.stats().arena_capacity, stats.arena_capacity);
  EXPECT_EQ(s.tape.stats().heap_growths, stats.heap_growths);
}

TEST(TrainingStep, MLPStepAllocatesNothingAfterWarmup) {
  Rng rng(1);
  SinusoidalTimeEmbedding<float> temb(16, {.scale = 100.0});
  MLP<float> mlp({32 + 16, 64, 64, 32}, rng, {.act = ad::Act::kSiLU});
  Step<MLP<float>> s(mlp, 32, 32);
  auto fwd = [&](Tape<float>& t, const float* ak, const float* k) {
    Var<float> x = t.input(ak, {32, 32});
    Var<float> e = temb.forward(t.input(k, {32}));
    return mlp.forward(ad::concat({x, e}, 1));
  };
  const float first = s.run(fwd);
  expect_steady_state(s, fwd, mlp.layer(0).weight());
  EXPECT_NE(first, s.run(fwd));
}

TEST(TrainingStep, TransformerStepAllocatesNothingAfterWarmup) {
  Rng rng(2);
  Linear<float> emb(2, 16, rng);
  LearnedPositionalEmbedding<float> pos(8, 16, rng);
  TransformerEncoder<float> enc({.d_model = 16, .heads = 2, .ffn = 32, .layers = 2}, rng);
  Linear<float> head(16, 2, rng);
  struct Net : Module<float> {
    Net(Linear<float>& e, LearnedPositionalEmbedding<float>& p, TransformerEncoder<float>& t,
        Linear<float>& h) {
      add_module("emb", &e);
      add_module("pos", &p);
      add_module("enc", &t);
      add_module("head", &h);
    }
  } net(emb, pos, enc, head);
  Step<Net> s(net, 4, 16);
  auto fwd = [&](Tape<float>& t, const float* ak, const float*) {
    Var<float> x = emb.forward(t.input(ak, {4, 8, 2}));
    return ad::reshape(head.forward(enc.forward(pos.forward(x))), {4, 16});
  };
  expect_steady_state(s, fwd, enc.block(1).attn().wq().weight());
}

}  // namespace
}  // namespace symflow::nn
