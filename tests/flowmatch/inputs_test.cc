// Inputs the learning core refuses before any work: a configuration that breaks the methods'
// assumptions, and in-memory demonstrations with non-finite values.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>

#include "flowmatch/config.h"
#include "flowmatch/dataset.h"
#include "flowmatch/trainer.h"
#include "tests/support/scratch.h"

namespace fm = symflow::fm;

namespace {

template <class F>
std::string invalid_argument_of(F f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

// Two observation and two action dimensions; g_r negates the first of each.
fm::DemoDataset tiny_dataset() {
  fm::DemoDataset ds;
  ds.task = "unit";
  ds.variant = "default";
  ds.obs_names = {"x1", "x2"};
  ds.act_names = {"a1", "a2"};
  ds.obs_reflection = {{0, 1}, {-1, 1}};
  ds.act_reflection = {{0, 1}, {-1, 1}};
  for (int i = 0; i < 4; ++i) {
    fm::Episode e;
    e.length = 10;
    e.seed = i;
    e.success = true;
    for (int t = 0; t < e.length; ++t) {
      e.obs.insert(e.obs.end(), {0.1f * t, -0.2f * i});
      e.actions.insert(e.actions.end(), {0.3f * t, 0.05f * i});
    }
    ds.episodes.push_back(e);
  }
  return ds;
}

fm::TrainConfig tiny_config(fm::Method m) {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.method = m;
  c.pred_horizon = 2;
  c.action_horizon = 1;
  c.width = 8;
  c.steps = 2;
  c.val_fraction = 0;
  return c;
}

}  // namespace

// symaug, equivreg and equivnet use the reflection as a signed permutation of the normalised
// coordinates, which it is only with symmetrised statistics.
TEST(Config, NormSymmetricFalseIsOnlyForTheBaseline) {
  for (fm::Method m : {fm::Method::kSymAug, fm::Method::kEquivReg, fm::Method::kEquivNet}) {
    fm::TrainConfig c = fm::TrainConfig::preset("smoke");
    c.method = m;
    EXPECT_EQ(invalid_argument_of([&] { c.validate(); }), "") << fm::method_name(m);
    c.norm_symmetric = false;
    const std::string msg = invalid_argument_of([&] { c.validate(); });
    EXPECT_NE(msg.find("TrainConfig.norm_symmetric"), std::string::npos) << msg;
    EXPECT_NE(msg.find(fm::method_name(m)), std::string::npos) << msg;
    EXPECT_NE(msg.find("signed permutation"), std::string::npos) << msg;
    // The way `symflow train --set norm_symmetric=false` and a run's config.json reach it.
    const fm::TrainConfig from_json = fm::train_config_from_json(
        {{"method", fm::method_name(m)}, {"norm_symmetric", false}}, fm::TrainConfig());
    EXPECT_THROW(from_json.validate(), std::invalid_argument) << fm::method_name(m);
    // The trainer validates before it touches the data.
    EXPECT_NE(invalid_argument_of([&] {
                fm::Trainer t(c, tiny_dataset());
              }).find("TrainConfig.norm_symmetric"),
              std::string::npos)
        << fm::method_name(m);
  }
  fm::TrainConfig base = fm::TrainConfig::preset("smoke");
  base.method = fm::Method::kBaseline;
  base.norm_symmetric = false;
  EXPECT_NO_THROW(base.validate());  // plain per-dimension statistics are fine for the baseline
}

// Demonstrations built in memory (not loaded from HDF5, which checks already) are checked for
// finite values before training: a NaN would otherwise surface as NaN normaliser statistics or
// a "diverged" loss far from its cause. No run folder is created.
TEST(Trainer, RefusesNonFiniteInMemoryDemonstrations) {
  const float kBad[] = {std::numeric_limits<float>::quiet_NaN(),
                        std::numeric_limits<float>::infinity()};
  for (float bad : kBad) {
    fm::DemoDataset ds = tiny_dataset();
    ASSERT_NO_THROW(fm::Trainer(tiny_config(fm::Method::kBaseline), ds));
    ds.episodes[3].actions[7 * 2 + 1] = bad;  // step 7, dimension a2
    const std::string msg =
        invalid_argument_of([&] { fm::Trainer t(tiny_config(fm::Method::kBaseline), ds); });
    EXPECT_NE(msg.find("training demonstrations: episode 3 (seed 3, e) actions: element (7, 1 "
                       "'a2') is not finite"),
              std::string::npos)
        << msg;
    const std::string dir = symflow::test::scratch_path("non_finite_run");
    fm::TrainOptions quiet;
    quiet.progress = false;
    EXPECT_THROW(fm::train(tiny_config(fm::Method::kSymAug), ds, dir, quiet),
                 std::invalid_argument);
    EXPECT_FALSE(std::filesystem::exists(dir));
  }
}
