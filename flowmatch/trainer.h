// Training a flow-matching policy: one of the four methods, AdamW with a cosine schedule and
// warm-up, EMA weights (used for validation and evaluation), global-norm gradient clipping,
// seeded and deterministic, with atomic checkpoints and exact resume.
//
// The batch of step s is drawn from a generator seeded by (config.seed, s) alone, so a run
// resumed from the checkpoint of step s continues exactly as the uninterrupted run would
// (same thread count). A NaN or Inf loss stops training with an error naming the step.
//
// Example (what `symflow train` does):
//   fm::DemoDataset demos = fm::load_dataset("box_lift_e.h5");
//   fm::TrainConfig cfg = fm::TrainConfig::preset("quick");
//   cfg.method = fm::Method::kSymAug;
//   fm::TrainResult r = fm::train(cfg, demos, "runs/box_lift_symaug");
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "autodiff/tape.h"
#include "flowmatch/config.h"
#include "flowmatch/dataset.h"
#include "flowmatch/policy.h"
#include "flowmatch/windows.h"
#include "nn/optim.h"

namespace symflow::fm {

struct TrainOptions {
  bool resume = true;       // continue from <run_dir>/checkpoint.safetensors when it exists
  int64_t stop_after = -1;  // stop (and checkpoint) once this many steps are done; -1 = all
  bool progress = true;     // progress bar on a terminal, plain log lines otherwise (stderr)
};

struct TrainResult {
  std::string run_dir;
  int64_t steps = 0;            // steps done in total (including resumed ones)
  double final_loss = 0;        // mean training loss over the last log period
  double val_loss = -1;         // flow-matching loss of the EMA weights on held-out episodes
                                // (-1 without validation episodes)
  double seconds = 0;           // wall time of this call
  double steps_per_second = 0;  // of this call
};

// Trains on `demos` and writes the run folder (see policy.h for its contents).
TrainResult train(const TrainConfig& config, const DemoDataset& demos, const std::string& run_dir,
                  const TrainOptions& options = {});
// The same, loading the demonstrations from an HDF5 file.
TrainResult train(const TrainConfig& config, const std::string& dataset_path,
                  const std::string& run_dir, const TrainOptions& options = {});

// The training state, step by step (train() drives it; benchmarks and tests use it directly).
class Trainer {
 public:
  Trainer(const TrainConfig& config, const DemoDataset& demos);
  ~Trainer();

  // One optimisation step with the batch of step number step(); returns its loss.
  double step();
  int64_t steps_done() const { return step_; }
  // The last step's loss parts (flow matching, consistency term; 0 unless equivreg).
  double last_fm_loss() const { return last_fm_; }
  double last_eq_loss() const { return last_eq_; }
  double last_grad_norm() const { return last_gn_; }
  double lr() const;
  // Flow-matching loss of the EMA weights on fixed batches of the validation episodes
  // (-1 if there are none).
  double validation_loss();

  // Writes config.json and checkpoint.safetensors into run_dir (each atomically).
  void save(const std::string& run_dir);
  // Restores the state saved by save() into this trainer (same config and data required).
  void load(const std::string& run_dir);

  const PolicyModel& model() const { return *model_; }
  std::shared_ptr<const PolicyModel> model_ptr() const { return model_; }
  // A copy of the model with the EMA weights, for a Policy.
  std::shared_ptr<PolicyModel> ema_model() const;

 private:
  struct Batch;
  void make_batch(uint64_t stream, int64_t index, int B, const WindowSampler& windows,
                  bool allow_symaug, Batch& out);
  double record_loss(const Batch& b, bool with_reg);

  TrainConfig cfg_;
  std::shared_ptr<PolicyModel> model_;
  DemoDataset data_;  // normalised copy of the training demonstrations
  std::unique_ptr<WindowSampler> train_windows_, val_windows_;
  nn::ParamList<float> params_;
  std::unique_ptr<nn::AdamW<float>> opt_;
  std::unique_ptr<nn::EMA<float>> ema_;
  std::unique_ptr<nn::CosineSchedule> schedule_;
  std::unique_ptr<Batch> batch_;
  ad::Tape<float> tape_;
  ad::Var<float> loss_var_;  // the loss recorded by the last record_loss()
  int64_t step_ = 0;
  double last_fm_ = 0, last_eq_ = 0, last_gn_ = 0;
};

}  // namespace symflow::fm
