// One trained model, many threads: the model/workspace split under the evaluation that every
// experiment runs (output = "clean", 2 evaluation threads sharing one PolicyModel).
//
// Before the split, Policy::sample const_cast the shared field and every forward() wrote member
// scratch (the clean output's 1/max(1 - k, 0.05) factors, ELinear's per-irrep outputs), so two
// evaluation threads could scale one's velocity by the other's factors. These tests run the
// buildable fields (tests/support/fields.h) with the clean output at 1 and at 2 threads and require identical
// episodes; they are labelled `threads` so that the ThreadSanitizer build runs them too.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "flowmatch/collect.h"
#include "flowmatch/evaluate.h"
#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"
#include "tests/support/fields.h"

namespace fm = symflow::fm;

namespace {

using symflow::test::Field;
using symflow::test::kFields;

fm::TrainConfig config_of(const Field& f) {
  fm::TrainConfig c = symflow::test::small_config(f);  // the clean output, whose factors raced
  c.pred_horizon = 8;
  c.action_horizon = 4;
  c.width = 64;
  c.depth = 2;
  c.steps = 120;
  c.batch_size = 64;
  c.lr = 3e-3;
  c.warmup_steps = 10;
  c.val_fraction = 0;
  c.seed = 5;
  c.validate();
  return c;
}

// toy_reach demonstrations in e, collected on 2 threads (collection is part of the threaded path).
const fm::DemoDataset& demos() {
  static const fm::DemoDataset d = [] {
    fm::ToyReachEnv env;
    fm::CollectOptions co;
    co.episodes = 40;
    co.threads = 2;
    return fm::collect(env, fm::make_toy_expert, co);
  }();
  return d;
}

// A briefly trained model of field f (trained on 2 OpenMP threads), trained once per process
// and shared by the tests.
std::shared_ptr<const fm::PolicyModel> trained(const Field& f) {
  static std::map<std::string, std::shared_ptr<const fm::PolicyModel>> cache;
  auto it = cache.find(f.name);
  if (it != cache.end()) return it->second;
  fm::TrainConfig c = config_of(f);
  c.threads = 2;
  fm::Trainer t(c, demos());
  for (int64_t s = 0; s < t.model().config.steps; ++s) t.step();
  return cache[f.name] = t.ema_model();
}

}  // namespace

TEST(EvalThreads, CleanOutputEpisodesIdenticalAtOneAndTwoThreads) {
  for (const Field& f : kFields) {
    SCOPED_TRACE(f.name);
    std::shared_ptr<const fm::PolicyModel> model = trained(f);
    fm::ToyReachEnv env;
    fm::EvalOptions eo;
    eo.episodes = 12;
    eo.seed = 4;
    eo.threads = 1;
    const fm::EvalResult r1 = fm::evaluate(model, env, eo);
    eo.threads = 2;
    const fm::EvalResult r2 = fm::evaluate(model, env, eo);
    ASSERT_EQ(r1.success.size(), size_t(eo.episodes));
    EXPECT_EQ(r1.success, r2.success);
    EXPECT_EQ(r1.steps, r2.steps);
    EXPECT_EQ(r1.score, r2.score);  // bit for bit: each episode's arithmetic is its own
    EXPECT_EQ(r1.diagnostics, r2.diagnostics);
    ASSERT_EQ(r1.diagnostics.at("goal_distance").size(), size_t(eo.episodes));
    // Not vacuous: the episodes differ from one another (a policy that does the same thing in
    // every episode, or an evaluation that ran none, would make the comparison trivial).
    const auto [lo, hi] = std::minmax_element(r1.score.begin(), r1.score.end());
    EXPECT_LT(*lo, *hi) << "every episode scored the same";
    std::printf("[eval threads, %s, clean output] success %.2f, score %.4f, steps %.1f\n", f.name,
                r1.success_rate, r1.mean_score, r1.mean_steps);
  }
}

// Two std::threads sample from one shared model at once, each through its own Policy (its own
// tape and workspace), and get exactly what one thread gets alone.
TEST(EvalThreads, ConcurrentPoliciesOnOneModelMatchSerialSampling) {
  for (const Field& f : kFields) {
    SCOPED_TRACE(f.name);
    std::shared_ptr<const fm::PolicyModel> model = trained(f);
    const int B = 3, O = model->obs_size(), C = model->chunk_size();
    // Different inputs (and batch sizes' worth of k factors) per thread, so a shared buffer
    // would mix them.
    auto inputs = [&](int who, std::vector<float>& obs, std::vector<float>& a0) {
      obs.resize(size_t(B) * O);
      a0.resize(size_t(B) * C);
      for (size_t i = 0; i < obs.size(); ++i) obs[i] = 0.3f * float((i * 7 + who * 13) % 11) - 1.5f;
      for (size_t i = 0; i < a0.size(); ++i) a0[i] = 0.2f * float((i * 5 + who * 3) % 9) - 0.8f;
    };
    auto run = [&](int who, int repeats, std::vector<float>& out) {
      fm::Policy p(model);
      std::vector<float> obs, a0;
      inputs(who, obs, a0);
      out.resize(size_t(B) * C);
      for (int r = 0; r < repeats; ++r) p.sample(obs.data(), a0.data(), out.data(), who + 1);
    };
    std::vector<float> alone0, alone1, both0, both1;
    run(0, 1, alone0);
    run(1, 1, alone1);
    std::thread t0([&] { run(0, 20, both0); });
    std::thread t1([&] { run(1, 20, both1); });
    t0.join();
    t1.join();
    EXPECT_EQ(alone0, both0);
    EXPECT_EQ(alone1, both1);
    EXPECT_NE(alone0, alone1);
  }
}
