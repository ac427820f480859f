// Batch-1 control at run time allocates nothing: after the first chunks, Policy::act (history,
// normalisation, the 10-step Euler sample of a new chunk, the action queue) makes no heap
// allocation in symflow's code, for every velocity field a config can build (the MLP and the
// transformer, plain and equivariant, and the C2 average). The counting allocator of
// tests/support/counting_allocator.h sees every allocation of this binary; those made inside the
// OpenMP runtime or the GEMM library are reported, not asserted.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"
#include "tests/support/counting_allocator.h"
#include "tests/support/fields.h"

namespace fm = symflow::fm;

namespace {

TEST(PolicyAllocation, CounterSeesAllocations) {
  auto [all, own] = probe_allocations();
  EXPECT_GE(all, 2);  // the compiler may elide one new/delete pair
  EXPECT_EQ(own, all);
}

TEST(PolicyAllocation, BatchOneControlStepsAllocateNothingAfterTheFirstChunks) {
  for (const symflow::test::Field& f : symflow::test::kFields) {
    SCOPED_TRACE(f.name);
    fm::TrainConfig c = symflow::test::small_config(f);
    c.obs_horizon = 2;
    c.pred_horizon = 8;
    c.action_horizon = 4;
    c.width = 64;
    c.depth = 2;
    c.integration_steps = 10;
    c.seed = 5;
    fm::Policy policy(symflow::test::untrained_toy_model(c));
    fm::ToyReachEnv env;
    std::vector<double> obs(env.obs_dim()), act(env.act_dim());
    policy.reset(1, /*noise_seed=*/3);
    env.reset(7, symflow::sims::MirrorSide::kE);
    auto control = [&](int steps) {
      for (int s = 0; s < steps; ++s) {
        env.observe(obs.data());
        policy.act(obs.data(), act.data());
        for (double a : act) ASSERT_TRUE(std::isfinite(a));
        if (env.step(act.data()).done) env.reset(7, symflow::sims::MirrorSide::kE);
      }
    };
    control(3 * c.action_horizon);  // three chunks: the workspace and the tape's arena settle
    // Three more chunks, each sampled at the first of its action_horizon steps.
    auto [all, own] = allocations_during([&] { control(3 * c.action_horizon); });
    EXPECT_EQ(own, 0) << "heap allocations by symflow code in 3 chunks of batch-1 control";
    ::testing::Test::RecordProperty(std::string("runtime_allocations_") + f.name, int(all));
  }
}

}  // namespace
