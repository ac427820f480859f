// docs/quickstart.md's step by step, run as a user runs it: collect 100 box_lift demonstrations in
// e, train symaug with `--budget quick` and nothing else, evaluate in g_r. The preset a user gets
// from `symflow train --budget` is the one `symflow reproduce` trains (TrainConfig::preset(budget,
// task): the clean-chunk output); before, it was the velocity output, and this policy succeeded in
// 0 of 50 g_r episodes (final loss 0.78). The bar: at least half of 20 g_r episodes. On the
// quick transformer (the preset since b82b246) this policy gets 11/20; the quick Table I's symaug
// reaches 0.43 in g_r on box_lift from 50 demonstrations, the MLP preset (--set arch=mlp) 0.62.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "tests/support/scratch.h"

namespace fs = std::filesystem;

namespace {

// Runs `symflow <args>` through the shell in the scratch folder; returns its exit status.
int symflow(const std::string& args) {
  const std::string cmd = "cd '" + symflow::test::scratch_dir().string() + "' && '" SYMFLOW_BIN
                          "' " + args + " > /dev/null";
  return std::system(cmd.c_str());
}

TEST(QuickStart, StepByStepPolicySucceedsInTheMirror) {
  ASSERT_EQ(symflow("collect --task box_lift --config e --episodes 100 --seed 0 --out box_e.h5"),
            0);
  ASSERT_EQ(symflow("train --data box_e.h5 --method symaug --out runs/box_symaug --budget quick "
                    "--seed 0 --quiet"),
            0);
  ASSERT_EQ(symflow("eval --run runs/box_symaug --config g_r --episodes 20 --seed 0 --json "
                    "gr.json"),
            0);
  const fs::path dir = symflow::test::scratch_dir();
  std::ifstream cfg_in(dir / "runs" / "box_symaug" / "config.json");
  const nlohmann::json cfg = nlohmann::json::parse(cfg_in);
  // config.json holds the TrainConfig under "train" or at its top level.
  const nlohmann::json& train = cfg.contains("train") ? cfg["train"] : cfg;
  EXPECT_EQ(train.value("output", ""), "clean");
  std::ifstream in(dir / "gr.json");
  const nlohmann::json r = nlohmann::json::parse(in);
  std::printf("[ quickstart ] symaug, trained on e, in g_r: %d/%d\n", r["successes"].get<int>(),
              r["episodes"].get<int>());
  EXPECT_GE(r["successes"].get<int>(), 10);
}

}  // namespace
