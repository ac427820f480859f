// Run folders describe their equivariant bases: a checkpoint of an equivariant field carries the
// fingerprint of every equivariant layer's basis, and Policy::load and a resumed run refuse a
// checkpoint whose bases differ from the ones this build computes (an "old-basis checkpoint").
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <functional>
#include <iterator>
#include <map>
#include <string>

#include "flowmatch/collect.h"
#include "flowmatch/policy.h"
#include "flowmatch/toy_env.h"
#include "flowmatch/trainer.h"
#include "nn/safetensors.h"
#include "tests/support/scratch.h"

namespace symflow {
namespace {

namespace fs = std::filesystem;

// A run folder in this process's own scratch folder (unique per run), not yet existing.
std::string run_dir(const std::string& name) {
  const std::string p = test::scratch_path(name);
  fs::remove_all(p);
  return p;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

const fm::DemoDataset& demos() {
  static const fm::DemoDataset d = [] {
    fm::ToyReachEnv env;
    fm::CollectOptions co;
    co.episodes = 6;
    return fm::collect(env, fm::make_toy_expert, co);
  }();
  return d;
}

fm::TrainConfig tiny(fm::Method m) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.equivnet_arch = "emlp";
  c.steps = 2;
  c.batch_size = 8;
  c.width = 16;
  c.depth = 2;
  c.threads = 1;
  return c;
}

fm::TrainOptions quiet(int64_t stop_after = -1) {
  fm::TrainOptions o;
  o.progress = false;
  o.stop_after = stop_after;
  return o;
}

std::string train_tiny(fm::Method m, const std::string& name, int64_t stop_after = -1) {
  const std::string dir = run_dir(name);
  fm::train(tiny(m), demos(), dir, quiet(stop_after));
  return dir;
}

std::string ckpt_of(const std::string& dir) {
  return (fs::path(dir) / "checkpoint.safetensors").string();
}

// Rewrites the checkpoint's metadata with `edit`.
void edit_metadata(const std::string& dir,
                   const std::function<void(std::map<std::string, std::string>&)>& edit) {
  nn::SafeTensors st = nn::SafeTensors::load(ckpt_of(dir));
  edit(st.metadata());
  st.save(ckpt_of(dir));
}

TEST(RunFolder, EquivariantCheckpointStoresEveryLayersBasis) {
  const std::string dir = train_tiny(fm::Method::kEquivNet, "stores");
  const nn::SafeTensors st = nn::SafeTensors::load(ckpt_of(dir));
  EXPECT_EQ(st.meta("basis.layers"), "3");  // EMLP of depth + 1 = 3 ELinear layers
  for (const char* layer : {"emlp.layers.0", "emlp.layers.1", "emlp.layers.2"})
    EXPECT_EQ(st.meta(std::string("basis.") + layer).size(), 16u) << layer;
  EXPECT_NO_THROW(fm::Policy::load(dir));
  fs::remove_all(dir);
}

TEST(RunFolder, OldBasisCheckpointIsRefusedByPolicyLoadAndResume) {
  const std::string dir = train_tiny(fm::Method::kEquivNet, "tampered", /*stop_after=*/1);
  // What a run trained with another basis construction looks like: same tensors, another
  // fingerprint for one layer.
  edit_metadata(dir, [](auto& meta) { meta["basis.emlp.layers.1"] = "00000000deadbeef"; });
  std::string e = error_of([&] { fm::Policy::load(dir); });
  std::printf("[refused] %s\n", e.c_str());
  EXPECT_NE(e.find(ckpt_of(dir)), std::string::npos) << e;
  EXPECT_NE(e.find("equivariant layer 'emlp.layers.1'"), std::string::npos) << e;
  EXPECT_NE(e.find("00000000deadbeef"), std::string::npos) << e;
  EXPECT_NE(e.find("retrain"), std::string::npos) << e;
  // Resuming the run (stopped after step 1 of 2) refuses it too: it would continue training in
  // another basis.
  e = error_of([&] { fm::train(tiny(fm::Method::kEquivNet), demos(), dir, quiet()); });
  EXPECT_NE(e.find("equivariant layer 'emlp.layers.1'"), std::string::npos) << e;
  fs::remove_all(dir);
}

TEST(RunFolder, CheckpointWithoutFingerprintsIsRefusedOnlyForEquivariantFields) {
  const std::string eq_dir = train_tiny(fm::Method::kEquivNet, "unstamped_eq");
  const std::string mlp_dir = train_tiny(fm::Method::kBaseline, "unstamped_mlp");
  auto strip = [](auto& meta) {
    for (auto it = meta.begin(); it != meta.end();)
      it = it->first.rfind("basis.", 0) == 0 ? meta.erase(it) : std::next(it);
  };
  EXPECT_EQ(nn::SafeTensors::load(ckpt_of(mlp_dir)).meta("basis.layers"), "0");
  edit_metadata(eq_dir, strip);
  edit_metadata(mlp_dir, strip);
  const std::string e = error_of([&] { fm::Policy::load(eq_dir); });
  EXPECT_NE(e.find("no basis fingerprints"), std::string::npos) << e;
  EXPECT_NE(e.find("'emlp.layers.0'"), std::string::npos) << e;
  EXPECT_NE(e.find("Retrain"), std::string::npos) << e;
  // The baseline MLP has no computed basis: an old checkpoint of it still loads.
  EXPECT_NO_THROW(fm::Policy::load(mlp_dir));
  fs::remove_all(eq_dir);
  fs::remove_all(mlp_dir);
}

}  // namespace
}  // namespace symflow
