// The Push-T feedback expert: success, mirror equivariance, and that its action is a function of
// the state alone (the property the planner expert lacks).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "sims/pusht.h"
#include "tests/sims/pusht_mirror.h"

namespace symflow::sims {
namespace {


// Runs one episode of the feedback expert; returns the number of steps, sets *success.
int run_episode(uint64_t seed, MirrorSide cfg, bool* success) {
  PushTEnv env(false);
  env.reset(seed, cfg);
  PushTFeedbackExpert expert;
  expert.reset(env, seed);
  StepResult r;
  do {
    double a[2];
    expert.act(env, a);
    r = env.step(a);
  } while (!r.done);
  *success = r.success;
  return env.steps();
}

TEST(PushTFeedbackExpert, SucceedsOnAHandfulOfSeeds) {
  for (const MirrorSide cfg : {MirrorSide::kE, MirrorSide::kGr})
    for (uint64_t seed = 100; seed < 110; ++seed) {
      bool ok = false;
      run_episode(seed, cfg, &ok);
      EXPECT_TRUE(ok) << config_name(cfg) << " seed " << seed;
    }
}

TEST(PushTFeedbackExpert, IsMirrorEquivariant) {
  // Closed loop in both worlds: the g_r expert's action is the reflection of the e expert's.
  double worst = 0;
  for (uint64_t seed = 30; seed < 36; ++seed)
    worst = std::max(worst, closed_loop_mirror_deviation<PushTFeedbackExpert>(seed, 100));
  EXPECT_LT(worst, 0.5);
}

// Plays an episode of seed 5 with `make()`'s expert and, at every step, asks a fresh expert
// (seeded `fresh_seed`) on a copy restored from the live state. Returns the number of steps
// compared before the first differing action (all of them if none differs); *differs says
// whether one did.
template <class MakeExpert>
int steps_until_fresh_expert_differs(MakeExpert make, uint64_t fresh_seed, bool* differs) {
  PushTEnv live(false), other(false);
  live.reset(5, MirrorSide::kE);
  other.reset(6, MirrorSide::kE);
  auto expert = make();
  expert->reset(live, 5);
  *differs = false;
  int t = 0;
  for (; t < 150; ++t) {
    const auto snap = live.snapshot();
    double a[2], b[2];
    expert->act(live, a);
    other.restore(snap);
    auto fresh = make();
    fresh->reset(other, fresh_seed);
    fresh->act(other, b);
    if (a[0] != b[0] || a[1] != b[1]) {
      *differs = true;
      break;
    }
    if (live.step(a).done) break;
  }
  return t;
}

TEST(PushTFeedbackExpert, ActionIsAFunctionOfTheState) {
  // A fresh expert at a restored earlier state acts bit for bit like the live one: nothing but
  // the state decides (over a whole episode).
  bool differs = true;
  const int steps = steps_until_fresh_expert_differs(
      [] { return std::make_unique<PushTFeedbackExpert>(); }, 999, &differs);
  EXPECT_FALSE(differs) << "at step " << steps;
  EXPECT_GT(steps, 20);
  // The planner keeps a plan: a fresh one at the same state acts otherwise somewhere.
  steps_until_fresh_expert_differs([] { return std::make_unique<PushTExpert>(); }, 5, &differs);
  EXPECT_TRUE(differs);
}

TEST(PushTFeedbackExpert, IsTheDefaultAndThePlannerIsNamed) {
  PushTEnv env(false);
  EXPECT_NE(dynamic_cast<PushTFeedbackExpert*>(make_expert(env).get()), nullptr);
  EXPECT_NE(dynamic_cast<PushTFeedbackExpert*>(make_expert(env, "feedback").get()), nullptr);
  EXPECT_NE(dynamic_cast<PushTExpert*>(make_expert(env, "planner").get()), nullptr);
  try {
    make_expert(env, "oracle");
    FAIL() << "an unknown expert name was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'oracle'"), std::string::npos) << e.what();
  }
}

// Disabled by default (run with --gtest_also_run_disabled_tests): the success rate over many
// seeds in e and g_r (SYMFLOW_EXPERT_SEEDS, default 100), as docs/pusht.md reports it.
TEST(PushTFeedbackExpert, DISABLED_SuccessRateOverManySeeds) {
  const char* n_env = std::getenv("SYMFLOW_EXPERT_SEEDS");
  const int n = n_env ? std::atoi(n_env) : 100;
  for (const MirrorSide cfg : {MirrorSide::kE, MirrorSide::kGr}) {
    int ok_count = 0;
    std::vector<int> lengths;
    std::string failed;
    const auto t0 = std::chrono::steady_clock::now();
    for (int seed = 0; seed < n; ++seed) {
      bool ok = false;
      lengths.push_back(run_episode(uint64_t(seed), cfg, &ok));
      ok_count += ok;
      if (!ok) failed += " " + std::to_string(seed);
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::sort(lengths.begin(), lengths.end());
    std::printf("pusht feedback expert %s: %d/%d success, median %d steps, %.2f ms per episode\n",
                config_name(cfg), ok_count, n, lengths[lengths.size() / 2], 1e3 * sec / n);
    if (!failed.empty()) std::printf("  failed seeds:%s\n", failed.c_str());
    EXPECT_GE(ok_count, 0.98 * n);
  }
}

}  // namespace
}  // namespace symflow::sims
