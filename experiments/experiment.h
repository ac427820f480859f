// The shared machinery of the paper's experiments: budgets, the demonstration cache, and one
// "cell" = (task, variant, demonstrations, method, training seed) -> train -> evaluate in e and
// in g_r. Each table or figure is a short source file (table1.cc, sample_efficiency.cc, ...)
// that lists its cells and turns their results into a table and a figure, the way a researcher
// would write their own experiment against the library.
//
//   exp::Experiment x("results/table1", exp::Budget::named("quick"));
//   exp::CellResult r = x.run_cell({"box_lift", "", fm::ConfigSet::kE, 50, fm::Method::kSymAug, 0});
//   std::printf("e %.2f  g_r %.2f\n", r.e.success_rate, r.gr.success_rate);
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/dist.h"
#include "experiments/report.h"
#include "flowmatch/collect.h"
#include "flowmatch/config.h"
#include "flowmatch/evaluate.h"

namespace symflow::exp {

// What a budget sets beyond the TrainConfig preset of the same name.
struct Budget {
  std::string name;          // smoke, quick, paper
  int demos = 100;           // demonstrations per data set (Table I, can_in_bowl, spatial)
  std::vector<int> demo_counts;  // the sample-efficiency sweep
  int seeds = 3;             // training seeds per cell
  int eval_episodes = 50;    // rollouts per configuration per seed
  int render_episodes = 1;   // rendered policy rollouts per configuration (first seed only)
  std::vector<std::string> methods = {"baseline", "symaug", "equivreg", "equivnet"};
  // The tasks to run (`reproduce --tasks`): a subset of each experiment's own; empty: all.
  // Like `methods`, a selection, not part of the protocol: a resumed run may select others
  // and reuses the cells it shares with the earlier one (protocol_json()).
  std::vector<std::string> tasks;
  // TrainConfig fields set for every cell on top of the preset (and Push-T's recipe), e.g.
  // {"arch": "mlp"} for the MLP rows of the architecture ablation (`symflow reproduce --set`;
  // an "arch" here selects that network's preset, fm::TrainConfig::preset). A cell's method and
  // seed are its own.
  nlohmann::json train_overrides = nlohmann::json::object();

  // Push-T's recipe (reproduce pusht, docs/pusht.md): its own data sets and network. The other
  // tasks use the fields above and the TrainConfig preset of the budget's name.
  struct PushT {
    int demos = 100;                // the zero-shot data set (e only)
    std::vector<int> demo_counts;   // the sample-efficiency sweep (e and g_r)
    double action_noise = 0.0;      // DART noise of the collection (fm::CollectOptions), px
    // Its network and training: fm::pusht_recipe(name) over the preset, which
    // fm::TrainConfig::preset(name, "pusht") applies (to_json records it as "train").
  } pusht;

  // The evaluation episodes of training seed s: kEvalSeedOffset + s * kEvalSeedStride + i,
  // i < eval_episodes (fm::EvalOptions::seed = eval_seed(s)). Every method trained with seed s
  // meets the same episodes (the paired comparisons), and every training seed other ones; each
  // episode runs in e and as its mirror twin in g_r (fm::evaluate_twins).
  static constexpr uint64_t kEvalSeedStride = 10000;
  static uint64_t eval_seed(uint64_t training_seed) { return training_seed * kEvalSeedStride; }

  static Budget named(const std::string& name);  // throws on an unknown name
  nlohmann::json to_json() const;
  // to_json() without the selections (methods, tasks): what a resumed cell must agree with.
  nlohmann::json protocol_json() const;
  // experiment_tasks(experiment) in its order, filtered by `tasks` (all when it is empty); may
  // be empty when `tasks` names none of them.
  std::vector<std::string> select_tasks(const std::string& experiment) const;
};

// The tasks of an experiment of `symflow reproduce` (experiments() below), in the order it runs
// them; throws std::invalid_argument, naming the experiments, on another name.
const std::vector<std::string>& experiment_tasks(const std::string& experiment);

// How the cells of an experiment are shared over the ranks of a group (run_experiment()).
//  - kAll: this process runs every cell and writes every output (a serial run).
//  - kWork: every rank runs the cells it takes and writes their cell files; tables, figures and
//    logs are not written. The distinct cells are handed out in the order the experiment lists
//    them, each to the first rank that asks for one (a dist::WorkCounter): a rank that finishes
//    a cell takes the next one no rank has taken, so the ranks stay busy however unequal the
//    cells' costs (an equivreg training costs twice a baseline one).
//  - kReport: rank 0 alone reads every cell file and writes the tables, figures, metrics.jsonl
//    and data.jsonl, in the order the experiment lists its cells.
// The result of a cell depends on its identity only (task, variant, data, method, seed), so a
// serial run and a run over N ranks write the same files, timings apart.
enum class Pass { kAll, kWork, kReport };

// What a sweep did (read by run_experiment()).
struct SweepStats {
  int cells_run = 0;      // trained and evaluated now
  int cells_resumed = 0;  // read from a cell file of an earlier, interrupted run
  std::vector<std::string> failed;  // "<run name>: <error>"
};

struct Sweep {
  dist::Comm* comm = nullptr;  // null: this process alone
  Pass pass = Pass::kAll;
  int threads = 0;             // training and evaluation threads per process (0: the preset's)
  SweepStats* stats = nullptr;
  double started = -1;  // steady-clock seconds at the start of the sweep (-1: at construction)
};

struct CellSpec {
  std::string task;
  std::string variant;  // "" = the task's default
  fm::ConfigSet demo_configs = fm::ConfigSet::kE;
  int demos = 100;
  fm::Method method = fm::Method::kBaseline;
  uint64_t seed = 0;  // training seed; also selects the evaluation seeds

  std::string data_name() const;  // e.g. "box_lift-default-e-100"
  std::string run_name() const;   // e.g. "box_lift-default-e-100/symaug/seed0"
};

struct CellResult {
  CellSpec spec;
  fm::EvalResult e, gr;     // the same episodes: gr[i] is the mirror twin of e[i]
  fm::TwinAgreement twins;  // how closely the g_r rollouts mirrored the e ones
  double train_seconds = 0, eval_seconds = 0;
  double final_loss = 0;
  double expert_success = 0;  // of the demonstrations the cell trained on
  double total() const { return 0.5 * (e.success_rate + gr.success_rate); }
};

class Experiment {
 public:
  // Creates `out_dir` and (unless a work pass) writes <out_dir>/config.json (the budget and the
  // experiment's name) and starts metrics.jsonl and data.jsonl afresh.
  Experiment(std::filesystem::path out_dir, Budget budget, std::string name, Sweep sweep = {});

  const Budget& budget() const { return budget_; }
  const std::filesystem::path& out_dir() const { return out_; }

  // The demonstrations of (task, variant, configs, demos), collected with the scripted expert
  // the first time (seeds 0..demos-1) and cached under <out_dir>/data/.
  std::string dataset(const std::string& task, const std::string& variant, fm::ConfigSet configs,
                      int demos);

  // Trains the cell's policy with the budget's TrainConfig preset, evaluates it on
  // budget().eval_episodes episodes of its training seed (Budget::eval_seed, disjoint from the
  // demonstrations) in e and as their mirror twins in g_r (fm::evaluate_twins), writes
  // the cell file <out_dir>/cells/<run name>.json, appends its record to
  // <out_dir>/metrics.jsonl and, for seed 0, renders rollouts of the policy. A cell whose file
  // exists (an interrupted run started again) is read back instead of run; a file made with
  // another budget or TrainConfig is an error. In a work pass a cell of another rank returns a
  // placeholder (zeros), and a failing cell writes cells/<run name>.error and returns one too.
  CellResult run_cell(const CellSpec& spec);

  // Whether outputs are written (not a work pass): the experiment's tables, figures, printout.
  bool reporting() const { return sweep_.pass != Pass::kWork; }
  // Table::write and plot() into <stem>.*, and a printout on stdout, when reporting().
  void write(const Table& t, const std::filesystem::path& stem) const;
  void plot(const std::filesystem::path& stem, const FigureSpec& fig,
            const std::vector<Series>& series) const;
  void print(const std::string& text) const;

  // The TrainConfig every cell of `task` starts from: fm::TrainConfig::preset(budget, task), the
  // same as `symflow train --budget` on that task's data (clean-chunk output; for "pusht" the
  // Push-T recipe), and the sweep's thread count; config.json's "train" is
  // train_config(<experiment name>) (Push-T's for pusht).
  fm::TrainConfig train_config(const std::string& task = "") const;

  // Elapsed wall time since construction.
  double seconds() const;

 private:
  nlohmann::json compute_cell(const CellSpec& spec, const std::filesystem::path& cell_file);
  nlohmann::json read_cell(const CellSpec& spec, const std::filesystem::path& cell_file) const;
  void log_dataset(const CellSpec& spec);
  // <out_dir>/data/<data_name><ext>: the demonstrations (.h5) and their record (.json).
  std::filesystem::path data_file(const std::string& data_name, const char* ext) const;

  std::filesystem::path out_;
  Budget budget_;
  std::string name_;
  Sweep sweep_;
  double t0_;
  // Work pass: the group's cell counter, whether each listed cell (by run name) is this rank's
  // (its size is the number of distinct cells listed so far) and the index of the last cell
  // this rank took.
  std::unique_ptr<dist::WorkCounter> counter_;
  std::map<std::string, bool> mine_;
  int64_t taken_ = -1;
  std::set<std::string> logged_data_;    // data sets already in data.jsonl
};

// Runs `experiment` (which constructs its Experiment with the Sweep it is given) over the ranks
// of `comm`: a work pass on every rank, then the report pass on rank 0 (with one rank: a single
// kAll pass). If any cell failed, every rank throws dist::CollectiveError listing the failed
// cells after the work pass; the cells that succeeded keep their files, and running the same
// command again resumes from them. `threads`: per process (0: the preset's).
void run_experiment(dist::Comm& comm, int threads,
                    const std::function<void(const Sweep&)>& experiment);

// Mean ± spread over seeds of the cells of one (task, variant, configs, demos, method).
struct Aggregate {
  Spread e, gr, total;
  Spread score_e, score_gr;  // mean episode score (fm::EvalResult::mean_score)
};
Aggregate aggregate(const std::vector<CellResult>& cells);

// The cells of one (data set, method) over its training seeds, for statistics_table().
struct StatGroup {
  std::string data;    // the row's data label (task, variant, demonstrations)
  std::string method;
  std::vector<CellResult> cells;  // one per training seed
};
// The statistics a reviewer expects, one row per group (docs/results.md, "Statistics"):
//  - successes pooled over seeds in e and in g_r, with Wilson 95 % intervals, and the mean and
//    sample standard deviation over seeds;
//  - the exact (binomial) McNemar test of e against g_r over the twin pairs (every seed's
//    episode i in e against its mirror twin), and the Wilcoxon signed-rank test of their
//    episode scores (stats::wilcoxon_signed_rank_p; Push-T's coverage score);
//  - the exact McNemar test of the method against the group of the same data whose method is
//    "baseline", in e and in g_r, over the pairs (seed, episode): both policies of a seed meet
//    the same episodes (Budget::eval_seed); and the same against "symaug", the paper's claim
//    of extra gains of equivreg and equivnet over augmentation alone ("-" where the reference
//    group is the row itself, missing, or on other seeds);
//  - the twins' agreement: episodes whose outcomes agree, whose trajectories stay within the
//    tolerance, and the median over episodes of the largest observation deviation.
// A group whose cells are placeholders (another rank's) is skipped.
Table statistics_table(const std::vector<StatGroup>& groups);

// How render_policy_rollout() draws: frames of `size` x `size` pixels, at most `max_frames` of
// the episode's frames kept, evenly spaced (software rendering costs tens of ms a frame); the PNG
// strip shows `strip` of them, `columns` a row (0: one row); the GIF plays `fps` frames a second
// (0: the kept frames at the episode's own pace, 1 / (control_dt x the spacing)).
struct RenderOptions {
  int size = 192;
  int max_frames = 60;
  int strip = 8;
  int columns = 0;
  double fps = 0.0;
};

// Renders one rollout of a trained policy (run folder) to <prefix>.gif and <prefix>.png.
// The noise generator is seeded with `seed`, mirrored in g_r (Policy::reset's mirror_noise), so
// the g_r render of a seed is the mirror twin of its e render. Returns whether it succeeded.
bool render_policy_rollout(const std::string& run_dir, sims::MirrorSide config, uint64_t seed,
                           const std::string& prefix, const RenderOptions& opt = {});

// The experiments of the paper; each writes its tables, figures and renders under `out_dir`.
// `sweep`: how the cells are shared over ranks (run_experiment()); the default runs them all here.
void run_table1(const std::filesystem::path& out_dir, const Budget& budget, const Sweep& sweep = {});
void run_sample_efficiency(const std::filesystem::path& out_dir, const Budget& budget,
                           const Sweep& sweep = {});
void run_spatial(const std::filesystem::path& out_dir, const Budget& budget, const Sweep& sweep = {});
void run_can_in_bowl(const std::filesystem::path& out_dir, const Budget& budget,
                     const Sweep& sweep = {});
void run_pusht(const std::filesystem::path& out_dir, const Budget& budget, const Sweep& sweep = {});

// One experiment of `symflow reproduce`: its name, its tasks in the order it runs them, and the
// function that runs it.
struct ExperimentInfo {
  std::string name;
  std::vector<std::string> tasks;
  void (*run)(const std::filesystem::path&, const Budget&, const Sweep&);
};
// Every experiment, in the order `reproduce all` runs them (table1, sample-efficiency, spatial,
// can-in-bowl, pusht).
const std::vector<ExperimentInfo>& experiments();

}  // namespace symflow::exp

namespace symflow::exp {

// Success (mean of e and g_r) against the number of demonstrations, for every method of the
// budget: runs the cells, writes <stem>.md/.csv/.json and the figure <stem>.png/.svg, and
// returns the table. `with_score` adds the mean episode score (Push-T's coverage) to every cell
// as "(score e / g_r)".
Table demo_sweep(Experiment& x, const std::string& task, const std::string& variant,
                 fm::ConfigSet configs, const std::vector<int>& counts,
                 const std::filesystem::path& stem, const std::string& title,
                 bool with_score = false);

// One data set per row, every method as columns "<method> e / g_r": a zero-shot or
// fixed-data comparison. Writes <stem>.* and a bar figure. `with_score` adds the columns
// "<method> score e" and "<method> score g_r" (mean episode score).
Table method_comparison(Experiment& x, const std::vector<CellSpec>& datasets,
                        const std::vector<std::string>& row_labels,
                        const std::filesystem::path& stem, const std::string& title,
                        bool with_score = false);

}  // namespace symflow::exp
