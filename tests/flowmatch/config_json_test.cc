// TrainConfig from hostile JSON (a run folder's config.json, `symflow train --set`): every field
// is read strictly and range-checked, and a valid configuration reads back unchanged.
// (fuzz/config_fuzz.cc searches for more.)
#include <gtest/gtest.h>

#include <functional>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "flowmatch/config.h"
#include "flowmatch/evaluate.h"
#include "flowmatch/policy.h"

namespace fm = symflow::fm;
using nlohmann::json;

namespace {

// The message of the std::invalid_argument from reading (and validating) j; "" if none.
std::string error_of(const json& j) {
  try {
    fm::train_config_from_json(j).validate();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(ConfigJson, IntegerFieldsTakeIntegersOnly) {
  // get<int>() truncated 3.7 to 3 and converted 1e30 with undefined behaviour.
  for (const json& v : {json(3.7), json(1e30), json(-1e30), json("16"), json(true), json(nullptr),
                        json(4294967296LL)}) {
    const std::string e = error_of({{"width", v}});
    EXPECT_NE(e.find("field 'width': expected an integer"), std::string::npos)
        << v.dump() << ": " << e;
  }
  // An integral float is an integer (what `--set steps=1e4` gives).
  EXPECT_EQ(fm::train_config_from_json({{"steps", 1e4}}).steps, 10000);
  EXPECT_EQ(fm::train_config_from_json({{"seed", 18446744073709551615ULL}}).seed,
            std::numeric_limits<uint64_t>::max());
  EXPECT_NE(error_of({{"seed", -1}}).find("field 'seed'"), std::string::npos);
  EXPECT_NE(error_of({{"film", 1}}).find("field 'film': expected true or false"),
            std::string::npos);
  EXPECT_NE(error_of({{"lr", "fast"}}).find("field 'lr': expected a number"), std::string::npos);
  EXPECT_NE(error_of({{"method", 3}}).find("field 'method': expected a string"), std::string::npos);
  EXPECT_NE(error_of(json::array()).find("expected a JSON object"), std::string::npos);
}

TEST(ConfigJson, SizesHaveUpperBoundsAndNumbersMustBeFinite) {
  // 2^31 - 1 hidden units passed validate() and failed as an allocation when the network was
  // built; an infinite learning rate (1e400 parses as inf) passed "lr > 0".
  EXPECT_NE(error_of({{"width", 2147483647}}).find("TrainConfig.width"), std::string::npos);
  EXPECT_NE(
      error_of({{"pred_horizon", 100000}, {"action_horizon", 8}}).find("TrainConfig.pred_horizon"),
      std::string::npos);
  EXPECT_NE(error_of({{"lr", std::numeric_limits<double>::infinity()}}).find("TrainConfig.lr"),
            std::string::npos);
  EXPECT_NE(error_of({{"beta2", 1.0}}).find("TrainConfig.beta2"), std::string::npos);
  EXPECT_NE(error_of({{"val_every", -5}}).find("TrainConfig.val_every"), std::string::npos);
  EXPECT_NE(error_of({{"grad_clip", -std::numeric_limits<double>::infinity()}})
                .find("TrainConfig.grad_clip"),
            std::string::npos);
  EXPECT_EQ(error_of({{"width", 16384}, {"grad_clip", -1.0}}), "");
}

TEST(ConfigJson, EveryPresetReadsBackUnchanged) {
  for (const char* budget : {"smoke", "quick", "paper"}) {
    fm::TrainConfig c = fm::TrainConfig::preset(budget);
    c.arch = "transformer";  // also writes the transformer's fields
    const json j = fm::to_json(c);
    EXPECT_EQ(fm::to_json(fm::train_config_from_json(j)), j) << budget;
  }
}

// equivreg_stop_grad is written only when set (configs made before it existed are unchanged,
// and their runs resume) and reads back either way.
TEST(ConfigJson, StopGradIsWrittenOnlyWhenSet) {
  fm::TrainConfig c = fm::TrainConfig::preset("quick");
  c.method = fm::Method::kEquivReg;
  EXPECT_FALSE(fm::to_json(c).contains("equivreg_stop_grad"));
  c.equivreg_stop_grad = true;
  const json j = fm::to_json(c);
  ASSERT_TRUE(j.contains("equivreg_stop_grad"));
  EXPECT_TRUE(fm::train_config_from_json(j).equivreg_stop_grad);
  EXPECT_FALSE(fm::train_config_from_json(json{{"equivreg_stop_grad", false}}).equivreg_stop_grad);
  EXPECT_NE(error_of({{"equivreg_stop_grad", 1}})
                .find("field 'equivreg_stop_grad': expected true or false"),
            std::string::npos);
}

// The networks of the presets (docs/flowmatch.md "The default networks"): every task but Push-T
// trains the transformer pair, Push-T its MLP recipe, no task the struct's MLP; an "arch" picks
// that network's own preset (the MLP's 10000 steps at quick, not the transformer's 4000).
TEST(ConfigPreset, TasksGetThePaperNetworksAndArchSelectsItsOwnPreset) {
  for (const char* budget : {"smoke", "quick", "paper"}) {
    for (const char* task : {"box_lift", "cabinet_open", "reach", "can_in_bowl", "toy_reach"}) {
      const fm::TrainConfig c = fm::TrainConfig::preset(budget, task);
      EXPECT_EQ(c.arch, "transformer") << budget << " " << task;
      EXPECT_EQ(c.equivnet_arch, "etransformer") << budget << " " << task;
      EXPECT_EQ(c.output, "clean");
      fm::TrainConfig eq = c;
      eq.method = fm::Method::kEquivNet;
      EXPECT_NO_THROW(eq.validate()) << budget << " " << task;
      const fm::TrainConfig m = fm::TrainConfig::preset(budget, task, "mlp");
      EXPECT_EQ(m.arch, "mlp");
      EXPECT_EQ(m.equivnet_arch, "average");
      EXPECT_EQ(m.steps, fm::TrainConfig::preset(budget).steps);
      EXPECT_EQ(m.batch_size, fm::TrainConfig::preset(budget).batch_size);
    }
    const fm::TrainConfig p = fm::TrainConfig::preset(budget, "pusht");
    EXPECT_EQ(p.arch, "mlp") << budget;
    EXPECT_EQ(fm::TrainConfig::preset(budget).arch, "mlp") << budget;
    EXPECT_EQ(fm::TrainConfig::preset(budget, "pusht", "transformer").arch, "transformer");
  }
  const fm::TrainConfig q = fm::TrainConfig::preset("quick", "box_lift");
  EXPECT_EQ(q.tf_width, 32);
  EXPECT_EQ(q.tf_layers, 2);
  EXPECT_EQ(q.steps, 4000);
  EXPECT_EQ(q.batch_size, 64);
  const fm::TrainConfig pp = fm::TrainConfig::preset("paper", "box_lift");
  EXPECT_EQ(pp.tf_width, 64);
  EXPECT_EQ(pp.steps, 6000);
  EXPECT_EQ(pp.batch_size, 256);
  EXPECT_EQ(fm::TrainConfig::preset("quick", "pusht").width, 512);
  try {
    fm::TrainConfig::preset("quick", "box_lift", "cnn");
    ADD_FAILURE() << "an unknown arch was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'cnn'"), std::string::npos) << e.what();
  }
  EXPECT_EQ(fm::arch_of(json{{"arch", "mlp"}, {"steps", 5}}), "mlp");
  EXPECT_EQ(fm::arch_of(json{{"steps", 5}}), "");
  EXPECT_EQ(fm::arch_of(json{{"arch", 3}}), "");  // left to train_config_from_json's error
}

// A run folder's config.json for a small MLP policy (3 observations, 2 actions).
json run_config() {
  fm::TrainConfig c = fm::TrainConfig::preset("smoke");
  c.width = 16;
  c.pred_horizon = 4;
  c.action_horizon = 2;
  return {{"format", "symflow-run"},
          {"train", fm::to_json(c)},
          {"task", "unit"},
          {"variant", "default"},
          {"obs_names", {"x", "y", "z"}},
          {"act_names", {"l", "r"}},
          {"obs_reflection", {{"perm", {1, 0, 2}}, {"sign", {1, 1, -1}}}},
          {"act_reflection", {{"perm", {1, 0}}, {"sign", {1, 1}}}},
          {"obs_norm", {{"offset", {0.0, 0.0, 0.0}}, {"scale", {1.0, 1.0, 1.0}}}},
          {"act_norm", {{"offset", {0.5, 0.5}}, {"scale", {2.0, 2.0}}}}};
}

std::string from_json_error(const json& j) {
  try {
    fm::PolicyModel::from_json(j, "run/config.json");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

TEST(RunConfigJson, ReflectionsAreCheckedIntegersAndInvolutions) {
  EXPECT_EQ(from_json_error(run_config()), "");
  // 1.8e20 (a float in JSON) was converted to int with undefined behaviour (found by
  // fuzz/config_fuzz.cc), a sign of 257 became +1, a 3-cycle was accepted as a reflection.
  json j = run_config();
  j["act_reflection"]["perm"][1] = 1.8446744073709552e20;
  std::string e = from_json_error(j);
  EXPECT_NE(e.find("run/config.json: act_reflection.perm[1]"), std::string::npos) << e;
  j = run_config();
  j["obs_reflection"]["sign"][0] = 257;
  e = from_json_error(j);
  EXPECT_NE(e.find("obs_reflection"), std::string::npos) << e;
  EXPECT_NE(e.find("sign 0"), std::string::npos) << e;
  j = run_config();
  j["obs_reflection"]["perm"] = {1, 2, 0};
  j["obs_reflection"]["sign"] = {1, 1, 1};
  e = from_json_error(j);
  EXPECT_NE(e.find("obs_reflection is not an involution"), std::string::npos) << e;
}

TEST(RunConfigJson, EveryMessageNamesItsField) {
  struct Case {
    std::function<void(json&)> spoil;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {[](json& j) { j.erase("task"); }, "run/config.json: field 'task' is missing"},
      {[](json& j) { j["task"] = 3; }, "run/config.json: field 'task' has the wrong type (number)"},
      {[](json& j) { j["format"] = "other"; }, "field 'format' is 'other', not 'symflow-run'"},
      {[](json& j) { j["obs_names"] = "x"; }, "field 'obs_names' has the wrong type (string)"},
      {[](json& j) { j["obs_reflection"].erase("sign"); },
       "obs_reflection: field 'sign' is missing"},
      {[](json& j) { j["act_norm"]["scale"] = {1.0}; }, "act_norm: "},
      {[](json& j) { j["obs_norm"] = 1; }, "obs_norm: expected an object"},
      {[](json& j) {
         j["obs_names"].push_back("extra");
       },
       "obs_reflection has "},
  };
  for (const Case& c : cases) {
    json j = run_config();
    c.spoil(j);
    const std::string e = from_json_error(j);
    EXPECT_NE(e.find(c.expect), std::string::npos) << "expected '" << c.expect << "' in: " << e;
  }
}

}  // namespace

// EvalResult::from_json reads back what to_json wrote (a reproduction's cell files hold it), and
// names the key that is missing.
TEST(EvalResultJson, RoundTripsEveryFieldAndNamesAMissingKey) {
  symflow::fm::EvalResult r;
  r.episodes = 3;
  r.successes = 2;
  r.success_rate = 2.0 / 3.0;
  r.std_error = 0.27;
  r.ci_low = 0.21;
  r.ci_high = 0.94;
  r.mean_steps = 101.5;
  r.mean_score = 0.8125;
  r.success = {1, 0, 1};
  r.steps = {90, 150, 64};
  r.score = {1.0, 0.4375, 1.0};
  EXPECT_FALSE(r.to_json().contains("diagnostics")) << "written only when the task has some";
  r.diagnostics["can_tilt_deg"] = {2.5, 88.0, 1.0};
  r.diagnostics["hand_can_m"] = {0.01, 0.2, 0.03};
  nlohmann::json j = r.to_json();
  j["config"] = "g_r";  // extra keys of the metrics records are ignored
  const symflow::fm::EvalResult back = symflow::fm::EvalResult::from_json(j);
  EXPECT_EQ(back.to_json(), r.to_json());
  EXPECT_EQ(back.diagnostics, r.diagnostics);
  j.erase("mean_score");
  try {
    symflow::fm::EvalResult::from_json(j);
    FAIL() << "a record without mean_score was accepted";
  } catch (const nlohmann::json::exception& e) {
    EXPECT_NE(std::string(e.what()).find("mean_score"), std::string::npos) << e.what();
  }
}
