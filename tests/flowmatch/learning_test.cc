// Tests of the learning core: samplers, exact resume, divergence detection, the equivariance of
// the equivnet sampler, and the toy proof of the paper's claims (mode coverage, matching the
// target, zero-shot transfer to the mirrored half of the observation space).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <string>

#include "flowmatch/collect.h"
#include "flowmatch/evaluate.h"
#include "flowmatch/policy.h"
#include "flowmatch/sampler.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "tests/support/scratch.h"

namespace fm = symflow::fm;
namespace ad = symflow::ad;
namespace eq = symflow::eq;

namespace {

// A run folder in this process's own scratch folder (unique per run), not yet existing.
std::string temp_dir(const std::string& name) {
  const std::string p = symflow::test::scratch_path(name);
  std::filesystem::remove_all(p);
  return p;
}

// ---- the toy problem ----------------------------------------------------------------------------
// Observation x = (x1, x2), action a = (a1, a2); g_r negates x1 and a1.
// Given x, a = (phi(x1) + s d, x2) + noise with s = +-1 equally likely, d = 0.5, noise 0.08, and
// phi(x1) = sign(x1) (1 + 0.5 |x1|): p(a | x) = p(g a | g x), and the two modes of x are the
// mirror images of the two modes of g x. phi jumps at 0, so fitting x1 > 0 alone and
// extrapolating does not give the mirrored half (phi(-x1) = -phi(x1)).
constexpr double kD = 0.5, kNoise = 0.08;
double phi(double x1) { return (x1 >= 0 ? 1.0 : -1.0) * (1.0 + 0.5 * std::abs(x1)); }

// x1 uniform in [x1_lo, x1_hi], and with `both_halves` also in the mirror interval.
fm::DemoDataset bimodal_dataset(int n, double x1_lo, double x1_hi, uint64_t seed,
                                bool both_halves = false) {
  fm::DemoDataset ds;
  ds.task = "toy_bimodal";
  ds.variant = "default";
  ds.obs_names = {"x1", "x2"};
  ds.act_names = {"a1", "a2"};
  ds.obs_reflection = {{0, 1}, {-1, 1}};
  ds.act_reflection = {{0, 1}, {-1, 1}};
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, kNoise);
  const int per_episode = 100;
  for (int e = 0; e < n / per_episode; ++e) {
    fm::Episode ep;
    ep.length = per_episode;
    ep.success = true;
    ep.seed = e;
    for (int t = 0; t < per_episode; ++t) {
      double x1 = x1_lo + (x1_hi - x1_lo) * u(rng), x2 = -1 + 2 * u(rng);
      if (both_halves && u(rng) < 0.5) x1 = -x1;
      double s = u(rng) < 0.5 ? 1 : -1;
      ep.obs.push_back(float(x1));
      ep.obs.push_back(float(x2));
      ep.actions.push_back(float(phi(x1) + s * kD + g(rng)));
      ep.actions.push_back(float(x2 + g(rng)));
    }
    ds.episodes.push_back(ep);
  }
  return ds;
}

// Tuning knobs of the toy runs (environment overrides exist only for experimenting by hand).
double knob(const char* name, double def) {
  const char* v = std::getenv(name);
  return v ? std::atof(v) : def;
}

fm::TrainConfig toy_config(fm::Method m) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.obs_horizon = 1;
  c.pred_horizon = 1;
  c.action_horizon = 1;
  c.width = int(knob("SYMFLOW_TOY_WIDTH", 128));
  c.depth = 3;
  c.time_dim = 32;
  c.time_scale = knob("SYMFLOW_TOY_TSCALE", 100);
  c.steps = int64_t(knob("SYMFLOW_TOY_STEPS", 2500));
  c.batch_size = int(knob("SYMFLOW_TOY_BATCH", 128));
  c.lr = knob("SYMFLOW_TOY_LR", 4e-3);
  c.integration_steps = int(knob("SYMFLOW_TOY_ODE", 10));
  c.warmup_steps = 50;
  c.val_fraction = 0.0;
  c.seed = 1;
  return c;
}

// Samples `n` actions for observation x from the policy (normalised noise from `seed`).
std::vector<float> sample_actions(fm::Policy& p, float x1, float x2, int n, uint64_t seed) {
  std::vector<float> obs(2 * n), a0(2 * n), out(2 * n);
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0, 1);
  for (int i = 0; i < n; ++i) {
    obs[2 * i] = x1;
    obs[2 * i + 1] = x2;
    a0[2 * i] = g(rng);
    a0[2 * i + 1] = g(rng);
  }
  p.sample(obs.data(), a0.data(), out.data(), n);
  return out;
}

// Sliced Wasserstein-1 distance between two equal-size 2-D point sets (16 directions).
double sliced_w1(const std::vector<float>& a, const std::vector<float>& b) {
  const int n = int(a.size() / 2);
  double total = 0;
  const int dirs = 16;
  for (int d = 0; d < dirs; ++d) {
    double th = M_PI * d / dirs, c = std::cos(th), s = std::sin(th);
    std::vector<double> pa(n), pb(n);
    for (int i = 0; i < n; ++i) {
      pa[i] = c * a[2 * i] + s * a[2 * i + 1];
      pb[i] = c * b[2 * i] + s * b[2 * i + 1];
    }
    std::sort(pa.begin(), pa.end());
    std::sort(pb.begin(), pb.end());
    double w = 0;
    for (int i = 0; i < n; ++i) w += std::abs(pa[i] - pb[i]);
    total += w / n;
  }
  return total / dirs;
}

struct ToyScore {
  double sw = 0;              // mean sliced W1 to the target over the test observations
  double upper_frac = 0;      // mean fraction of samples nearer the upper mode (target 0.5)
  double worst_frac_err = 0;  // largest |fraction - 0.5| over the test observations
  double off_mode = 0;        // fraction of samples farther than 0.25 from both modes
};

// Scores the policy at observations with x1 in [lo, hi].
ToyScore score(fm::Policy& p, double lo, double hi) {
  ToyScore s;
  const int n = 400, xs = 6;
  std::mt19937_64 rng(99);
  std::normal_distribution<double> g(0, kNoise);
  for (int j = 0; j < xs; ++j) {
    const float x1 = float(lo + (hi - lo) * (j + 0.5) / xs), x2 = float(-0.8 + 1.6 * j / (xs - 1));
    std::vector<float> got = sample_actions(p, x1, x2, n, 1234 + j), want(2 * n);
    int upper = 0, off = 0;
    for (int i = 0; i < n; ++i) {
      double sgn = i % 2 ? 1 : -1;
      want[2 * i] = float(phi(x1) + sgn * kD + g(rng));
      want[2 * i + 1] = float(x2 + g(rng));
      double du = std::abs(got[2 * i] - (phi(x1) + kD)), dl = std::abs(got[2 * i] - (phi(x1) - kD));
      upper += du < dl;
      off += std::min(du, dl) > 0.25;
    }
    s.sw += sliced_w1(got, want) / xs;
    double frac = double(upper) / n;
    s.upper_frac += frac / xs;
    s.worst_frac_err = std::max(s.worst_frac_err, std::abs(frac - 0.5));
    s.off_mode += double(off) / n / xs;
  }
  return s;
}

// Largest |g c(x, a0) - c(g x, g a0)| over a batch (raw action units).
double sampler_equivariance_error(fm::Policy& p) {
  const int n = 64;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-1, 1);
  std::normal_distribution<float> g(0, 1);
  std::vector<float> obs(2 * n), a0(2 * n), gobs(2 * n), ga0(2 * n), c(2 * n), gc(2 * n);
  for (int i = 0; i < 2 * n; ++i) {
    obs[i] = u(rng);
    a0[i] = g(rng);
  }
  for (int i = 0; i < n; ++i) {
    gobs[2 * i] = -obs[2 * i];
    gobs[2 * i + 1] = obs[2 * i + 1];
    ga0[2 * i] = -a0[2 * i];
    ga0[2 * i + 1] = a0[2 * i + 1];
  }
  p.sample(obs.data(), a0.data(), c.data(), n);
  p.sample(gobs.data(), ga0.data(), gc.data(), n);
  double err = 0;
  for (int i = 0; i < n; ++i) {
    err = std::max(err, double(std::abs(-c[2 * i] - gc[2 * i])));
    err = std::max(err, double(std::abs(c[2 * i + 1] - gc[2 * i + 1])));
  }
  return err;
}

std::shared_ptr<fm::PolicyModel> train_toy(fm::Method m, const fm::DemoDataset& ds) {
  fm::Trainer t(toy_config(m), ds);
  auto t0 = std::chrono::steady_clock::now();
  double loss = 0;
  for (int64_t s = 0; s < t.model().config.steps; ++s) loss = t.step();
  double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("  trained %s: %lld steps, %.2f ms/step, last loss %.4f\n", fm::method_name(m),
              static_cast<long long>(t.steps_done()), 1e3 * sec / double(t.steps_done()), loss);
  return t.ema_model();
}

// A field with no parameters: v(a) = -a, so a(1) = a0 / e exactly.
class DecayField : public fm::VelocityField {
 public:
  ad::Var<float> forward(ad::Var<float>, ad::Var<float> a, ad::Var<float>) const override {
    return ad::scale(a, -1.0);
  }
};

}  // namespace

TEST(Sampler, IntegratorsConvergeWithTheirOrder) {
  DecayField f;
  ad::Tape<float> tape;
  std::vector<float> scratch;
  const float obs[1] = {0};
  std::map<fm::Integrator, double> err;
  for (auto integ : {fm::Integrator::kEuler, fm::Integrator::kMidpoint, fm::Integrator::kRK4}) {
    float a[2] = {1.0f, -2.0f};
    fm::integrate_flow(f, tape, obs, a, 1, 1, 2, integ, 10, scratch);
    err[integ] = std::abs(a[0] - std::exp(-1.0)) + std::abs(a[1] + 2 * std::exp(-1.0));
  }
  EXPECT_NEAR(err[fm::Integrator::kEuler], 3 * (std::exp(-1.0) - std::pow(0.9, 10)), 1e-5);
  EXPECT_GT(err[fm::Integrator::kEuler], 10 * err[fm::Integrator::kMidpoint]);
  EXPECT_GT(err[fm::Integrator::kMidpoint], 100 * err[fm::Integrator::kRK4]);
  EXPECT_LT(err[fm::Integrator::kRK4], 1e-5);
}

TEST(Trainer, ResumedRunEqualsUninterruptedRun) {
  fm::DemoDataset ds = bimodal_dataset(1000, -1, 1, 3);
  fm::TrainConfig c = toy_config(fm::Method::kEquivReg);
  c.steps = 40;
  c.width = 32;
  c.checkpoint_every = 1000;
  c.val_fraction = 0.2;
  fm::TrainOptions quiet;
  quiet.progress = false;
  std::string a = temp_dir("run_a"), b = temp_dir("run_b");
  fm::train(c, ds, a, quiet);
  fm::TrainOptions part = quiet;
  part.stop_after = 17;
  fm::TrainResult r1 = fm::train(c, ds, b, part);
  EXPECT_EQ(r1.steps, 17);
  fm::TrainResult r2 = fm::train(c, ds, b, quiet);  // resumes from step 17
  EXPECT_EQ(r2.steps, 40);
  // Bit-identical raw weights, Adam's first and second moments and EMA weights: the whole
  // training state in the two checkpoints, tensor by tensor (the EMA alone could hide a
  // difference, e.g. a resumed run that restarts Adam's moments from zero).
  const symflow::nn::SafeTensors ca = symflow::nn::SafeTensors::load(a + "/checkpoint.safetensors");
  const symflow::nn::SafeTensors cb = symflow::nn::SafeTensors::load(b + "/checkpoint.safetensors");
  fm::PolicyModel fresh;  // the initial weights of the same config
  fresh.config = c;
  fresh.obs_names = ds.obs_names;
  fresh.act_names = ds.act_names;
  fresh.obs_reflection = ds.obs_reflection;
  fresh.act_reflection = ds.act_reflection;
  fresh.build_field();
  const auto w0 = fresh.field->parameters();
  ASSERT_GT(w0.size(), 0u);
  EXPECT_EQ(ca.names(), cb.names());
  EXPECT_EQ(ca.size(), 4 * w0.size()) << "model., optimizer. (2 moments) and ema. per parameter";
  double moved = 0, first_moment = 0, second_moment = 0;
  for (const auto* w : w0) {
    for (const std::string& name : {"model." + w->name, "optimizer." + w->name + ".exp_avg",
                                   "optimizer." + w->name + ".exp_avg_sq", "ema." + w->name}) {
      ASSERT_TRUE(ca.contains(name) && cb.contains(name)) << name;
      const ad::Tensor<float> ta = ca.get<float>(name), tb = cb.get<float>(name);
      ASSERT_EQ(ta.numel(), w->value.numel()) << name;
      ASSERT_EQ(tb.numel(), w->value.numel()) << name;
      for (int64_t j = 0; j < ta.numel(); ++j) ASSERT_EQ(ta[j], tb[j]) << name << "[" << j << "]";
      for (int64_t j = 0; j < ta.numel(); ++j) {
        if (name.rfind("model.", 0) == 0) moved += std::abs(ta[j] - w->value[j]);
        if (name.size() > 8 && name.compare(name.size() - 8, 8, ".exp_avg") == 0)
          first_moment += std::abs(ta[j]);
        if (name.size() > 11 && name.compare(name.size() - 11, 11, ".exp_avg_sq") == 0)
          second_moment += ta[j];
      }
    }
  }
  for (const char* key : {"optimizer.step", "optimizer.lr", "ema.num_updates", "step"})
    EXPECT_EQ(ca.meta(key), cb.meta(key)) << key;
  EXPECT_EQ(cb.meta("optimizer.step"), "40");
  // Not vacuous: the weights moved away from the initial ones and both moments are non-zero.
  EXPECT_GT(moved, 1e-3);
  EXPECT_GT(first_moment, 0.0);
  EXPECT_GT(second_moment, 0.0);
  // Resuming with another configuration is refused, naming the field.
  fm::TrainConfig other = c;
  other.lr = 1e-2;
  try {
    fm::train(other, ds, b, quiet);
    FAIL() << "resume with a different lr was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("train.lr"), std::string::npos) << e.what();
  }
  // metrics.jsonl holds one record per log period, none repeated after the resume.
  std::ifstream m(std::filesystem::path(b) / "metrics.jsonl");
  std::string line;
  int64_t last = 0;
  int lines = 0;
  while (std::getline(m, line)) {
    auto j = nlohmann::json::parse(line);
    EXPECT_GT(j["step"].get<int64_t>(), last);
    last = j["step"].get<int64_t>();
    ++lines;
  }
  EXPECT_EQ(last, 40);
  EXPECT_GE(lines, 1);
  std::filesystem::remove_all(a);
  std::filesystem::remove_all(b);
}

// The loss parts a log record reports are the training step's, also on a validation step: the
// validation pass (EMA weights, no consistency term) leaves them alone.
TEST(Trainer, ValidationKeepsTheLastStepsLossParts) {
  fm::DemoDataset ds = bimodal_dataset(1000, -1, 1, 3);
  fm::TrainConfig c = toy_config(fm::Method::kEquivReg);
  c.width = 32;
  c.val_fraction = 0.2;
  fm::Trainer t(c, ds);
  for (int i = 0; i < 5; ++i) t.step();
  const double fm = t.last_fm_loss(), eq = t.last_eq_loss();
  ASSERT_GT(eq, 0) << "equivreg's consistency term";
  const double val = t.validation_loss();
  EXPECT_GT(val, 0);
  EXPECT_NE(val, fm);
  EXPECT_EQ(t.last_fm_loss(), fm);
  EXPECT_EQ(t.last_eq_loss(), eq);
}

// equivreg's consistency term mean((g v - vg)^2) over N entries: d/dvg = -2/N (g v - vg) either
// way; d/dv = 2/N g^T (g v - vg) (g^T = g for an involution), or 0 with the stop-gradient.
TEST(EquivReg, ConsistencyLossStopsTheGradientAtTheUnmirroredSide) {
  eq::SignedPerm g;
  g.perm = {1, 0, 3, 2};
  g.sign = {1, 1, -1, -1};
  const float v0[8] = {0.3f, -1.2f, 0.7f, 2.0f, -0.4f, 0.9f, 1.5f, -0.8f};
  const float vg0[8] = {-1.0f, 0.2f, 0.5f, -0.6f, 1.1f, 0.0f, -0.3f, 0.4f};
  for (bool stop : {false, true}) {
    ad::Tape<float> t;
    ad::Var<float> v = t.input(v0, {2, 4}, true), vg = t.input(vg0, {2, 4}, true);
    ad::Var<float> loss = fm::consistency_loss(v, vg, g, stop);
    double want = 0;
    float r[8];  // g v - vg
    for (int b = 0; b < 2; ++b) {
      g.apply(v0 + 4 * b, r + 4 * b);
      for (int c = 0; c < 4; ++c) r[4 * b + c] -= vg0[4 * b + c];
    }
    for (float e : r) want += double(e) * e / 8;
    EXPECT_NEAR(t.item(loss), want, 1e-6) << stop;
    t.backward(loss);
    for (int b = 0; b < 2; ++b) {
      float gr[4];  // g^T r = g r
      g.apply(r + 4 * b, gr);
      for (int c = 0; c < 4; ++c) {
        EXPECT_NEAR(vg.grad()[4 * b + c], -2.0f / 8 * r[4 * b + c], 1e-6) << stop;
        EXPECT_NEAR(v.grad()[4 * b + c], stop ? 0.0f : 2.0f / 8 * gr[c], 1e-6) << stop;
      }
    }
  }
}

// TrainConfig::equivreg_stop_grad reaches the trainer: the same first loss (the forward pass is
// the same) with another gradient, and other weights a few steps on.
TEST(EquivReg, StopGradTrainsOtherWeightsFromTheSameLoss) {
  fm::DemoDataset ds = bimodal_dataset(400, -1, 1, 3);
  fm::TrainConfig c = toy_config(fm::Method::kEquivReg);
  c.width = 16;
  fm::TrainConfig s = c;
  s.equivreg_stop_grad = true;
  fm::Trainer a(c, ds), b(s, ds), a2(c, ds);
  EXPECT_EQ(a.step(), b.step());
  a2.step();
  EXPECT_EQ(a.last_eq_loss(), b.last_eq_loss());
  ASSERT_GT(a.last_eq_loss(), 0);
  EXPECT_NE(a.last_grad_norm(), b.last_grad_norm());
  EXPECT_EQ(a.last_grad_norm(), a2.last_grad_norm());
  for (int i = 0; i < 3; ++i) a.step(), b.step(), a2.step();
  EXPECT_NE(a.parameter_hash(), b.parameter_hash());
  EXPECT_EQ(a.parameter_hash(), a2.parameter_hash()) << "the same config trains the same weights";
}

// A run resumed after its last step (killed while it was being evaluated, say) has nothing to
// train and reports the loss and validation loss it logged, not zeros.
TEST(Trainer, ResumeAfterTheLastStepReportsTheLoggedLosses) {
  fm::DemoDataset ds = bimodal_dataset(400, -1, 1, 3);
  fm::TrainConfig c = toy_config(fm::Method::kBaseline);
  c.steps = 30;
  c.width = 16;
  c.log_every = 10;
  c.val_fraction = 0.2;
  fm::TrainOptions quiet;
  quiet.progress = false;
  const std::string dir = temp_dir("run_done");
  const fm::TrainResult first = fm::train(c, ds, dir, quiet);
  ASSERT_GT(first.final_loss, 0);
  ASSERT_GE(first.val_loss, 0);
  const fm::TrainResult again = fm::train(c, ds, dir, quiet);
  EXPECT_EQ(again.steps, 30);
  EXPECT_EQ(again.final_loss, first.final_loss);
  EXPECT_EQ(again.val_loss, first.val_loss);
  std::filesystem::remove_all(dir);
}

TEST(Trainer, NonFiniteLossStopsNamingTheStep) {
  fm::DemoDataset ds = bimodal_dataset(200, -1, 1, 4);
  fm::TrainConfig c = toy_config(fm::Method::kBaseline);
  c.width = 16;
  c.lr = 1e30;
  c.warmup_steps = 0;
  c.grad_clip = 0;
  c.steps = 20;
  fm::Trainer t(c, ds);
  try {
    for (int i = 0; i < 20; ++i) t.step();
    FAIL() << "a learning rate of 1e30 did not diverge";
  } catch (const std::runtime_error& e) {
    std::string msg = e.what();
    EXPECT_NE(msg.find("at step "), std::string::npos) << msg;
    EXPECT_NE(msg.find("diverged"), std::string::npos) << msg;
  }
}

// The paper's claims in miniature, part 1: all four methods trained on both halves cover both
// modes in equal proportion and match the target; equivnet samples equivariantly.
// Bounds: two independent target samples of 400 points have sliced W1 of about 0.03; the trained
// policies (2500 steps) reach 0.135-0.145 (their modes are wider than the data's; 10000 steps
// bring symaug and equivnet to 0.06, see docs/flowmatch.md). A policy that merges the two modes
// into their mean is at about 0.32 (the modes are 0.5 away, times the mean |cos| = 2/pi over the
// 16 directions), one that puts its samples on the wrong side at about 1.3: 0.2 rejects both.
constexpr double kSwBound = 0.2, kFracTol = 0.10;

TEST(Toy, MethodsCoverBothModes) {
  const fm::DemoDataset full = bimodal_dataset(4000, 0.2, 1, 10, true);
  for (fm::Method m :
       {fm::Method::kBaseline, fm::Method::kSymAug, fm::Method::kEquivReg, fm::Method::kEquivNet}) {
    auto model = train_toy(m, full);
    fm::Policy p(model);
    ToyScore a = score(p, 0.2, 1), b = score(p, -1, -0.2);
    ToyScore s{0.5 * (a.sw + b.sw), 0.5 * (a.upper_frac + b.upper_frac),
               std::max(a.worst_frac_err, b.worst_frac_err), 0.5 * (a.off_mode + b.off_mode)};
    double eqerr = sampler_equivariance_error(p);
    std::printf(
        "[toy full] %-9s sliced-W1 %.4f  upper-mode fraction %.3f (worst |f-0.5| %.3f)  "
        "off-mode %.3f  sampler equivariance error %.2e\n",
        fm::method_name(m), s.sw, s.upper_frac, s.worst_frac_err, s.off_mode, eqerr);
    EXPECT_LT(s.sw, kSwBound) << fm::method_name(m);
    EXPECT_LT(std::abs(s.upper_frac - 0.5), kFracTol) << fm::method_name(m);
    if (m == fm::Method::kEquivNet) {
      EXPECT_LT(eqerr, 1e-5);
    }
    if (m == fm::Method::kBaseline) {
      EXPECT_GT(eqerr, 1e-3);  // the check can see a broken one
    }
  }
}

// Part 2: trained on x1 > 0 only, symaug, equivreg and equivnet transfer to x1 < 0, the baseline
// does not (equivreg reaches the mirrored half through its consistency term, evaluated at the
// mirrored training points; at 600 steps it was still at 0.24 there, at 2500 at 0.14).
TEST(Toy, SymmetricMethodsTransferToTheMirroredHalf) {
  const fm::DemoDataset half = bimodal_dataset(4000, 0.2, 1, 11);
  for (fm::Method m :
       {fm::Method::kBaseline, fm::Method::kSymAug, fm::Method::kEquivNet, fm::Method::kEquivReg}) {
    auto model = train_toy(m, half);
    fm::Policy p(model);
    ToyScore seen = score(p, 0.2, 1), mirrored = score(p, -1, -0.2);
    std::printf(
        "[toy half] %-9s seen half: sliced-W1 %.4f fraction %.3f | mirrored half: "
        "sliced-W1 %.4f fraction %.3f off-mode %.3f\n",
        fm::method_name(m), seen.sw, seen.upper_frac, mirrored.sw, mirrored.upper_frac,
        mirrored.off_mode);
    EXPECT_LT(seen.sw, kSwBound) << fm::method_name(m);
    if (m == fm::Method::kBaseline) {
      EXPECT_GT(mirrored.sw, 0.8) << "baseline transferred to the unseen half";
      EXPECT_GT(mirrored.off_mode, 0.5) << "baseline transferred to the unseen half";
    } else {
      EXPECT_LT(mirrored.sw, kSwBound) << fm::method_name(m);
      EXPECT_LT(std::abs(mirrored.upper_frac - 0.5), kFracTol) << fm::method_name(m);
    }
  }
}

TEST(Policy, RecedingHorizonAndRunFolderOnToyReach) {
  // Collect the toy reaching task in e, train briefly, evaluate in e with 1 and 2 threads.
  fm::ToyReachEnv env;
  fm::CollectOptions co;
  co.episodes = 40;
  fm::DemoDataset demos = fm::collect(env, fm::make_toy_expert, co);
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = fm::Method::kSymAug;
  c.pred_horizon = 8;
  c.action_horizon = 4;
  c.steps = 300;
  std::string dir = temp_dir("reach");
  fm::TrainOptions quiet;
  quiet.progress = false;
  fm::train(c, demos, dir, quiet);
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(dir) / "config.json"));
  fm::EvalOptions eo;
  eo.episodes = 6;
  eo.threads = 1;
  fm::EvalResult r1 = fm::evaluate(dir, eo);
  eo.threads = 2;
  fm::EvalResult r2 = fm::evaluate(dir, eo);
  EXPECT_EQ(r1.success, r2.success);
  EXPECT_EQ(r1.steps, r2.steps);
  EXPECT_EQ(r1.score, r2.score);
  // The score is the best reward of the episode; toy_reach's reward is minus the distance to the
  // goal and success is a distance below 0.05, so a successful episode scores in (-0.05, 0) and
  // a failed one at most -0.05.
  ASSERT_EQ(r1.score.size(), size_t(eo.episodes));
  double sum = 0;
  for (int i = 0; i < eo.episodes; ++i) {
    EXPECT_LT(r1.score[i], 0.0) << "episode " << i;
    if (r1.success[i]) {
      EXPECT_GT(r1.score[i], -0.05) << "episode " << i;
    } else {
      EXPECT_LE(r1.score[i], -0.05) << "episode " << i;
    }
    sum += r1.score[i];
  }
  EXPECT_DOUBLE_EQ(r1.mean_score, sum / eo.episodes);
  std::printf("[toy_reach smoke symaug] success e %.2f, score %.3f\n", r1.success_rate,
              r1.mean_score);

  // Receding horizon (T_p = 8, T_a = 4), two environments: at t = 0 a chunk is sampled from the
  // padded history, and t = 0..3 play its first T_a actions, whatever the observations do
  // meanwhile; at t = 4 the next chunk is sampled from the then current history.
  const int d_act = 2, n_env = 2;
  auto rollout = [&](bool move) {
    fm::Policy p = fm::Policy::load(dir);
    p.reset(n_env, 3);
    double obs[8] = {0.0, 0.0, 0.5, 0.5, 0.0, 0.0, -0.5, 0.5};
    std::vector<std::vector<double>> acts;
    for (int t = 0; t < 5; ++t) {
      std::vector<double> a(n_env * d_act);
      p.act(obs, a.data());
      acts.push_back(a);
      if (move) obs[0] += 0.05, obs[5] -= 0.05;  // both environments' observations change
    }
    return acts;
  };
  const auto moving = rollout(true), still = rollout(false);
  // The chunk of t = 0, sampled directly: history = the first observation twice (H = 2), noise
  // = each environment's first draw.
  fm::Policy r = fm::Policy::load(dir);
  ASSERT_EQ(r.model().config.obs_horizon, 2);
  ASSERT_EQ(r.obs_dim(), 4);
  ASSERT_EQ(r.act_dim(), d_act);
  r.reset(n_env, 3);
  const float o0[8] = {0.0f, 0.0f, 0.5f, 0.5f, 0.0f, 0.0f, -0.5f, 0.5f};
  std::vector<float> hist, a0(n_env * 8 * d_act), chunk(n_env * 8 * d_act);
  for (int b = 0; b < n_env; ++b)
    for (int h = 0; h < 2; ++h) hist.insert(hist.end(), o0 + 4 * b, o0 + 4 * b + 4);
  for (int b = 0; b < n_env; ++b) r.draw_noise(b, &a0[b * 8 * d_act]);
  r.sample(hist.data(), a0.data(), chunk.data(), n_env);
  for (int t = 0; t < 4; ++t)
    for (int b = 0; b < n_env; ++b)
      for (int i = 0; i < d_act; ++i) {
        const double queued = double(chunk[(b * 8 + t) * d_act + i]);
        EXPECT_EQ(moving[t][b * d_act + i], queued) << "t " << t << " env " << b << " dim " << i;
        EXPECT_EQ(still[t][b * d_act + i], queued) << "t " << t << " env " << b << " dim " << i;
      }
  // The queue held the chunk's actions in order, not one action repeated.
  EXPECT_NE(moving[1], moving[0]);
  EXPECT_NE(moving[3], moving[2]);
  // t = 4 starts a new chunk: it sees the moved observations (so differs from the still run),
  // and it is not the old chunk's action 4 (T_a = 4 actions queued, not T_p = 8).
  for (int b = 0; b < n_env; ++b) {
    auto env_action = [&](const std::vector<double>& a) {
      return std::vector<double>(a.begin() + b * d_act, a.begin() + (b + 1) * d_act);
    };
    const std::vector<double> old_chunk_next(chunk.begin() + (b * 8 + 4) * d_act,
                                             chunk.begin() + (b * 8 + 5) * d_act);
    EXPECT_NE(env_action(moving[4]), env_action(still[4])) << "env " << b;
    EXPECT_NE(env_action(moving[4]), old_chunk_next) << "env " << b;
    EXPECT_NE(env_action(still[4]), old_chunk_next) << "env " << b;
  }
}

// The EMLP velocity of equivnet (equivariance/layers.h): with random weights, mirrored inputs and
// noise give the mirrored chunk up to float rounding of its change of basis; a plain MLP does not.
TEST(Sampler, EmlpEquivnetSamplesEquivariantly) {
  for (const char* arch : {"emlp", "mlp"}) {
    fm::TrainConfig c = toy_config(fm::Method::kEquivNet);
    if (std::string(arch) == "mlp") c.method = fm::Method::kBaseline;
    c.equivnet_arch = "emlp";
    auto m = std::make_shared<fm::PolicyModel>();
    m->config = c;
    m->obs_names = {"x1", "x2"};
    m->act_names = {"a1", "a2"};
    m->obs_reflection = {{0, 1}, {-1, 1}};
    m->act_reflection = {{0, 1}, {-1, 1}};
    m->obs_norm = fm::Normalizer::identity(2);
    m->act_norm = fm::Normalizer::identity(2);
    m->build_field();
    fm::Policy p(m);
    double err = sampler_equivariance_error(p);
    std::printf("[untrained %s] sampler equivariance error %.2e\n", arch, err);
    if (std::string(arch) == "emlp")
      EXPECT_LT(err, 1e-5);
    else
      EXPECT_GT(err, 1e-4);
  }
}
