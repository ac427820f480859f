// PolicyModel (de)serialisation and the run-time Policy.
#include "flowmatch/policy.h"

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "equivariance/basis_fingerprint.h"
#include "flowmatch/sampler.h"
#include "nn/checkpoint.h"

namespace symflow::fm {
namespace {

nlohmann::json perm_json(const eq::SignedPerm& p) {
  std::vector<int> sign(p.sign.begin(), p.sign.end());
  return {{"perm", p.perm}, {"sign", sign}};
}

// A list of JSON integers, each checked before it is converted: get<std::vector<int>>() of
// 1.8e20 is a float-to-int conversion with undefined behaviour, and int8_t(257) a valid sign 1.
std::vector<int> int_list(const nlohmann::json& j, const std::string& what) {
  if (!j.is_array()) throw std::invalid_argument(what + ": expected a list of integers");
  std::vector<int> v;
  for (size_t i = 0; i < j.size(); ++i) {
    const nlohmann::json& x = j[i];
    const bool fits = x.is_number_unsigned() ? x.get<uint64_t>() <= uint64_t(INT32_MAX)
                      : x.is_number_integer()
                          ? x.get<int64_t>() >= INT32_MIN && x.get<int64_t>() <= INT32_MAX
                          : false;
    if (!fits)
      throw std::invalid_argument(what + "[" + std::to_string(i) + "]: " +
                                  x.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
                                  " is not an integer of int range");
    v.push_back(x.is_number_unsigned() ? int(x.get<uint64_t>()) : int(x.get<int64_t>()));
  }
  return v;
}

eq::SignedPerm perm_from_json(const nlohmann::json& j, const std::string& what) {
  for (const char* key : {"perm", "sign"})
    if (!j.is_object() || !j.contains(key))
      throw std::invalid_argument(what + ": field '" + key + "' is missing");
  eq::SignedPerm p;
  p.perm = int_list(j["perm"], what + ".perm");
  for (int s : int_list(j["sign"], what + ".sign"))
    p.sign.push_back(int8_t(s == 1 || s == -1 ? s : 0));  // validate() names a sign of 0
  p.validate(what);
  return p;
}

}  // namespace

void PolicyModel::build_field() {
  nn::Rng rng(config.seed * 0x9E3779B97F4A7C15ull + 1);
  field = make_velocity_field(config, obs_size(), chunk_size(), obs_rep(), chunk_rep(), rng);
  field->parameters();  // sets the full parameter names
}

nlohmann::json PolicyModel::to_json() const {
  nlohmann::json j;
  j["format"] = "symflow-run";
  j["train"] = fm::to_json(config);
  j["task"] = task;
  j["variant"] = variant;
  j["obs_names"] = obs_names;
  j["act_names"] = act_names;
  j["obs_reflection"] = perm_json(obs_reflection);
  j["act_reflection"] = perm_json(act_reflection);
  j["obs_norm"] = {{"offset", obs_norm.offset()}, {"scale", obs_norm.scale()}};
  j["act_norm"] = {{"offset", act_norm.offset()}, {"scale", act_norm.scale()}};
  return j;
}

std::shared_ptr<PolicyModel> PolicyModel::from_json(const nlohmann::json& j,
                                                    const std::string& what) {
  auto m = std::make_shared<PolicyModel>();
  // Every message names the field it is about: a missing key, a value of the wrong type, a
  // reflection or normaliser whose size disagrees with the names.
  // `where` names the object that holds `key`: "" for the top level, "obs_norm" inside it.
  auto at = [&](const nlohmann::json& obj, const std::string& key,
                const std::string& where) -> const nlohmann::json& {
    const std::string in = where.empty() ? "" : where + ": ";
    if (!obj.is_object()) throw std::invalid_argument(in + "expected an object");
    const auto it = obj.find(key);
    if (it == obj.end()) throw std::invalid_argument(in + "field '" + key + "' is missing");
    return *it;
  };
  auto get = [&]<class V>(const nlohmann::json& obj, const std::string& key, V& out,
                          const std::string& where = "") {
    const nlohmann::json& v = at(obj, key, where);
    try {
      out = v.get<V>();
    } catch (const nlohmann::json::exception&) {
      throw std::invalid_argument((where.empty() ? "" : where + ": ") + "field '" + key +
                                  "' has the wrong type (" + v.type_name() + ")");
    }
  };
  auto norm = [&](const std::string& key) {
    const nlohmann::json& n = at(j, key, "");  // get() below refuses a non-object, naming `key`
    std::vector<float> offset, scale;
    get(n, "offset", offset, key);
    get(n, "scale", scale, key);
    try {
      return Normalizer::from_stats(std::move(offset), std::move(scale));
    } catch (const std::exception& e) {
      throw std::invalid_argument(key + ": " + e.what());
    }
  };
  try {
    std::string format;
    get(j, "format", format);
    if (format != "symflow-run")
      throw std::invalid_argument("field 'format' is '" + format + "', not 'symflow-run'");
    m->config = train_config_from_json(at(j, "train", ""));
    m->config.validate();
    get(j, "task", m->task);
    get(j, "variant", m->variant);
    get(j, "obs_names", m->obs_names);
    get(j, "act_names", m->act_names);
    m->obs_reflection = perm_from_json(at(j, "obs_reflection", ""), "obs_reflection");
    m->act_reflection = perm_from_json(at(j, "act_reflection", ""), "act_reflection");
    // g_r is a reflection: a permutation that is not an involution is no C2 representation.
    for (const eq::SignedPerm* r : {&m->obs_reflection, &m->act_reflection})
      if (const std::string defect = r->involution_defect(); !defect.empty())
        throw std::invalid_argument(std::string(r == &m->obs_reflection ? "obs" : "act") +
                                    "_reflection is not an involution (g_r " + defect + ")");
    m->obs_norm = norm("obs_norm");
    m->act_norm = norm("act_norm");
    auto same_size = [](const char* field, int n, const char* names, int n_names) {
      if (n != n_names)
        throw std::invalid_argument(std::string(field) + " has " + std::to_string(n) +
                                    " entries but " + names + " has " + std::to_string(n_names));
    };
    same_size("obs_reflection", m->obs_reflection.size(), "obs_names", m->obs_dim());
    same_size("obs_norm", m->obs_norm.dim(), "obs_names", m->obs_dim());
    same_size("act_reflection", m->act_reflection.size(), "act_names", m->act_dim());
    same_size("act_norm", m->act_norm.dim(), "act_names", m->act_dim());
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
  m->build_field();
  return m;
}

Policy::Policy(std::shared_ptr<const PolicyModel> model)
    : model_(std::move(model)), tape_(std::make_unique<ad::Tape<float>>()) {
  if (!model_ || !model_->field) throw std::invalid_argument("Policy: model has no network");
}

Policy Policy::load(const std::string& run_dir) {
  namespace fs = std::filesystem;
  const std::string cfg_path = (fs::path(run_dir) / "config.json").string();
  const std::string ckpt_path = (fs::path(run_dir) / "checkpoint.safetensors").string();
  std::ifstream f(cfg_path);
  if (!f) throw std::runtime_error(cfg_path + ": cannot open (is this a run folder?)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw std::runtime_error(cfg_path + ": " + e.what());
  }
  std::shared_ptr<PolicyModel> m = PolicyModel::from_json(j, cfg_path);
  nn::ParamList<float> params = m->field->parameters();
  nn::EMA<float> ema(params);
  const nn::Metadata meta = nn::load_checkpoint<float>(ckpt_path, params, nullptr, &ema);
  eq::check_basis_fingerprints(*m->field, meta, ckpt_path);
  ema.copy_to(params);
  return Policy(std::move(m));
}

void Policy::reset(int num_envs, uint64_t noise_seed, bool mirror_noise) {
  if (num_envs < 1) throw std::invalid_argument("Policy::reset: num_envs must be >= 1");
  num_envs_ = num_envs;
  mirror_noise_ = mirror_noise;
  if (mirror_noise && chunk_rep_.size() != model_->chunk_size()) chunk_rep_ = model_->chunk_rep();
  rngs_.clear();
  for (int b = 0; b < num_envs; ++b) rngs_.emplace_back(noise_seed + uint64_t(b));
  history_.assign(num_envs, std::vector<float>(model_->obs_size(), 0.0f));
  queue_.assign(num_envs, {});
  queue_pos_.assign(num_envs, 0);
  started_.assign(num_envs, 0);
}

void Policy::draw_noise(int b, float* a0) {
  const int n = model_->chunk_size();
  float* out = a0;
  if (mirror_noise_) {
    ws_draw_.resize(size_t(n));
    out = ws_draw_.data();
  }
  for (int i = 0; i < n; ++i) out[i] = float(nn::standard_normal(rngs_.at(b)));
  if (mirror_noise_) chunk_rep_.apply(out, a0);
}

void Policy::sample(const float* obs_hist, const float* a0, float* chunk, int B) {
  const PolicyModel& m = *model_;
  const int H = m.config.obs_horizon, Tp = m.config.pred_horizon;
  buf_obs_.resize(size_t(B) * m.obs_size());
  buf_a_.assign(a0, a0 + size_t(B) * m.chunk_size());
  m.obs_norm.normalize(obs_hist, buf_obs_.data(), int64_t(B) * H);
  // The field is shared read-only (const forward); this Policy's tape holds every per-call buffer.
  integrate_flow(*m.field, *tape_, buf_obs_.data(), buf_a_.data(), B, m.obs_size(), m.chunk_size(),
                 m.config.integrator, m.config.integration_steps, scratch_);
  m.act_norm.unnormalize(buf_a_.data(), chunk, int64_t(B) * Tp);
}

void Policy::act(const double* obs, double* actions) {
  if (num_envs_ < 1) throw std::logic_error("Policy::act: call reset() first");
  const PolicyModel& m = *model_;
  const int d_obs = m.obs_dim(), d_act = m.act_dim(), H = m.config.obs_horizon;
  const int Ta = m.config.action_horizon;
  std::vector<int>& need = ws_need_;
  need.clear();
  for (int b = 0; b < num_envs_; ++b) {
    std::vector<float>& h = history_[b];
    const double* o = obs + size_t(b) * d_obs;
    if (!started_[b]) {
      for (int t = 0; t < H; ++t)
        for (int i = 0; i < d_obs; ++i) h[t * d_obs + i] = float(o[i]);
      started_[b] = 1;
    } else {
      std::memmove(h.data(), h.data() + d_obs, sizeof(float) * (H - 1) * d_obs);
      for (int i = 0; i < d_obs; ++i) h[(H - 1) * d_obs + i] = float(o[i]);
    }
    if (queue_pos_[b] >= int(queue_[b].size()) / d_act) need.push_back(b);
  }
  if (!need.empty()) {
    const int B = int(need.size());
    std::vector<float>&hist = ws_hist_, &a0 = ws_a0_, &chunk = ws_chunk_;
    hist.resize(size_t(B) * m.obs_size());
    a0.resize(size_t(B) * m.chunk_size());
    chunk.resize(size_t(B) * m.chunk_size());
    for (int j = 0; j < B; ++j) {
      std::memcpy(&hist[size_t(j) * m.obs_size()], history_[need[j]].data(),
                  sizeof(float) * m.obs_size());
      draw_noise(need[j], &a0[size_t(j) * m.chunk_size()]);
    }
    sample(hist.data(), a0.data(), chunk.data(), B);
    for (int j = 0; j < B; ++j) {
      const int b = need[j];
      queue_[b].assign(chunk.begin() + size_t(j) * m.chunk_size(),
                       chunk.begin() + size_t(j) * m.chunk_size() + size_t(Ta) * d_act);
      queue_pos_[b] = 0;
    }
  }
  for (int b = 0; b < num_envs_; ++b) {
    const float* a = queue_[b].data() + size_t(queue_pos_[b]) * d_act;
    for (int i = 0; i < d_act; ++i) actions[size_t(b) * d_act + i] = double(a[i]);
    ++queue_pos_[b];
  }
}

}  // namespace symflow::fm
