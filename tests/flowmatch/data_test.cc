// Tests of the demonstration data path: HDF5 round trip and validation, collection on the toy
// task, representation-consistent normalisation, window padding and the episode split.
#include <gtest/gtest.h>
#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "flowmatch/collect.h"
#include "flowmatch/dataset.h"
#include "flowmatch/normalizer.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/windows.h"
#include "sims/env.h"
#include "tests/support/scratch.h"

namespace fm = symflow::fm;
namespace eq = symflow::eq;
using symflow::sims::MirrorSide;

namespace {

// A file name in this process's own scratch folder (unique per run).
std::string temp_path(const std::string& name) { return symflow::test::scratch_path(name); }

fm::DemoDataset small_dataset() {
  fm::DemoDataset ds;
  ds.task = "unit";
  ds.variant = "default";
  ds.obs_names = {"a", "b", "c"};
  ds.act_names = {"l", "r"};
  ds.obs_reflection = {{1, 0, 2}, {1, 1, -1}};
  ds.act_reflection = {{1, 0}, {1, 1}};
  for (int i = 0; i < 3; ++i) {
    fm::Episode e;
    e.length = 4 + i;
    e.seed = 1000 + i;
    e.config = i % 2 ? MirrorSide::kGr : MirrorSide::kE;
    e.success = i != 1;
    for (int t = 0; t < e.length; ++t) {
      for (int d = 0; d < 3; ++d) e.obs.push_back(float(100 * i + 10 * t + d));
      for (int d = 0; d < 2; ++d) e.actions.push_back(float(-(100 * i + 10 * t + d)) * 0.5f);
    }
    ds.episodes.push_back(e);
  }
  return ds;
}

void expect_same(const fm::DemoDataset& a, const fm::DemoDataset& b) {
  EXPECT_EQ(a.task, b.task);
  EXPECT_EQ(a.variant, b.variant);
  EXPECT_EQ(a.obs_names, b.obs_names);
  EXPECT_EQ(a.act_names, b.act_names);
  EXPECT_EQ(a.obs_reflection, b.obs_reflection);
  EXPECT_EQ(a.act_reflection, b.act_reflection);
  ASSERT_EQ(a.episodes.size(), b.episodes.size());
  for (size_t i = 0; i < a.episodes.size(); ++i) {
    EXPECT_EQ(a.episodes[i].length, b.episodes[i].length);
    EXPECT_EQ(a.episodes[i].obs, b.episodes[i].obs);
    EXPECT_EQ(a.episodes[i].actions, b.episodes[i].actions);
    EXPECT_EQ(a.episodes[i].seed, b.episodes[i].seed);
    EXPECT_EQ(a.episodes[i].config, b.episodes[i].config);
    EXPECT_EQ(a.episodes[i].success, b.episodes[i].success);
  }
}

// Opens `path` read-write and applies `edit` to it (to break one field).
template <class F>
void edit_file(const std::string& path, F edit) {
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  edit(f);
  H5Fclose(f);
}

std::string load_error(const std::string& path) {
  try {
    fm::load_dataset(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Dataset, RoundTripKeepsEveryField) {
  fm::DemoDataset ds = small_dataset();
  std::string path = temp_path("roundtrip.h5");
  fm::write_dataset(ds, path);
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  fm::DemoDataset back = fm::load_dataset(path);
  expect_same(ds, back);
  EXPECT_EQ(back.total_steps(), 4 + 5 + 6);
  EXPECT_NEAR(back.success_rate(), 2.0 / 3.0, 1e-12);
  std::filesystem::remove(path);
}

TEST(Dataset, LoaderNamesTheMissingOrMalformedField) {
  fm::DemoDataset ds = small_dataset();
  std::string path = temp_path("broken.h5");

  fm::write_dataset(ds, path);
  edit_file(path, [](hid_t f) { H5Adelete(f, "act_sign"); });
  std::string msg = load_error(path);
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("act_sign"), std::string::npos) << msg;
  EXPECT_NE(msg.find("missing"), std::string::npos) << msg;

  fm::write_dataset(ds, path);
  edit_file(path, [](hid_t f) { H5Ldelete(f, "/data/demo_1/actions", H5P_DEFAULT); });
  msg = load_error(path);
  EXPECT_NE(msg.find("/data/demo_1/actions"), std::string::npos) << msg;

  // A dataset of the wrong width.
  fm::write_dataset(ds, path);
  edit_file(path, [](hid_t f) {
    H5Ldelete(f, "/data/demo_2/obs", H5P_DEFAULT);
    hsize_t dims[2] = {6, 2};
    hid_t s = H5Screate_simple(2, dims, nullptr);
    hid_t d =
        H5Dcreate2(f, "/data/demo_2/obs", H5T_IEEE_F32LE, s, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<float> zeros(12, 0.0f);
    H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, zeros.data());
    H5Dclose(d);
    H5Sclose(s);
  });
  msg = load_error(path);
  EXPECT_NE(msg.find("/data/demo_2/obs"), std::string::npos) << msg;
  EXPECT_NE(msg.find("(6, 2)"), std::string::npos) << msg;

  // A sign that is not +-1.
  fm::write_dataset(ds, path);
  edit_file(path, [](hid_t f) {
    hid_t a = H5Aopen(f, "obs_sign", H5P_DEFAULT);
    int8_t bad[3] = {1, 3, -1};
    H5Awrite(a, H5T_NATIVE_INT8, bad);
    H5Aclose(a);
  });
  msg = load_error(path);
  EXPECT_NE(msg.find("obs_sign"), std::string::npos) << msg;

  EXPECT_NE(load_error(temp_path("does_not_exist.h5")).find("does not exist"), std::string::npos);
  std::filesystem::remove(path);
}

// Demonstrations built in memory get the finiteness test the file loader applies (one check
// function for both): validate() and write_dataset() refuse a NaN or Inf naming the episode, the
// field, the step and the dimension, and write no file.
TEST(Dataset, NonFiniteValuesAreRefusedInMemoryAndInFiles) {
  auto validate_error = [](const fm::DemoDataset& ds) -> std::string {
    try {
      ds.validate("demos");
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  fm::DemoDataset ds = small_dataset();
  EXPECT_EQ(validate_error(ds), "");
  ds.episodes[1].obs[2 * 3 + 1] = std::numeric_limits<float>::quiet_NaN();  // step 2, dim "b"
  std::string msg = validate_error(ds);
  EXPECT_NE(
      msg.find("demos: episode 1 (seed 1001, g_r) obs: element (2, 1 'b') is not finite (nan)"),
      std::string::npos)
      << msg;
  const std::string path = temp_path("non_finite.h5");
  EXPECT_THROW(fm::write_dataset(ds, path), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(path));
  for (const auto& f : std::filesystem::directory_iterator(symflow::test::scratch_dir()))
    EXPECT_EQ(f.path().filename().string().find("non_finite"), std::string::npos) << f.path();

  ds = small_dataset();
  ds.episodes[2].actions[5 * 2 + 0] = -std::numeric_limits<float>::infinity();  // step 5, "l"
  msg = validate_error(ds);
  EXPECT_NE(msg.find("episode 2 (seed 1002, e) actions: element (5, 0 'l') is not finite (inf)"),
            std::string::npos)
      << msg;

  // The same words from the loader, with the file and the HDF5 path.
  fm::write_dataset(small_dataset(), path);
  edit_file(path, [](hid_t f) {
    hid_t d = H5Dopen2(f, "/data/demo_0/actions", H5P_DEFAULT);
    std::vector<float> v(4 * 2, 0.0f);
    v[3 * 2 + 1] = std::numeric_limits<float>::quiet_NaN();
    H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    H5Dclose(d);
  });
  msg = load_error(path);
  EXPECT_NE(msg.find(path + ": /data/demo_0/actions: element (3, 1 'r') is not finite (nan)"),
            std::string::npos)
      << msg;
  std::filesystem::remove(path);
}

TEST(Collect, ToyExpertSucceedsAndIsIndependentOfThreads) {
  fm::ToyReachEnv env;
  fm::CollectOptions o;
  o.episodes = 12;
  o.seed = 7;
  o.configs = fm::ConfigSet::kBoth;
  o.threads = 1;
  fm::DemoDataset one = fm::collect(env, fm::make_toy_expert, o);
  o.threads = 2;
  fm::DemoDataset two = fm::collect(env, fm::make_toy_expert, o);
  expect_same(one, two);
  ASSERT_EQ(one.episodes.size(), 12u);
  EXPECT_GE(one.success_rate(), 0.9);
  for (int i = 0; i < 12; ++i) {
    EXPECT_EQ(one.episodes[i].seed, 7u + i);
    EXPECT_EQ(one.episodes[i].config, i % 2 ? MirrorSide::kGr : MirrorSide::kE);
    // e puts the goal right, g_r left.
    EXPECT_EQ(one.episodes[i].obs[2] > 0, i % 2 == 0);
  }
  std::string path = temp_path("toy.h5");
  fm::CollectResult r = fm::collect_demos(env, fm::make_toy_expert, o, path);
  EXPECT_EQ(r.episodes, 12);
  EXPECT_EQ(r.steps, one.total_steps());
  expect_same(fm::load_dataset(path), one);
  std::filesystem::remove(path);
}

TEST(Collect, MirroredEpisodeStartsInTheMirrorImage) {
  fm::ToyReachEnv a, b;
  a.reset(5, MirrorSide::kE);
  b.reset(5, MirrorSide::kGr);
  double oa[4], ob[4], ra[4];
  a.observe(oa);
  b.observe(ob);
  a.obs_reflection().apply(oa, ra);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(ra[i], ob[i]);
}

// DART noise: the env executes perturbed actions, the file records the expert's; the noise of
// a g_r episode is the reflection of its e twin's, so the twins stay mirror images (Push-T's
// feedback expert is deterministic, so any difference would be the noise's).
TEST(Collect, ActionNoiseIsRecordedCleanAndMirrored) {
  auto env = symflow::sims::make_env("pusht");
  const fm::ExpertFactory expert = [](const symflow::sims::Env& e) {
    return symflow::sims::make_expert(e);
  };
  fm::CollectOptions o;
  o.episodes = 1;
  o.seed = 4;
  o.threads = 1;
  const fm::DemoDataset clean = fm::collect(*env, expert, o);
  o.action_noise = 3.0;
  const fm::DemoDataset noisy = fm::collect(*env, expert, o);
  o.configs = fm::ConfigSet::kGr;
  const fm::DemoDataset mirrored = fm::collect(*env, expert, o);
  const auto& c = clean.episodes[0];
  const auto& n = noisy.episodes[0];
  const auto& m = mirrored.episodes[0];
  const int d_obs = env->obs_dim(), d_act = env->act_dim();
  // The same start and the same first (recorded, noise-free) action; then other states.
  for (int j = 0; j < d_obs; ++j) EXPECT_EQ(c.obs[j], n.obs[j]);
  for (int j = 0; j < d_act; ++j) EXPECT_EQ(c.actions[j], n.actions[j]);
  double moved = 0;
  for (int j = 0; j < 2; ++j)  // the agent, one step later
    moved = std::max(moved, double(std::abs(c.obs[d_obs + j] - n.obs[d_obs + j])));
  EXPECT_GT(moved, 0.01);
  // The g_r twin: the reflection of every observation and action of the e episode.
  const int horizon = std::min({n.length, m.length, 100});
  ASSERT_GT(horizon, 20);
  const eq::SignedPerm ro = env->obs_reflection(), ra = env->act_reflection();
  double worst = 0;
  for (int t = 0; t < horizon; ++t) {
    std::vector<double> x(n.obs.begin() + t * d_obs, n.obs.begin() + (t + 1) * d_obs), rx(d_obs);
    ro.apply(x.data(), rx.data());
    for (int j = 0; j < d_obs; ++j) worst = std::max(worst, std::abs(rx[j] - m.obs[t * d_obs + j]));
    std::vector<double> a(n.actions.begin() + t * d_act, n.actions.begin() + (t + 1) * d_act),
        rxa(d_act);
    ra.apply(a.data(), rxa.data());
    for (int j = 0; j < d_act; ++j)
      worst = std::max(worst, std::abs(rxa[j] - m.actions[t * d_act + j]));
  }
  EXPECT_LT(worst, 0.5);  // px; float rounding only (an unmirrored noise is off by pixels)
  // Threads do not change a noisy collection either.
  o.configs = fm::ConfigSet::kBoth;
  o.episodes = 4;
  const fm::DemoDataset one = fm::collect(*env, expert, o);
  o.threads = 2;
  expect_same(one, fm::collect(*env, expert, o));
  // A negative or non-finite level is refused.
  for (double bad : {-1.0, std::numeric_limits<double>::quiet_NaN()}) {
    o.action_noise = bad;
    EXPECT_THROW(fm::collect(*env, expert, o), std::invalid_argument);
  }
}

// Random signed permutations with cycles of length 1..3 and random signs, including cycles whose
// signs multiply to -1.
TEST(Normalizer, CommutesExactlyWithSignedPermutations) {
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (int trial = 0; trial < 20; ++trial) {
    const int d = 9;
    std::vector<int> order(d);
    for (int i = 0; i < d; ++i) order[i] = i;
    std::shuffle(order.begin(), order.end(), rng);
    eq::SignedPerm rho = eq::SignedPerm::identity(d);
    for (int i = 0; i < d; ++i) rho.perm[order[i]] = order[(i + 1) % d];  // one long cycle
    if (trial % 2) {                                                      // split into cycles of 3
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) rho.perm[order[3 * c + k]] = order[3 * c + (k + 1) % 3];
    }
    for (int i = 0; i < d; ++i) rho.sign[i] = (rng() % 2) ? 1 : -1;
    rho.validate("test");
    // Data with non-zero means and different spreads per dimension.
    const int n = 200;
    std::vector<float> x(n * d);
    for (int t = 0; t < n; ++t)
      for (int i = 0; i < d; ++i) x[t * d + i] = 3.0f * i + (1.0f + i) * g(rng);
    for (fm::NormStats kind : {fm::NormStats::kMinMax, fm::NormStats::kMeanStd}) {
      fm::Normalizer nz = fm::Normalizer::fit(x.data(), n, d, rho, kind, true);
      fm::Normalizer plain = fm::Normalizer::fit(x.data(), n, d, rho, kind, false);
      int plain_mismatch = 0;
      for (int t = 0; t < 50; ++t) {
        std::vector<float> v(d), rv(d), nv(d), nrv(d), rnv(d), back(d);
        for (int i = 0; i < d; ++i) v[i] = 10.0f * g(rng);
        rho.apply(v.data(), rv.data());
        nz.normalize(rv.data(), nrv.data());
        nz.normalize(v.data(), nv.data());
        rho.apply(nv.data(), rnv.data());
        for (int i = 0; i < d; ++i) ASSERT_EQ(nrv[i], rnv[i]) << "trial " << trial << " dim " << i;
        nz.unnormalize(nv.data(), back.data());
        for (int i = 0; i < d; ++i) EXPECT_NEAR(back[i], v[i], 1e-4f * (1 + std::abs(v[i])));
        plain.normalize(rv.data(), nrv.data());
        plain.normalize(v.data(), nv.data());
        rho.apply(nv.data(), rnv.data());
        for (int i = 0; i < d; ++i) plain_mismatch += nrv[i] != rnv[i];
      }
      // The unsymmetrised statistics do not commute: the test can tell them apart.
      EXPECT_GT(plain_mismatch, 0);
    }
  }
}

TEST(Normalizer, MinMaxMapsDataAndItsMirrorIntoUnitBox) {
  eq::SignedPerm rho{{1, 0, 2}, {1, 1, -1}};
  std::vector<float> x = {0, 5, 1, 2, 7, 3, 4, 6, 2};  // 3 rows
  fm::Normalizer nz = fm::Normalizer::fit(x.data(), 3, 3, rho, fm::NormStats::kMinMax);
  EXPECT_EQ(nz.offset()[2], 0.0f);          // a negated dimension is centred at 0
  EXPECT_EQ(nz.scale()[0], nz.scale()[1]);  // swapped dimensions share a scale
  EXPECT_EQ(nz.offset()[0], nz.offset()[1]);
  for (int t = 0; t < 3; ++t) {
    float y[3], rx[3];
    rho.apply(&x[3 * t], rx);
    const float* rows[2] = {&x[3 * t], rx};
    for (const float* v : rows) {
      nz.normalize(v, y);
      for (int i = 0; i < 3; ++i) EXPECT_LE(std::abs(y[i]), 1.0f + 1e-6f);
    }
  }
}

TEST(Windows, PadsWithFirstObservationAndLastAction) {
  fm::DemoDataset ds = small_dataset();
  fm::WindowSampler w(ds, {0, 2}, {2, 3});
  EXPECT_EQ(w.size(), 4 + 6);
  EXPECT_EQ(w.obs_size(), 6);
  EXPECT_EQ(w.chunk_size(), 6);
  std::vector<float> obs(6), act(6);
  w.get(0, obs.data(), act.data());  // episode 0, t = 0: obs (o0, o0), actions (a0, a1, a2)
  EXPECT_EQ(obs[0], 0.0f);
  EXPECT_EQ(obs[3], 0.0f);
  EXPECT_EQ(act[0], 0.0f);
  EXPECT_EQ(act[2], -5.0f);
  EXPECT_EQ(act[4], -10.0f);
  w.get(3, obs.data(), act.data());  // episode 0, t = 3 (last): obs (o2, o3), actions a3 a3 a3
  EXPECT_EQ(obs[0], 20.0f);
  EXPECT_EQ(obs[3], 30.0f);
  for (int k = 0; k < 3; ++k) EXPECT_EQ(act[2 * k], -15.0f);
  w.get(5, obs.data(), act.data());  // episode 2, t = 1: obs (o0, o1)
  EXPECT_EQ(obs[0], 200.0f);
  EXPECT_EQ(obs[3], 210.0f);
  EXPECT_EQ(act[0], -105.0f);
  EXPECT_THROW(w.get(10, obs.data(), act.data()), std::out_of_range);
}

TEST(Windows, SplitIsDisjointCompleteAndSeeded) {
  fm::EpisodeSplit a = fm::split_episodes(20, 0.2, 1), b = fm::split_episodes(20, 0.2, 1),
                   c = fm::split_episodes(20, 0.2, 2);
  EXPECT_EQ(a.val.size(), 4u);
  EXPECT_EQ(a.train.size(), 16u);
  EXPECT_EQ(a.val, b.val);
  EXPECT_NE(a.val, c.val);
  std::vector<int> all = a.train;
  all.insert(all.end(), a.val.begin(), a.val.end());
  std::sort(all.begin(), all.end());
  for (int i = 0; i < 20; ++i) EXPECT_EQ(all[i], i);
  EXPECT_TRUE(fm::split_episodes(1, 0.2, 0).val.empty());
}
