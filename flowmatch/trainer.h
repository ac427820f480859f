// Training a flow-matching policy: one of the four methods, AdamW with a cosine schedule and
// warm-up, EMA weights (used for validation and evaluation), global-norm gradient clipping,
// seeded and deterministic, with atomic checkpoints and exact resume.
//
// The batch of step s is drawn from a generator seeded by (config.seed, s) alone, so a run
// resumed from the checkpoint of step s continues exactly as the uninterrupted run would
// (same thread count). A NaN or Inf loss stops training with an error naming the step.
//
// Data-parallel (TrainOptions::comm, e.g. `mpirun -np N symflow train`): every rank draws the same
// global batch of step s, keeps rows [r B/N, (r+1) B/N) of it, and the gradients of the global
// mean loss are summed over the ranks with one allreduce per step over a flat buffer (the loss
// parts ride along at its end). Every rank then takes the same optimiser step; rank 0 writes the
// run folder. The result depends on the global batch and the rank count only; with one rank it
// is the serial trainer, bit for bit (no reduction is made). N must divide batch_size; a
// checkpoint resumes under any such N.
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
#include "common/dist.h"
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
  // The ranks that share each batch (data-parallel); null = this process alone. Only rank 0
  // writes the run folder and prints progress.
  dist::Comm* comm = nullptr;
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
  // `comm`: the ranks that share each batch (see the top of this file); it must outlive the
  // trainer. Throws if its size does not divide config.batch_size.
  Trainer(const TrainConfig& config, const DemoDataset& demos, dist::Comm& comm = dist::serial());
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
  // (-1 if there are none). Leaves last_fm_loss() and last_eq_loss() the last step's.
  double validation_loss();

  // Writes config.json and checkpoint.safetensors into run_dir (each atomically); with several
  // ranks only rank 0 writes, after checking that every rank holds the same parameters.
  void save(const std::string& run_dir);
  // A 64-bit hash of the parameter bits (every rank of a data-parallel run must agree on it).
  uint64_t parameter_hash() const;
  // Restores the state saved by save() into this trainer (same config and data required).
  void load(const std::string& run_dir);

  const PolicyModel& model() const { return *model_; }
  std::shared_ptr<const PolicyModel> model_ptr() const { return model_; }
  // A copy of the model with the EMA weights, for a Policy.
  std::shared_ptr<PolicyModel> ema_model() const;

 private:
  struct Batch;
  // Rows [lo, hi) of the batch (index, B): every row's random draws are made, so the rows kept
  // are those of the whole batch whatever the range (hi = -1: all of it).
  void make_batch(uint64_t stream, int64_t index, int B, const WindowSampler& windows,
                  bool allow_symaug, Batch& out, int lo = 0, int hi = -1);
  // Sums the gradients and loss parts over the ranks (data-parallel steps only).
  void reduce_over_ranks(double rows_fraction);
  double record_loss(const Batch& b, bool with_reg);

  TrainConfig cfg_;
  dist::Comm* comm_;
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
  std::vector<float> flat_;  // gradients and loss parts of a data-parallel step
  int64_t step_ = 0;
  double last_fm_ = 0, last_eq_ = 0, last_gn_ = 0;
};

}  // namespace symflow::fm
