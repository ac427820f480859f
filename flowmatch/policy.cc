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
  eq::SignedPerm p;
  p.perm = int_list(j.at("perm"), what + ".perm");
  for (int s : int_list(j.at("sign"), what + ".sign"))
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
  try {
    if (j.at("format").get<std::string>() != "symflow-run")
      throw std::invalid_argument("format is not symflow-run");
    m->config = train_config_from_json(j.at("train"));
    m->config.validate();
    m->task = j.at("task").get<std::string>();
    m->variant = j.at("variant").get<std::string>();
    m->obs_names = j.at("obs_names").get<std::vector<std::string>>();
    m->act_names = j.at("act_names").get<std::vector<std::string>>();
    m->obs_reflection = perm_from_json(j.at("obs_reflection"), what + ": obs_reflection");
    m->act_reflection = perm_from_json(j.at("act_reflection"), what + ": act_reflection");
    // g_r is a reflection: a permutation that is not an involution is no C2 representation.
    for (const eq::SignedPerm* r : {&m->obs_reflection, &m->act_reflection})
      if (const std::string defect = r->involution_defect(); !defect.empty())
        throw std::invalid_argument(std::string(r == &m->obs_reflection ? "obs" : "act") +
                                    "_reflection is not an involution (g_r " + defect + ")");
    m->obs_norm = Normalizer::from_stats(j.at("obs_norm").at("offset").get<std::vector<float>>(),
                                         j.at("obs_norm").at("scale").get<std::vector<float>>());
    m->act_norm = Normalizer::from_stats(j.at("act_norm").at("offset").get<std::vector<float>>(),
                                         j.at("act_norm").at("scale").get<std::vector<float>>());
  } catch (const std::exception& e) {
    throw std::runtime_error(what + ": " + e.what());
  }
  if (m->obs_reflection.size() != m->obs_dim() || m->obs_norm.dim() != m->obs_dim() ||
      m->act_reflection.size() != m->act_dim() || m->act_norm.dim() != m->act_dim())
    throw std::runtime_error(what + ": reflection or normaliser sizes differ from the names");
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

void Policy::reset(int num_envs, uint64_t noise_seed) {
  if (num_envs < 1) throw std::invalid_argument("Policy::reset: num_envs must be >= 1");
  num_envs_ = num_envs;
  rngs_.clear();
  for (int b = 0; b < num_envs; ++b) rngs_.emplace_back(noise_seed + uint64_t(b));
  history_.assign(num_envs, std::vector<float>(model_->obs_size(), 0.0f));
  queue_.assign(num_envs, {});
  queue_pos_.assign(num_envs, 0);
  started_.assign(num_envs, 0);
}

void Policy::draw_noise(int b, float* a0) {
  for (int i = 0; i < model_->chunk_size(); ++i) a0[i] = float(nn::standard_normal(rngs_.at(b)));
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
