// The output parametrisation of the velocity MLP (TrainConfig::output). With a wide action chunk
// (T_p d_act = 320 numbers) and a narrow hidden layer, a network whose output is the velocity
// itself has to carry the noisy chunk from its input to its output and leaves noise in the
// samples; predicting the clean chunk and deriving v = (a1_hat - a_k) / max(1 - k, 0.05) does not.
// A deterministic expert makes the data set's chunk a function of the observation, so a good
// policy's samples must land on it whatever the noise.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "flowmatch/policy.h"
#include "flowmatch/trainer.h"

namespace fm = symflow::fm;
namespace eq = symflow::eq;

namespace {

constexpr int kT = 80, kObs = 3, kAct = 20, kTp = 16;

double target_action(int t, int d) { return std::sin(0.06 * t + 0.7 * d) + 0.1 * d; }

// One deterministic "expert" trajectory, four times: obs_t = (t/T, sin, cos of a phase).
fm::DemoDataset chunk_dataset() {
  fm::DemoDataset ds;
  ds.task = "toy_chunk";
  ds.variant = "default";
  ds.obs_names = {"phase", "s", "c"};
  for (int d = 0; d < kAct; ++d) ds.act_names.push_back("a" + std::to_string(d));
  ds.obs_reflection = eq::SignedPerm::identity(kObs);
  ds.act_reflection = eq::SignedPerm::identity(kAct);
  for (int e = 0; e < 4; ++e) {
    fm::Episode ep;
    ep.length = kT;
    ep.success = true;
    ep.seed = e;
    for (int t = 0; t < kT; ++t) {
      ep.obs.push_back(float(t) / kT);
      ep.obs.push_back(float(std::sin(0.1 * t)));
      ep.obs.push_back(float(std::cos(0.1 * t)));
      for (int d = 0; d < kAct; ++d) ep.actions.push_back(float(target_action(t, d)));
    }
    ds.episodes.push_back(ep);
  }
  return ds;
}

// RMS error (raw units) of sampled chunks against the expert's chunk, over several observations
// and noise draws.
double sample_rms_error(const std::string& output) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.output = output;
  c.obs_horizon = 1;
  c.pred_horizon = kTp;
  c.width = 64;
  c.depth = 2;
  c.steps = 800;
  c.batch_size = 64;
  c.lr = 2e-3;
  c.warmup_steps = 50;
  c.val_fraction = 0.0;
  c.seed = 3;
  c.threads = 1;
  fm::DemoDataset ds = chunk_dataset();
  fm::Trainer trainer(c, ds);
  for (int64_t s = 0; s < c.steps; ++s) trainer.step();
  fm::Policy policy(trainer.ema_model());
  std::mt19937_64 rng(11);
  std::normal_distribution<float> g(0, 1);
  double se = 0;
  int64_t n = 0;
  for (int t = 5; t < kT - kTp; t += 7) {
    std::vector<float> obs = {float(t) / kT, float(std::sin(0.1 * t)), float(std::cos(0.1 * t))};
    std::vector<float> a0(kTp * kAct), chunk(kTp * kAct);
    for (int rep = 0; rep < 4; ++rep) {
      for (float& v : a0) v = g(rng);
      policy.sample(obs.data(), a0.data(), chunk.data(), 1);
      for (int i = 0; i < kTp; ++i)
        for (int d = 0; d < kAct; ++d) {
          const double e = chunk[i * kAct + d] - target_action(t + i, d);
          se += e * e;
          ++n;
        }
    }
  }
  return std::sqrt(se / n);
}

TEST(VelocityOutput, CleanChunkOutputRemovesTheNoiseFromWideChunks) {
  const double clean = sample_rms_error("clean");
  const double velocity = sample_rms_error("velocity");
  std::printf("sample RMS error (actions span about 2.4): clean %.4f, velocity %.4f\n", clean,
              velocity);
  EXPECT_LT(clean, 0.5);  // well inside the actions' spread (velocity output: about 0.95)
  EXPECT_LT(clean, 0.5 * velocity);
}

TEST(VelocityOutput, UnknownOutputIsAnError) {
  fm::TrainConfig c;
  c.output = "residual";
  EXPECT_THROW(c.validate(), std::invalid_argument);
}

}  // namespace
