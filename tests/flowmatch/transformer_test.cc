// Tests of the transformer velocity fields (TrainConfig::arch == "transformer"): float gradient
// checks of the plain and the equivariant field, exact equivariance of the equivariant one (and
// of the C2 average) against a plain one that is not, learning the toy reaching task, the
// mirrored-noise property of the equivnet sampler, and the checkpoint round trip.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "flowmatch/collect.h"
#include "flowmatch/evaluate.h"
#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"
#include "flowmatch/velocity.h"
#include "tests/support/scratch.h"

namespace fm = symflow::fm;
namespace ad = symflow::ad;
namespace eq = symflow::eq;
namespace nn = symflow::nn;

namespace {

// The tests run on one thread: their networks are too small for a second one to pay,
// and OpenMP barriers on a machine loaded by other jobs can cost more than the work.
struct OneThread {
  int saved = omp_get_max_threads();
  OneThread() { omp_set_num_threads(1); }
  ~OneThread() { omp_set_num_threads(saved); }
};

// A run folder in this process's own scratch folder (unique per run), not yet existing.
std::string temp_dir(const std::string& name) {
  const std::string p = symflow::test::scratch_path(name);
  std::filesystem::remove_all(p);
  return p;
}

// A non-trivial reflection of one step: d_obs = 4 (two swapped pairs, the lateral entry negated
// on both sides), d_act = 4 (a swapped pair, one negated entry, one fixed entry). Both are
// involutions.
const eq::SignedPerm kObs1{{2, 3, 0, 1}, {-1, 1, -1, 1}};
const eq::SignedPerm kAct1{{1, 0, 2, 3}, {1, 1, -1, 1}};
constexpr int kH = 2, kTp = 3, kDObs = 4, kDAct = 4;
constexpr int kObsSize = kH * kDObs, kChunk = kTp * kDAct;

fm::TrainConfig small_config(fm::Method m, const std::string& equivnet_arch = "average") {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.equivnet_arch = equivnet_arch;
  c.arch = "transformer";
  c.obs_horizon = kH;
  c.pred_horizon = kTp;
  c.action_horizon = 1;
  c.tf_width = 16;
  c.heads = 2;
  c.tf_layers = 2;
  c.time_dim = 8;
  c.time_scale = 10;
  return c;
}

std::unique_ptr<fm::VelocityField> build(const fm::TrainConfig& c, uint64_t seed) {
  nn::Rng rng(seed);
  auto f = fm::make_velocity_field(c, kObsSize, kChunk, fm::tile_signed_perm(kObs1, kH),
                                   fm::tile_signed_perm(kAct1, kTp), rng);
  f->parameters();  // full parameter names
  return f;
}

struct Inputs {
  int B = 0;
  std::vector<float> obs, a, k;
};

Inputs random_inputs(int B, uint64_t seed) {
  Inputs in;
  in.B = B;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0, 1);
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < B * kObsSize; ++i) in.obs.push_back(g(rng));
  for (int i = 0; i < B * kChunk; ++i) in.a.push_back(g(rng));
  for (int i = 0; i < B; ++i) in.k.push_back(u(rng));
  return in;
}

// g applied to every row of x (rows of p.size()).
std::vector<float> reflect(const std::vector<float>& x, const eq::SignedPerm& p) {
  std::vector<float> y(x.size());
  for (size_t r = 0; r < x.size() / size_t(p.size()); ++r)
    p.apply(&x[r * p.size()], &y[r * p.size()]);
  return y;
}

std::vector<float> run(fm::VelocityField& f, const Inputs& in) {
  ad::Tape<float> tape;
  ad::Var<float> v =
      f.forward(tape.input(in.obs.data(), {in.B, kObsSize}),
                tape.input(in.a.data(), {in.B, kChunk}), tape.input(in.k.data(), {in.B}));
  EXPECT_EQ(v.shape().rank, 2);
  EXPECT_EQ(v.shape()[0], in.B);
  EXPECT_EQ(v.shape()[1], kChunk);
  return std::vector<float>(v.value(), v.value() + v.shape().numel());
}

// max |g v(a, x, k) - v(g a, g x, k)| and max |v| over a random batch.
std::pair<double, double> equivariance_error(fm::VelocityField& f, uint64_t seed) {
  Inputs in = random_inputs(16, seed), gin = in;
  gin.obs = reflect(in.obs, fm::tile_signed_perm(kObs1, kH));
  gin.a = reflect(in.a, fm::tile_signed_perm(kAct1, kTp));
  std::vector<float> v = run(f, in), gv = reflect(v, fm::tile_signed_perm(kAct1, kTp));
  std::vector<float> vg = run(f, gin);
  double err = 0, mag = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    err = std::max(err, double(std::abs(gv[i] - vg[i])));
    mag = std::max(mag, double(std::abs(v[i])));
  }
  return {err, mag};
}

// Central differences of L = sum(w . v) (accumulated in double from the float outputs) against
// the tape's gradient, for the first, last and two random entries of every parameter. Returns
// the number of entries checked; fails the test on a mismatch or on a parameter whose gradient
// is zero (except the attention key bias, whose gradient is zero by construction: softmax is
// invariant to adding q . b_k to every score of a row).
int float_gradcheck(fm::VelocityField& f, const std::string& what) {
  const Inputs in = random_inputs(3, 21);
  std::vector<float> w(size_t(in.B) * kChunk);
  std::mt19937_64 rng(22);
  std::normal_distribution<float> g(0, 1);
  for (float& x : w) x = g(rng);
  auto params = f.parameters();
  ad::Tape<float> tape;
  auto loss = [&]() {
    tape.clear();
    ad::Var<float> v =
        f.forward(tape.input(in.obs.data(), {in.B, kObsSize}),
                  tape.input(in.a.data(), {in.B, kChunk}), tape.input(in.k.data(), {in.B}));
    double L = 0;
    for (size_t i = 0; i < w.size(); ++i) L += double(w[i]) * double(v.value()[i]);
    return std::make_pair(L, v);
  };
  for (auto* p : params) p->zero_grad();
  {
    auto [L, v] = loss();
    (void)L;
    tape.backward(v, w.data());
  }
  int checked = 0;
  for (auto* p : params) {
    const int64_t n = p->value.numel();
    double gmax = 0;
    for (int64_t j = 0; j < n; ++j) gmax = std::max(gmax, double(std::abs(p->grad[j])));
    const bool key_bias =
        p->name.find("wk.") != std::string::npos && p->name.find("bias") != std::string::npos;
    if (key_bias)
      EXPECT_LT(gmax, 1e-6) << what << ": " << p->name;
    else
      EXPECT_GT(gmax, 1e-6) << what << ": " << p->name << " has a zero gradient";
    std::vector<int64_t> idx = {0, n - 1, int64_t(rng() % uint64_t(n)),
                                int64_t(rng() % uint64_t(n))};
    for (int64_t j : idx) {
      const float x0 = p->value[j];
      const float h = 3e-3f * std::max(1.0f, std::abs(x0));
      p->value[j] = x0 + h;
      const double lp = loss().first;
      p->value[j] = x0 - h;
      const double lm = loss().first;
      p->value[j] = x0;
      const double num = (lp - lm) / (double(x0 + h) - double(x0 - h));
      const double ana = p->grad[j];
      EXPECT_NEAR(ana, num, 2e-3 + 2e-2 * std::abs(num))
          << what << ": " << p->name << "[" << j << "]";
      ++checked;
    }
  }
  return checked;
}

}  // namespace

TEST(TransformerVelocity, FloatGradcheckPlain) {
  OneThread one;
  auto f = build(small_config(fm::Method::kBaseline), 1);
  EXPECT_GT(float_gradcheck(*f, "transformer"), 40);
}

TEST(TransformerVelocity, FloatGradcheckEquivariant) {
  OneThread one;
  auto f = build(small_config(fm::Method::kEquivNet, "etransformer"), 2);
  EXPECT_GT(float_gradcheck(*f, "etransformer"), 40);
}

// v(g a, g x, k) == g v(a, x, k) for the equivariant transformer and the C2 average of the plain
// one, with either output parametrisation; the plain one is not equivariant.
TEST(TransformerVelocity, EquivariantFieldsAreEquivariantPlainIsNot) {
  OneThread one;
  for (const char* output : {"velocity", "clean"}) {
    fm::TrainConfig ce = small_config(fm::Method::kEquivNet, "etransformer");
    fm::TrainConfig ca = small_config(fm::Method::kEquivNet, "average");
    fm::TrainConfig cp = small_config(fm::Method::kBaseline);
    ce.output = ca.output = cp.output = output;
    auto fe = build(ce, 3), fa = build(ca, 3), fp = build(cp, 3);
    auto [ee, me] = equivariance_error(*fe, 31);
    auto [ea, ma] = equivariance_error(*fa, 31);
    auto [ep, mp] = equivariance_error(*fp, 31);
    std::printf("[%s] equivariance error: etransformer %.2e (|v| %.2f), average %.2e, plain %.2e\n",
                output, ee, me, ea, ep);
    EXPECT_GT(me, 0.1) << output;  // not vacuous: the outputs are not all zero
    EXPECT_LT(ee, 1e-5) << output;
    EXPECT_LT(ea, 1e-6) << output;
    EXPECT_GT(ep, 1e-2) << output;
  }
}

// output = "clean" means v = (f - a) / max(1 - k, 0.05) for the same network f (same seed, same
// weights) as output = "velocity", for every field a config can build.
TEST(VelocityOutput, EveryFieldHonoursTheCleanOutput) {
  OneThread one;
  std::vector<fm::TrainConfig> configs = {small_config(fm::Method::kBaseline)};
  configs.back().arch = "mlp";
  configs.push_back(small_config(fm::Method::kBaseline));
  configs.push_back(small_config(fm::Method::kEquivNet, "emlp"));
  configs.back().arch = "mlp";
  configs.push_back(small_config(fm::Method::kEquivNet, "etransformer"));
  const Inputs in = random_inputs(8, 41);
  for (fm::TrainConfig c : configs) {
    const std::string name = c.arch + "/" + fm::method_name(c.method) + "/" + c.equivnet_arch;
    c.output = "velocity";
    c.validate();
    auto fv = build(c, 5);
    c.output = "clean";
    auto fc = build(c, 5);
    const std::vector<float> v = run(*fv, in), vc = run(*fc, in);
    double err = 0, mag = 0;
    for (int i = 0; i < in.B; ++i)
      for (int j = 0; j < kChunk; ++j) {
        const size_t ij = size_t(i) * kChunk + j;
        const double want = (v[ij] - in.a[ij]) / std::max(1.0 - in.k[i], 0.05);
        err = std::max(err, std::abs(vc[ij] - want) / (1 + std::abs(want)));
        mag = std::max(mag, std::abs(want));
      }
    EXPECT_GT(mag, 0.1) << name;
    EXPECT_LT(err, 1e-5) << name;
  }
}

TEST(TransformerVelocity, ConfigChecksNameTheField) {
  auto expect_bad = [](fm::TrainConfig c, const std::string& field) {
    try {
      c.validate();
      ADD_FAILURE() << "accepted a bad " << field;
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  fm::TrainConfig c = small_config(fm::Method::kBaseline);
  c.tf_width = 15;  // not a multiple of heads = 2
  expect_bad(c, "tf_width");
  c = small_config(fm::Method::kEquivNet, "etransformer");
  c.tf_width = 12;  // hidden regular^6 does not split over 4 heads
  c.heads = 4;
  expect_bad(c, "tf_width");
  c = small_config(fm::Method::kEquivNet, "emlp");
  expect_bad(c, "equivnet_arch");
  c = small_config(fm::Method::kEquivNet, "etransformer");
  c.arch = "mlp";
  expect_bad(c, "equivnet_arch");
  // The JSON form carries the transformer's sizes, and an MLP config does not grow new fields.
  fm::TrainConfig t = small_config(fm::Method::kBaseline);
  t.tf_layers = 3;
  fm::TrainConfig back = fm::train_config_from_json(fm::to_json(t));
  EXPECT_EQ(back.arch, "transformer");
  EXPECT_EQ(back.tf_layers, 3);
  EXPECT_EQ(back.tf_width, 16);
  EXPECT_FALSE(fm::to_json(fm::TrainConfig{}).contains("tf_width"));
}

namespace {

fm::DemoDataset reach_demos(fm::ConfigSet configs) {
  fm::ToyReachEnv env;
  fm::CollectOptions co;
  co.episodes = 40;
  co.configs = configs;
  return fm::collect(env, fm::make_toy_expert, co);
}

fm::TrainConfig reach_config(fm::Method m, const std::string& equivnet_arch) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.equivnet_arch = equivnet_arch;
  c.arch = "transformer";
  c.pred_horizon = 8;
  c.action_horizon = 4;
  c.tf_width = 32;
  c.heads = 4;
  c.tf_layers = 2;
  c.time_dim = 16;
  c.steps = 400;
  c.batch_size = 64;
  c.lr = 2e-3;
  c.warmup_steps = 20;
  c.val_fraction = 0;
  c.seed = 3;
  c.validate();
  return c;
}

// Mean |first sampled action - expert action| from the start states of unseen episodes in
// configuration `cfg`, in raw action units (the expert's own noise is 0.05 per component).
double first_action_error(fm::Policy& p, symflow::sims::MirrorSide cfg, int episodes) {
  fm::ToyReachEnv env;
  fm::ToyReachExpert expert;
  const int H = p.model().config.obs_horizon, Tp = p.model().config.pred_horizon;
  std::vector<float> hist(size_t(episodes) * H * 4), a0(size_t(episodes) * Tp * 2),
      chunk(a0.size());
  std::vector<double> want(size_t(episodes) * 2);
  std::mt19937_64 rng(77);
  std::normal_distribution<float> g(0, 1);
  for (int e = 0; e < episodes; ++e) {
    env.reset(uint64_t(1000 + e), cfg);
    double o[4];
    env.observe(o);
    for (int t = 0; t < H; ++t)
      for (int i = 0; i < 4; ++i) hist[(size_t(e) * H + t) * 4 + i] = float(o[i]);
    expert.reset(env, 5);
    expert.act(env, &want[size_t(e) * 2]);
    for (int i = 0; i < Tp * 2; ++i) a0[size_t(e) * Tp * 2 + i] = g(rng);
  }
  p.sample(hist.data(), a0.data(), chunk.data(), episodes);
  double err = 0;
  for (int e = 0; e < episodes; ++e)
    for (int i = 0; i < 2; ++i)
      err += std::abs(chunk[size_t(e) * Tp * 2 + i] - want[size_t(e) * 2 + i]) / (2.0 * episodes);
  return err;
}

}  // namespace

// Short runs on toy_reach with demonstrations from `e` only: the loss of both transformer fields
// falls well below its start and the sampled first action points where the expert's does in
// `e`; in the mirrored configuration g_r only the equivariant one does (the paper's zero-shot
// transfer), the plain one heads the wrong way.
TEST(TransformerVelocity, LearnsToyReachAndEtransformerTransfers) {
  OneThread one;
  const fm::DemoDataset demos = reach_demos(fm::ConfigSet::kE);
  struct Case {
    fm::Method method;
    const char* arch;
  };
  std::vector<Case> cases = {{fm::Method::kBaseline, "average"}};
  cases.push_back({fm::Method::kEquivNet, "etransformer"});
  for (const Case& k : cases) {
    fm::Trainer t(reach_config(k.method, k.arch), demos);
    fm::Policy untrained(t.ema_model());
    const double err0 = first_action_error(untrained, symflow::sims::MirrorSide::kE, 40);
    auto t0 = std::chrono::steady_clock::now();
    double first = 0, last = 0;
    const int64_t steps = t.model().config.steps;
    for (int64_t s = 0; s < steps; ++s) {
      const double l = t.step();
      if (s < 10) first += l / 10;
      if (s >= steps - 50) last += l / 50;
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fm::Policy p(t.ema_model());
    const double err_e = first_action_error(p, symflow::sims::MirrorSide::kE, 40);
    const double err_g = first_action_error(p, symflow::sims::MirrorSide::kGr, 40);
    const bool eqv = k.method == fm::Method::kEquivNet;
    const char* name = eqv ? "etransformer equivnet" : "transformer baseline";
    std::printf(
        "[toy_reach, e demos, %s] %lld steps, %.2f ms/step, loss %.4f -> %.4f, first-action "
        "error e %.3f g_r %.3f (untrained e %.3f)\n",
        name, static_cast<long long>(steps), 1e3 * sec / double(steps), first, last, err_e, err_g,
        err0);
    EXPECT_LT(last, 0.3 * first) << name;
    EXPECT_LT(err_e, 0.25) << name;
    EXPECT_GT(err0, 0.4) << name;  // the bound can fail: an untrained field is far off
    if (eqv)
      EXPECT_LT(err_g, 0.25) << name;
    else
      EXPECT_GT(err_g, 0.4) << name << " transferred to g_r without the symmetry";
  }
}

// The equivnet sampler with the equivariant transformer: noise g a0 with the mirrored history
// gives g times the chunk (untrained random weights, identity normalisers so that raw and
// normalised units agree); the plain transformer does not.
TEST(TransformerVelocity, EtransformerEquivnetSamplesMirroredNoise) {
  OneThread one;
  for (bool equivariant : {true, false}) {
    auto m = std::make_shared<fm::PolicyModel>();
    m->config = equivariant ? small_config(fm::Method::kEquivNet, "etransformer")
                            : small_config(fm::Method::kBaseline);
    m->config.integration_steps = 4;
    for (int i = 0; i < kDObs; ++i) m->obs_names.push_back("o" + std::to_string(i));
    for (int i = 0; i < kDAct; ++i) m->act_names.push_back("a" + std::to_string(i));
    m->obs_reflection = kObs1;
    m->act_reflection = kAct1;
    m->obs_norm = fm::Normalizer::identity(kDObs);
    m->act_norm = fm::Normalizer::identity(kDAct);
    m->build_field();
    fm::Policy p(m);
    const int B = 16;
    Inputs in = random_inputs(B, 41);
    std::vector<float> gobs = reflect(in.obs, kObs1), ga0 = reflect(in.a, kAct1);
    std::vector<float> c(in.a.size()), gc(in.a.size());
    p.sample(in.obs.data(), in.a.data(), c.data(), B);
    p.sample(gobs.data(), ga0.data(), gc.data(), B);
    std::vector<float> g_c = reflect(c, kAct1);
    double err = 0, moved = 0;
    for (size_t i = 0; i < c.size(); ++i) {
      err = std::max(err, double(std::abs(g_c[i] - gc[i])));
      moved = std::max(moved, double(std::abs(c[i] - in.a[i])));
    }
    std::printf("[untrained %s] sampler equivariance error %.2e (chunk moved %.2f from a0)\n",
                equivariant ? "etransformer" : "transformer", err, moved);
    EXPECT_GT(moved, 0.05);  // the sampler really integrated a non-zero field
    if (equivariant)
      EXPECT_LT(err, 1e-5);
    else
      EXPECT_GT(err, 1e-3);
  }
}

// Train briefly, save, Policy::load: the loaded network is the trained one (bit-identical
// samples), and not a freshly initialised one.
TEST(TransformerVelocity, CheckpointRoundTrip) {
  OneThread one;
  const fm::DemoDataset demos = reach_demos(fm::ConfigSet::kBoth);
  for (const char* arch : {"average", "etransformer"}) {
    fm::TrainConfig c = reach_config(fm::Method::kEquivNet, arch);
    c.steps = 30;
    c.batch_size = 16;
    fm::Trainer t(c, demos);
    for (int i = 0; i < 30; ++i) t.step();
    const std::string dir = temp_dir(std::string("roundtrip_") + arch);
    std::filesystem::create_directories(dir);
    t.save(dir);
    fm::Policy trained(t.ema_model()), loaded = fm::Policy::load(dir);
    const fm::PolicyModel& fresh_model = t.model();  // same config, weights from config.seed
    auto fresh = std::make_shared<fm::PolicyModel>();
    fresh->config = c;
    fresh->task = fresh_model.task;
    fresh->variant = fresh_model.variant;
    fresh->obs_names = fresh_model.obs_names;
    fresh->act_names = fresh_model.act_names;
    fresh->obs_reflection = fresh_model.obs_reflection;
    fresh->act_reflection = fresh_model.act_reflection;
    fresh->obs_norm = fresh_model.obs_norm;
    fresh->act_norm = fresh_model.act_norm;
    fresh->build_field();
    fm::Policy init(fresh);
    const int B = 4, H = c.obs_horizon, Tp = c.pred_horizon;
    std::vector<float> hist(size_t(B) * H * 4), a0(size_t(B) * Tp * 2);
    std::mt19937_64 rng(8);
    std::normal_distribution<float> g(0, 1);
    for (float& x : hist) x = 0.5f * g(rng);
    for (float& x : a0) x = g(rng);
    std::vector<float> ct(a0.size()), cl(a0.size()), ci(a0.size());
    trained.sample(hist.data(), a0.data(), ct.data(), B);
    loaded.sample(hist.data(), a0.data(), cl.data(), B);
    init.sample(hist.data(), a0.data(), ci.data(), B);
    double diff_init = 0;
    for (size_t i = 0; i < ct.size(); ++i) {
      ASSERT_EQ(ct[i], cl[i]) << arch << " entry " << i;
      diff_init = std::max(diff_init, double(std::abs(ct[i] - ci[i])));
    }
    EXPECT_GT(diff_init, 1e-4) << arch << ": the trained weights equal the initial ones";
    std::filesystem::remove_all(dir);
  }
}
