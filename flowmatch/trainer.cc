// The flow-matching trainer (see trainer.h).
#include "flowmatch/trainer.h"

#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "autodiff/ops.h"
#include "common/atomic_file.h"
#include "common/fast_normal.h"
#include "common/fingerprint.h"
#include "equivariance/basis_fingerprint.h"
#include "nn/checkpoint.h"
#include "nn/init.h"

namespace symflow::fm {
namespace {

namespace fs = std::filesystem;

// A well-mixed 64-bit seed from (run seed, stream, index) (splitmix64 finaliser).
uint64_t mix_seed(uint64_t seed, uint64_t stream, uint64_t index) {
  uint64_t z = seed * 0x9E3779B97F4A7C15ull ^
               (stream + 0x632BE59BD9B4E019ull) * 0xBF58476D1CE4E5B9ull ^
               (index + 1) * 0x94D049BB133111EBull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

constexpr uint64_t kTrainStream = 1, kValStream = 2;

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  long t = long(s + 0.5);
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof(buf), "%ld:%02ld:%02ld", t / 3600, (t / 60) % 60, t % 60);
  else
    std::snprintf(buf, sizeof(buf), "%ld:%02ld", t / 60, t % 60);
  return buf;
}

}  // namespace

struct Trainer::Batch {
  int B = 0;
  std::vector<float> obs, a1, a0, k, ak, target, obs_g, ak_g;
  std::vector<float> spare;  // a dropped row (data-parallel): observation, then a chunk
  std::vector<float> tmp;    // a reflected row
  std::vector<double> u;     // the noise's uniforms of the kept rows: per row C u1, then C u2
};

Trainer::Trainer(const TrainConfig& config, const DemoDataset& demos, dist::Comm& comm)
    : cfg_(config), comm_(&comm), batch_(std::make_unique<Batch>()) {
  cfg_.validate();
  if (cfg_.batch_size % comm.size() != 0)
    throw std::invalid_argument("train: " + std::to_string(comm.size()) +
                                " data-parallel ranks do not divide TrainConfig.batch_size " +
                                std::to_string(cfg_.batch_size) +
                                " (each rank takes an equal share of every batch)");
  demos.validate("training demonstrations");
  // Episodes to learn from.
  data_.task = demos.task;
  data_.variant = demos.variant;
  data_.obs_names = demos.obs_names;
  data_.act_names = demos.act_names;
  data_.obs_reflection = demos.obs_reflection;
  data_.act_reflection = demos.act_reflection;
  for (const Episode& e : demos.episodes)
    if (!cfg_.only_successful || e.success) data_.episodes.push_back(e);
  if (data_.episodes.empty())
    throw std::invalid_argument("train: no " +
                                std::string(cfg_.only_successful ? "successful " : "") +
                                "episodes in the demonstrations");
  EpisodeSplit split = split_episodes(int(data_.episodes.size()), cfg_.val_fraction, cfg_.seed);

  model_ = std::make_shared<PolicyModel>();
  PolicyModel& m = *model_;
  m.config = cfg_;
  m.task = data_.task;
  m.variant = data_.variant;
  m.obs_names = data_.obs_names;
  m.act_names = data_.act_names;
  m.obs_reflection = data_.obs_reflection;
  m.act_reflection = data_.act_reflection;
  // Normaliser statistics from the training episodes, then normalise the copy in place.
  std::vector<float> all_obs, all_act;
  for (int e : split.train) {
    all_obs.insert(all_obs.end(), data_.episodes[e].obs.begin(), data_.episodes[e].obs.end());
    all_act.insert(all_act.end(), data_.episodes[e].actions.begin(),
                   data_.episodes[e].actions.end());
  }
  const int d_obs = m.obs_dim(), d_act = m.act_dim();
  m.obs_norm = Normalizer::fit(all_obs.data(), int64_t(all_obs.size()) / d_obs, d_obs,
                               m.obs_reflection, cfg_.norm, cfg_.norm_symmetric);
  m.act_norm = Normalizer::fit(all_act.data(), int64_t(all_act.size()) / d_act, d_act,
                               m.act_reflection, cfg_.norm, cfg_.norm_symmetric);
  for (Episode& e : data_.episodes) {
    m.obs_norm.normalize(e.obs.data(), e.obs.data(), e.length);
    m.act_norm.normalize(e.actions.data(), e.actions.data(), e.length);
  }
  WindowSpec spec{cfg_.obs_horizon, cfg_.pred_horizon};
  train_windows_ = std::make_unique<WindowSampler>(data_, split.train, spec);
  if (!split.val.empty()) val_windows_ = std::make_unique<WindowSampler>(data_, split.val, spec);

  m.build_field();
  params_ = m.field->parameters();
  opt_ = std::make_unique<nn::AdamW<float>>(params_,
                                            nn::AdamWOptions{.lr = cfg_.lr,
                                                             .beta1 = cfg_.beta1,
                                                             .beta2 = cfg_.beta2,
                                                             .eps = 1e-8,
                                                             .weight_decay = cfg_.weight_decay});
  ema_ = std::make_unique<nn::EMA<float>>(
      params_, nn::EMAOptions{.power = cfg_.ema_power, .max_decay = cfg_.ema_max_decay});
  schedule_ = std::make_unique<nn::CosineSchedule>(
      nn::CosineScheduleOptions{.base_lr = cfg_.lr,
                                .warmup_steps = std::min(cfg_.warmup_steps, cfg_.steps),
                                .total_steps = cfg_.steps,
                                .min_lr = cfg_.min_lr});
}

Trainer::~Trainer() = default;

double Trainer::lr() const { return schedule_->lr(step_); }

void Trainer::make_batch(uint64_t stream, int64_t index, int B, const WindowSampler& windows,
                         bool allow_symaug, Batch& b, int lo, int hi) {
  const PolicyModel& m = *model_;
  const int O = m.obs_size(), C = m.chunk_size();
  if (hi < 0) hi = B;
  const int R = hi - lo;  // rows kept
  b.B = R;
  b.obs.resize(size_t(R) * O);
  b.a1.resize(size_t(R) * C);
  b.a0.resize(size_t(R) * C);
  b.k.resize(R);
  b.ak.resize(size_t(R) * C);
  b.target.resize(size_t(R) * C);
  // A row outside [lo, hi) is drawn into b.spare and dropped (sized once: no allocation per step).
  b.spare.resize(size_t(O) + size_t(C));
  float* const spare_obs = b.spare.data();
  float* const spare_a = spare_obs + O;
  b.u.resize(size_t(R) * 2 * C);
  nn::Rng rng(mix_seed(cfg_.seed, stream, uint64_t(index)));
  const bool symaug = allow_symaug && cfg_.method == Method::kSymAug;
  const bool offline = cfg_.symaug_mode == "offline";
  const int64_t n = windows.size();
  const eq::SignedPerm obs_rep = m.obs_rep(), chunk_rep = m.chunk_rep();
  b.tmp.resize(size_t(std::max(O, C)));
  std::vector<float>& tmp = b.tmp;
  // The draws, in the order of the stream: per row the window, the reflection, the time and the
  // noise's uniforms. The noise itself (Box-Muller: a log, a cos and a sqrt per entry, most of
  // this function's time) is computed after, over the kept rows in parallel and vectorised
  // (common/fast_normal.h: within an ulp of symflow::standard_normal's libm values).
  for (int i = 0; i < B; ++i) {
    const bool keep = i >= lo && i < hi;
    const size_t r = keep ? size_t(i - lo) : 0;
    float* o = keep ? &b.obs[r * O] : spare_obs;
    float* a = keep ? &b.a1[r * C] : spare_a;
    bool flip = false;
    if (symaug && offline) {
      // The doubled data set: windows n..2n-1 are the reflected copies.
      int64_t j = int64_t(rng() % uint64_t(2 * n));
      windows.get(j % n, o, a);
      flip = j >= n;
    } else {
      windows.get(int64_t(rng() % uint64_t(n)), o, a);
      if (symaug) flip = nn::uniform01(rng) < 0.5;
    }
    if (flip) {
      obs_rep.apply(o, tmp.data());
      std::copy(tmp.begin(), tmp.begin() + O, o);
      chunk_rep.apply(a, tmp.data());
      std::copy(tmp.begin(), tmp.begin() + C, a);
    }
    float k;
    if (cfg_.time_sampling == "beta") {
      // u ~ Beta(1.5, 1) by inversion of its CDF u^1.5; k = 0.999 (1 - u) as pi0.
      double u = std::pow(nn::uniform01(rng), 1.0 / 1.5);
      k = float(0.999 * (1.0 - u));
    } else {
      k = float(nn::uniform01(rng));
    }
    if (keep) {
      b.k[r] = k;
      double* u1 = &b.u[r * 2 * C];
      double* u2 = u1 + C;
      for (int c = 0; c < C; ++c) {  // as symflow::standard_normal draws them
        u1[c] = 1.0 - nn::uniform01(rng);
        u2[c] = nn::uniform01(rng);
      }
    } else {
      rng.discard(2 * uint64_t(C));
    }
  }
#pragma omp parallel for schedule(static) if (int64_t(R) * C >= 4096)
  for (int r = 0; r < R; ++r) {
    const double* u1 = &b.u[size_t(r) * 2 * C];
    const double* u2 = u1 + C;
    const float k = b.k[r];
    const float* a = &b.a1[size_t(r) * C];
    float* a0_row = &b.a0[size_t(r) * C];
    float* ak_row = &b.ak[size_t(r) * C];
    float* target_row = &b.target[size_t(r) * C];
    for (int c = 0; c < C; ++c) {
      const float a0 = float(symflow::fast_box_muller(u1[c], u2[c]));
      a0_row[c] = a0;
      ak_row[c] = (1.0f - k) * a0 + k * a[c];
      target_row[c] = a[c] - a0;
    }
  }
  if (cfg_.method == Method::kEquivReg) {
    b.obs_g.resize(b.obs.size());
    b.ak_g.resize(b.ak.size());
    for (int i = 0; i < R; ++i) {
      obs_rep.apply(&b.obs[size_t(i) * O], &b.obs_g[size_t(i) * O]);
      chunk_rep.apply(&b.ak[size_t(i) * C], &b.ak_g[size_t(i) * C]);
    }
  }
}

// Records the loss of batch b on the tape and returns its value; the loss Var is the tape's last
// node. With `with_reg` (training an equivreg run) the consistency term is added.
double Trainer::record_loss(const Batch& b, bool with_reg) {
  const PolicyModel& m = *model_;
  const int B = b.B, O = m.obs_size(), C = m.chunk_size();
  ad::Var<float> target = tape_.constant(b.target.data(), {B, C});
  if (!with_reg) {
    ad::Var<float> v =
        m.field->forward(tape_.input(b.obs.data(), {B, O}), tape_.input(b.ak.data(), {B, C}),
                         tape_.input(b.k.data(), {B}));
    ad::Var<float> loss = ad::mse(v, target);
    loss_var_ = loss;
    last_fm_ = tape_.item(loss);
    last_eq_ = 0;
    return last_fm_;
  }
  // [x; g x], [a_k; g a_k], [k; k] in one forward pass.
  ad::Var<float> obs =
      ad::concat({tape_.input(b.obs.data(), {B, O}), tape_.input(b.obs_g.data(), {B, O})}, 0);
  ad::Var<float> ak =
      ad::concat({tape_.input(b.ak.data(), {B, C}), tape_.input(b.ak_g.data(), {B, C})}, 0);
  ad::Var<float> kk = tape_.input(b.k.data(), {B});
  ad::Var<float> v2 = m.field->forward(obs, ak, ad::concat({kk, kk}, 0));
  ad::Var<float> v = ad::slice(v2, 0, 0, B), vg = ad::slice(v2, 0, B, B);
  ad::Var<float> fm_loss = ad::mse(v, target);
  // ||g v(a, x, k) - v(g a, g x, k)||^2
  ad::Var<float> eq_loss = consistency_loss(v, vg, m.chunk_rep(), cfg_.equivreg_stop_grad);
  ad::Var<float> loss = ad::add(fm_loss, ad::scale(eq_loss, cfg_.equivreg_lambda));
  loss_var_ = loss;
  last_fm_ = tape_.item(fm_loss);
  last_eq_ = tape_.item(eq_loss);
  return tape_.item(loss);
}

void Trainer::reduce_over_ranks(double rows_fraction) {
  // The local loss is the mean over this rank's rows: scaled by rows / B and summed over the
  // ranks, loss and gradients are those of the mean over the global batch.
  size_t n = 0;
  for (const ad::Param<float>* p : params_) n += size_t(p->grad.numel());
  flat_.resize(n + 2);
  const float f = float(rows_fraction);
  size_t off = 0;
  for (const ad::Param<float>* p : params_) {
    const float* g = p->grad.data();
    for (int64_t i = 0; i < p->grad.numel(); ++i) flat_[off + size_t(i)] = g[i] * f;
    off += size_t(p->grad.numel());
  }
  flat_[n] = float(last_fm_ * rows_fraction);
  flat_[n + 1] = float(last_eq_ * rows_fraction);
  comm_->allreduce_sum(flat_.data(), int64_t(flat_.size()));
  off = 0;
  for (ad::Param<float>* p : params_) {
    std::copy(flat_.begin() + ptrdiff_t(off), flat_.begin() + ptrdiff_t(off + p->grad.numel()),
              p->grad.data());
    off += size_t(p->grad.numel());
  }
  last_fm_ = flat_[n];
  last_eq_ = flat_[n + 1];
}

double Trainer::step() {
  const int64_t s = step_;
  const int ranks = comm_->size();
  const bool with_reg = cfg_.method == Method::kEquivReg;
  opt_->zero_grad();
  tape_.clear();
  tape_.set_grad_enabled(true);
  double loss;
  if (ranks == 1) {
    make_batch(kTrainStream, s, cfg_.batch_size, *train_windows_, true, *batch_);
    loss = record_loss(*batch_, with_reg);
  } else {
    const int per = cfg_.batch_size / ranks, lo = comm_->rank() * per;
    make_batch(kTrainStream, s, cfg_.batch_size, *train_windows_, true, *batch_, lo, lo + per);
    record_loss(*batch_, with_reg);
    // A non-finite local loss makes the summed loss non-finite on every rank, so every rank
    // stops below together (one rank throwing alone would leave the others in the allreduce).
    tape_.backward(loss_var_);
    reduce_over_ranks(double(per) / double(cfg_.batch_size));
    loss = with_reg ? last_fm_ + cfg_.equivreg_lambda * last_eq_ : last_fm_;
  }
  if (!std::isfinite(loss)) {
    std::ostringstream os;
    os << "training diverged: the loss is " << loss << " at step " << s
       << " (try a lower lr or stronger gradient clipping)";
    throw std::runtime_error(os.str());
  }
  if (ranks == 1) tape_.backward(loss_var_);
  try {
    last_gn_ =
        cfg_.grad_clip > 0 ? nn::clip_grad_norm(params_, cfg_.grad_clip) : nn::grad_norm(params_);
  } catch (const std::exception& e) {
    throw std::runtime_error("training diverged at step " + std::to_string(s) + ": " + e.what());
  }
  if (!std::isfinite(last_gn_))
    throw std::runtime_error("training diverged: the gradient norm is not finite at step " +
                             std::to_string(s));
  opt_->set_lr(schedule_->lr(s));
  opt_->step();
  ema_->update();
  ++step_;
  return loss;
}

double Trainer::validation_loss() {
  if (!val_windows_ || val_windows_->size() == 0) return -1;
  // record_loss() sets the last loss parts; they stay the last training step's (the log records
  // of a validation step used to carry the validation batch's loss as fm_loss and 0 as eq_loss).
  const double fm = last_fm_, eq = last_eq_;
  auto restore = [&] {
    ema_->swap_with_params();
    last_fm_ = fm;
    last_eq_ = eq;
  };
  ema_->swap_with_params();
  double sum = 0;
  const int batches = 4;
  Batch b;
  try {
    for (int i = 0; i < batches; ++i) {
      make_batch(kValStream, i, std::min<int64_t>(cfg_.batch_size, 256), *val_windows_, false, b);
      tape_.clear();
      tape_.set_grad_enabled(false);
      sum += record_loss(b, false);
    }
  } catch (...) {
    restore();
    throw;
  }
  tape_.set_grad_enabled(true);
  restore();
  return sum / batches;
}

uint64_t Trainer::parameter_hash() const {
  Fingerprint f;  // over the parameters' bytes, in order
  for (const ad::Param<float>* p : params_)
    f.add_bytes(p->value.data(), size_t(p->value.numel()) * sizeof(float));
  return f.value();
}

void Trainer::save(const std::string& run_dir) {
  if (comm_->size() > 1) {
    if (!dist::same_on_all_ranks(*comm_, int64_t(parameter_hash())))
      throw std::runtime_error("data-parallel training: the " + std::to_string(comm_->size()) +
                               " ranks hold different parameters at step " +
                               std::to_string(step_) +
                               " (the allreduce did not give every rank the same sum)");
    if (!comm_->is_root()) return;
  }
  fs::create_directories(run_dir);
  nlohmann::json j = model_->to_json();
  write_file_atomic((fs::path(run_dir) / "config.json").string(), j.dump(2) + "\n");
  nn::Metadata meta{{"step", std::to_string(step_)}, {"config", j.dump()}};
  eq::add_basis_fingerprints(*model_->field, meta);
  nn::save_checkpoint<float>((fs::path(run_dir) / "checkpoint.safetensors").string(), params_,
                             opt_.get(), ema_.get(), meta);
}

void Trainer::load(const std::string& run_dir) {
  const std::string cfg_path = (fs::path(run_dir) / "config.json").string();
  std::ifstream f(cfg_path);
  if (!f) throw std::runtime_error(cfg_path + ": cannot open");
  nlohmann::json saved;
  try {
    saved = nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(cfg_path + ": " + e.what());
  }
  nlohmann::json now = model_->to_json();
  for (auto it = now.begin(); it != now.end(); ++it) {
    if (!saved.contains(it.key()) || saved[it.key()] != it.value()) {
      std::string detail = it.key();
      if (it.key() == "train" && saved.contains("train"))
        for (auto f2 = it->begin(); f2 != it->end(); ++f2)
          if (!saved["train"].contains(f2.key()) || saved["train"][f2.key()] != f2.value())
            detail =
                "train." + f2.key() + " (saved " +
                (saved["train"].contains(f2.key()) ? saved["train"][f2.key()].dump() : "none") +
                ", now " + f2.value().dump() + ")";
      throw std::runtime_error(cfg_path + ": cannot resume: the run was made with a different " +
                               detail + "; use a new run folder");
    }
  }
  const std::string ckpt = (fs::path(run_dir) / "checkpoint.safetensors").string();
  nn::Metadata meta = nn::load_checkpoint<float>(ckpt, params_, opt_.get(), ema_.get());
  eq::check_basis_fingerprints(*model_->field, meta, ckpt);
  // The step the checkpoint was written at: a non-negative integer, not past the configured end.
  const auto it = meta.find("step");
  const std::string step = it == meta.end() ? "" : it->second;
  if (step.empty() || step.find_first_not_of("0123456789") != std::string::npos ||
      step.size() > 18 || std::stoll(step) > cfg_.steps)
    throw std::runtime_error(ckpt + ": metadata 'step' is '" + step + "', expected a step in [0, " +
                             std::to_string(cfg_.steps) + "]");
  step_ = std::stoll(step);
}

std::shared_ptr<PolicyModel> Trainer::ema_model() const {
  auto m = std::make_shared<PolicyModel>();
  m->config = model_->config;
  m->task = model_->task;
  m->variant = model_->variant;
  m->obs_names = model_->obs_names;
  m->act_names = model_->act_names;
  m->obs_reflection = model_->obs_reflection;
  m->act_reflection = model_->act_reflection;
  m->obs_norm = model_->obs_norm;
  m->act_norm = model_->act_norm;
  m->build_field();
  ema_->copy_to(m->field->parameters());
  return m;
}

TrainResult train(const TrainConfig& config, const DemoDataset& demos, const std::string& run_dir,
                  const TrainOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  const int saved_threads = omp_get_max_threads();
  omp_set_num_threads(config.threads);
  struct RestoreThreads {
    int n;
    ~RestoreThreads() { omp_set_num_threads(n); }
  } restore{saved_threads};

  dist::Comm& comm = options.comm ? *options.comm : dist::serial();
  const bool root = comm.is_root();
  Trainer trainer(config, demos, comm);
  if (root) fs::create_directories(run_dir);
  const std::string ckpt = (fs::path(run_dir) / "checkpoint.safetensors").string();
  const std::string metrics_path = (fs::path(run_dir) / "metrics.jsonl").string();
  // Every rank decides from the same file (rank 0 writes nothing before the first step).
  const bool resume = options.resume && fs::exists(ckpt);
  if (resume) trainer.load(run_dir);
  // The last logged loss and validation loss of the resumed part: what a call with no step
  // left to do reports (a run resumed after its last checkpoint, e.g. killed while evaluating).
  double resumed_loss = 0, resumed_val = -1;
  if (!root) {
    // Rank 0 keeps the run folder; the others only compute their share of every step.
  } else if (resume) {
    // Drop metric records past the checkpoint (they will be written again).
    std::ifstream in(metrics_path);
    std::string line, kept;
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      auto j = nlohmann::json::parse(line, nullptr, false);
      if (!j.is_discarded() && j.value("step", int64_t(0)) <= trainer.steps_done()) {
        kept += line + "\n";
        if (j.contains("loss") && j["loss"].is_number()) resumed_loss = j["loss"].get<double>();
        if (j.contains("val_loss") && j["val_loss"].is_number())
          resumed_val = j["val_loss"].get<double>();
      }
    }
    in.close();
    write_file_atomic(metrics_path, kept);
  } else {
    write_file_atomic(metrics_path, "");
  }
  std::ofstream metrics;
  if (root) metrics.open(metrics_path, std::ios::app);

  const int64_t end =
      options.stop_after >= 0 ? std::min(options.stop_after, config.steps) : config.steps;
  const bool progress = options.progress && root;
  const bool tty = progress && isatty(fileno(stderr));
  const int64_t start = trainer.steps_done();
  double period_loss = 0, last_period_loss = resumed_loss;
  int64_t period_n = 0;
  TrainResult r;
  r.run_dir = run_dir;
  r.val_loss = resumed_val;
  auto last_draw = std::chrono::steady_clock::now();
  while (trainer.steps_done() < end) {
    const double loss = trainer.step();
    period_loss += loss;
    ++period_n;
    const int64_t s = trainer.steps_done();
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double sps = double(s - start) / std::max(elapsed, 1e-9);
    const double eta = double(end - s) / std::max(sps, 1e-9);
    const bool log_now = s % config.log_every == 0 || s == end;
    const bool val_now = (config.val_every > 0 && s % config.val_every == 0) || s == config.steps;
    double val = -2;
    if (val_now) val = trainer.validation_loss();
    if (log_now || val_now) {
      last_period_loss = period_loss / double(std::max<int64_t>(period_n, 1));
      nlohmann::json rec = {{"step", s},
                            {"loss", last_period_loss},
                            {"fm_loss", trainer.last_fm_loss()},
                            {"eq_loss", trainer.last_eq_loss()},
                            {"grad_norm", trainer.last_grad_norm()},
                            {"lr", trainer.lr()},
                            {"steps_per_s", sps}};
      if (val > -2) rec["val_loss"] = val;
      if (comm.size() > 1) rec["ranks"] = comm.size();
      if (root) metrics << rec.dump() << "\n" << std::flush;
      if (progress && !tty) {
        std::fprintf(stderr, "step %lld/%lld loss %.5f%s lr %.2e %.1f steps/s eta %s\n",
                     static_cast<long long>(s), static_cast<long long>(config.steps),
                     last_period_loss, val > -2 ? (" val " + std::to_string(val)).c_str() : "",
                     trainer.lr(), sps, format_duration(eta).c_str());
      }
      period_loss = 0;
      period_n = 0;
    }
    if (tty) {
      auto now = std::chrono::steady_clock::now();
      if (std::chrono::duration<double>(now - last_draw).count() > 0.1 || s == end) {
        last_draw = now;
        const int width = 30;
        int filled = int(double(s) / double(config.steps) * width);
        std::string bar(filled, '#');
        bar += std::string(width - filled, '.');
        std::fprintf(stderr, "\r[%s] %lld/%lld loss %.5f %.1f steps/s ETA %s   ", bar.c_str(),
                     static_cast<long long>(s), static_cast<long long>(config.steps), loss, sps,
                     format_duration(eta).c_str());
        if (s == end) std::fprintf(stderr, "\n");
      }
    }
    if (val > -2) r.val_loss = val;
    if (s % config.checkpoint_every == 0 || s == end) trainer.save(run_dir);
  }
  if (trainer.steps_done() == start) trainer.save(run_dir);  // nothing to do: still a run folder
  r.steps = trainer.steps_done();
  r.final_loss = last_period_loss;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.steps_per_second = double(r.steps - start) / std::max(r.seconds, 1e-9);
  return r;
}

TrainResult train(const TrainConfig& config, const std::string& dataset_path,
                  const std::string& run_dir, const TrainOptions& options) {
  return train(config, load_dataset(dataset_path), run_dir, options);
}

}  // namespace symflow::fm
