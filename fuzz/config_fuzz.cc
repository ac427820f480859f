// Fuzz target: a run folder's config.json, read the way Policy::load and `symflow eval` read it
// (nlohmann::json::parse, then fm::PolicyModel::from_json, which calls train_config_from_json and
// TrainConfig::validate on "train"), and the TrainConfig part alone (what `symflow train --set`
// goes through).
//
// Documented errors: nlohmann::json::exception for text that is not JSON, parse_error or
// out_of_range for a number beyond double such as 1e400 (Policy::load turns either into
// "<file>: <message>"), std::invalid_argument from train_config_from_json / validate, and
// std::runtime_error / std::invalid_argument from PolicyModel::from_json ("config.json: ...").
// Anything else escaping, a crash, a hang or a sanitizer report is a finding. A valid TrainConfig
// must survive to_json -> train_config_from_json unchanged.
#include <omp.h>

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "flowmatch/config.h"
#include "flowmatch/policy.h"
#include "fuzz/fuzz_util.h"

namespace {

using namespace symflow;
using nlohmann::json;

// Building the network of a valid configuration is not parsing: a valid config.json may ask for
// a 16384-wide network. The whole of PolicyModel::from_json runs only when the network it would
// build is small (estimated from the sizes; anything malformed goes through, from_json must
// reject it before it builds).
bool small_network(const json& j) {
  if (!j.is_object() || !j.contains("train") || !j.contains("obs_names") ||
      !j.contains("act_names"))
    return true;
  fm::TrainConfig c;
  try {
    c = fm::train_config_from_json(j["train"]);
    c.validate();
  } catch (const std::invalid_argument&) {
    return true;
  }
  const double d_obs = double(j["obs_names"].size()), d_act = double(j["act_names"].size());
  const double obs = c.obs_horizon * d_obs, chunk = c.pred_horizon * d_act;
  const double w = c.width, tw = c.tf_width;
  const double mlp = (obs + chunk + c.time_dim) * w + c.depth * w * w + w * chunk;
  const double tf = c.tf_layers * 12.0 * tw * tw +
                    (d_obs + d_act + c.time_dim + c.obs_horizon + c.pred_horizon + 1) * tw;
  return obs + chunk <= 2048 && c.time_dim <= 256 && (c.arch == "mlp" ? mlp : tf) <= 2e5;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  omp_set_num_threads(1);  // building a network needs no second core
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  json j;
  try {
    j = json::parse(data, data + size);
  } catch (const json::exception& e) {  // parse_error, or out_of_range for 1e400
    fuzz::rejected(e.what());
    return 0;
  }
  // The TrainConfig alone.
  const json& train = j.is_object() && j.contains("train") ? j["train"] : j;
  bool valid = false;
  fm::TrainConfig c;
  try {
    c = fm::train_config_from_json(train);
    c.validate();
    valid = true;
  } catch (const std::invalid_argument& e) {
    fuzz::rejected(e.what());
  }
  if (valid) {
    const json out = fm::to_json(c);
    fm::TrainConfig back;
    try {
      back = fm::train_config_from_json(out);
      back.validate();
    } catch (const std::invalid_argument& e) {
      fuzz::finding(std::string("a valid TrainConfig does not read back: ") + e.what());
    }
    if (fm::to_json(back) != out) fuzz::finding("a valid TrainConfig reads back changed");
  }
  // The whole config.json.
  if (!small_network(j)) return 0;
  try {
    std::shared_ptr<fm::PolicyModel> m = fm::PolicyModel::from_json(j, "config.json");
    if (!m->field) fuzz::finding("from_json accepted a config.json but built no network");
    if (m->obs_reflection.size() != m->obs_dim() || m->act_reflection.size() != m->act_dim())
      fuzz::finding("from_json accepted reflections of the wrong size");
    fuzz::accepted("config.json with " + std::to_string(m->field->parameters().size()) +
                   " parameter tensors");
  } catch (const std::runtime_error& e) {
    fuzz::rejected(e.what());
  } catch (const std::invalid_argument& e) {
    fuzz::rejected(e.what());
  }
  return 0;
}
