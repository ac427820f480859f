// The mirrored-noise evaluation (fm::evaluate_twins, Policy::reset's mirror_noise): a closed-loop
// equivariance test of policy + sampler + environment. Untrained fields with random weights and
// identity normalisers on toy_reach: for the exactly equivariant fields (emlp, the C2 average,
// the etransformer) every g_r twin is the mirror image of its e episode; for the plain MLP and
// transformer it is not, so the check can fail.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "flowmatch/evaluate.h"
#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"
#include "tests/support/fields.h"

namespace fm = symflow::fm;
namespace sims = symflow::sims;

namespace {

using symflow::test::Field;
using symflow::test::kFields;

fm::TrainConfig toy_config(const Field& f) {
  fm::TrainConfig c = symflow::test::small_config(f);
  c.obs_horizon = 2;
  c.pred_horizon = 4;
  c.action_horizon = 2;
  c.width = 32;
  c.depth = 2;
  c.integration_steps = 4;
  c.seed = 11;
  return c;
}

std::shared_ptr<const fm::PolicyModel> untrained(const Field& f) {
  return symflow::test::untrained_toy_model(toy_config(f));
}

}  // namespace

TEST(TwinEval, EquivariantPoliciesRollOutMirrorImagesPlainOnesDoNot) {
  for (const Field& f : kFields) {
    SCOPED_TRACE(f.name);
    fm::ToyReachEnv env;
    fm::TwinEvalOptions o;
    o.episodes = 8;
    o.seed = 3;
    o.tolerance = 1e-4;
    const fm::TwinEvalResult r = fm::evaluate_twins(untrained(f), env, o);
    const auto& tw = r.twins;
    ASSERT_EQ(tw.obs_deviation.size(), size_t(o.episodes));
    const double obs_dev = *std::max_element(tw.obs_deviation.begin(), tw.obs_deviation.end());
    const double act_dev = *std::max_element(tw.act_deviation.begin(), tw.act_deviation.end());
    std::printf("[twins, %s] largest deviation obs %.3g act %.3g, trajectories agree %d/%d, "
                "outcomes agree %d/%d\n",
                f.name, obs_dev, act_dev, tw.trajectories_agree, o.episodes, tw.outcomes_agree,
                o.episodes);
    if (f.equivariant) {
      EXPECT_LT(obs_dev, 1e-5);  // float rounding of the network, the environment in double
      EXPECT_LT(act_dev, 1e-5);
      EXPECT_EQ(tw.trajectories_agree, o.episodes);
      EXPECT_EQ(tw.outcomes_agree, o.episodes);
      EXPECT_EQ(r.e.steps, r.gr.steps);
      for (int d : tw.diverged_at) EXPECT_EQ(d, -1);
      // The environment's diagnostics at each episode's end, the same in the mirror twin.
      const std::vector<double>& de = r.e.diagnostics.at("goal_distance");
      const std::vector<double>& dg = r.gr.diagnostics.at("goal_distance");
      ASSERT_EQ(de.size(), size_t(o.episodes));
      ASSERT_EQ(dg.size(), size_t(o.episodes));
      for (int i = 0; i < o.episodes; ++i) EXPECT_NEAR(de[i], dg[i], 1e-5) << i;
      EXPECT_LT(*std::min_element(de.begin(), de.end()), *std::max_element(de.begin(), de.end()))
          << "every episode ended at the same distance";
    } else {
      EXPECT_GT(obs_dev, 1e-2);
      EXPECT_LT(tw.trajectories_agree, o.episodes);
      EXPECT_GE(*std::max_element(tw.diverged_at.begin(), tw.diverged_at.end()), 0);
    }
  }
}

// A NaN in the twins' actions is a divergence even at an infinite tolerance (the deviation
// stored for it is the largest double, which an infinite tolerance would otherwise admit).
TEST(TwinEval, NaNTwinsDivergeAtAnyTolerance) {
  auto model = std::const_pointer_cast<fm::PolicyModel>(untrained(kFields[0]));
  auto named = model->field->named_parameters();
  ASSERT_FALSE(named.empty());
  for (auto& [name, p] : named) p->value[0] = std::numeric_limits<float>::quiet_NaN();
  fm::ToyReachEnv env;
  fm::TwinEvalOptions o;
  o.episodes = 3;
  o.seed = 3;
  o.tolerance = std::numeric_limits<double>::infinity();
  const fm::TwinEvalResult r = fm::evaluate_twins(model, env, o);
  EXPECT_EQ(r.twins.trajectories_agree, 0);
  for (int i = 0; i < o.episodes; ++i) {
    EXPECT_EQ(r.twins.diverged_at[i], 0) << "episode " << i;
    EXPECT_EQ(r.twins.act_deviation[i], std::numeric_limits<double>::max()) << "episode " << i;
  }
}

// The twins are exactly the two separate evaluations: e as evaluate() runs it, g_r with
// mirror_noise (bit for bit, at 1 and 2 threads).
TEST(TwinEval, TwinsAreTheSeparateEvaluations) {
  for (const Field& f : {kFields[0], kFields[4]}) {
    SCOPED_TRACE(f.name);
    const auto model = untrained(f);
    fm::ToyReachEnv env;
    for (int threads : {1, 2}) {
      fm::TwinEvalOptions o;
      o.episodes = 6;
      o.seed = 20;
      o.threads = threads;
      const fm::TwinEvalResult r = fm::evaluate_twins(model, env, o);
      fm::EvalOptions eo;
      eo.episodes = o.episodes;
      eo.seed = o.seed;
      eo.threads = 3 - threads;
      const fm::EvalResult e = fm::evaluate(model, env, eo);
      eo.config = sims::MirrorSide::kGr;
      eo.mirror_noise = true;
      const fm::EvalResult gr = fm::evaluate(model, env, eo);
      EXPECT_EQ(r.e.success, e.success);
      EXPECT_EQ(r.e.steps, e.steps);
      EXPECT_EQ(r.e.score, e.score);
      EXPECT_EQ(r.gr.success, gr.success);
      EXPECT_EQ(r.gr.steps, gr.steps);
      EXPECT_EQ(r.gr.score, gr.score);
      EXPECT_EQ(r.e.diagnostics, e.diagnostics);
      EXPECT_EQ(r.gr.diagnostics, gr.diagnostics);
      EXPECT_DOUBLE_EQ(r.gr.success_rate, gr.success_rate);
      EXPECT_DOUBLE_EQ(r.gr.ci_low, gr.ci_low);
      // Round trip through the cell files' JSON.
      const fm::TwinAgreement back = fm::TwinAgreement::from_json(r.twins.to_json());
      EXPECT_EQ(back.obs_deviation, r.twins.obs_deviation);
      EXPECT_EQ(back.diverged_at, r.twins.diverged_at);
      EXPECT_EQ(back.trajectories_agree, r.twins.trajectories_agree);
    }
  }
}

// What makes the twins: the first chunk of the mirrored observation with mirrored noise is the
// mirror of the original chunk; with the same (unmirrored) noise it is not.
TEST(TwinEval, MirroredNoiseGivesTheMirroredChunk) {
  const auto model = untrained(kFields[4]);  // etransformer
  fm::ToyReachEnv env;
  env.reset(fm::kEvalSeedOffset + 5, sims::MirrorSide::kE);
  std::vector<double> obs(env.obs_dim()), g_obs(env.obs_dim());
  env.observe(obs.data());
  env.obs_reflection().apply(obs.data(), g_obs.data());
  std::vector<double> a(env.act_dim()), g_a(env.act_dim()), b(env.act_dim()), c(env.act_dim());
  fm::Policy p(model), q(model), plain(model);
  p.reset(1, 7);
  q.reset(1, 7, /*mirror_noise=*/true);
  plain.reset(1, 7);
  p.act(obs.data(), a.data());
  q.act(g_obs.data(), b.data());
  plain.act(g_obs.data(), c.data());
  env.act_reflection().apply(a.data(), g_a.data());
  double with = 0, without = 0;
  for (int i = 0; i < env.act_dim(); ++i) {
    with = std::max(with, std::abs(b[i] - g_a[i]));
    without = std::max(without, std::abs(c[i] - g_a[i]));
  }
  EXPECT_LT(with, 1e-5);
  EXPECT_GT(without, 1e-2);
}

TEST(TwinEval, BadOptionsAreRefused) {
  fm::ToyReachEnv env;
  const auto model = untrained(kFields[0]);
  fm::TwinEvalOptions o;
  o.episodes = 0;
  EXPECT_THROW(fm::evaluate_twins(model, env, o), std::invalid_argument);
  o.episodes = 2;
  o.tolerance = -1;
  EXPECT_THROW(fm::evaluate_twins(model, env, o), std::invalid_argument);
}
