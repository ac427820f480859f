#include "experiments/experiment.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <tuple>

#include "common/stats.h"
#include "flowmatch/policy.h"
#include "flowmatch/trainer.h"
#include "sims/video.h"

namespace symflow::exp {

namespace fs = std::filesystem;

static double now_seconds() {
  using clock = std::chrono::steady_clock;
  return std::chrono::duration<double>(clock::now().time_since_epoch()).count();
}

Budget Budget::named(const std::string& name) {
  Budget b;
  b.name = name;
  if (name == "smoke") {
    // Proves the pipeline end to end; the numbers mean nothing.
    b.demos = 3;
    b.demo_counts = {3};
    b.seeds = 1;
    b.eval_episodes = 2;
    b.render_episodes = 1;
    b.pusht.demos = 3;
    b.pusht.demo_counts = {3};
  } else if (name == "quick") {
    // The qualitative picture of Table I within about half an hour on 2 cores.
    b.demos = 50;
    b.demo_counts = {10, 25, 50};
    b.seeds = 3;
    b.eval_episodes = 20;
    b.render_episodes = 1;
    b.pusht.demos = 1000;
    b.pusht.demo_counts = {100, 300, 1000};
    b.pusht.action_noise = 0.0;
  } else if (name == "paper") {
    // The paper's protocol: 3 seeds, 50 rollouts in e and 50 in g_r per seed.
    b.demos = 100;
    b.demo_counts = {10, 20, 50, 100};
    b.seeds = 3;
    b.eval_episodes = 50;
    b.render_episodes = 1;
    b.pusht.demos = 1000;
    b.pusht.demo_counts = {100, 250, 500, 1000};
    b.pusht.action_noise = 0.0;
  } else {
    throw std::invalid_argument("unknown budget '" + name + "': expected smoke, quick or paper");
  }
  return b;
}

nlohmann::json Budget::to_json() const {
  nlohmann::json j = {{"name", name},
          {"demos", demos},
          {"demo_counts", demo_counts},
          {"seeds", seeds},
          {"eval_episodes", eval_episodes},
          {"render_episodes", render_episodes},
          {"methods", methods},
          {"train_overrides", train_overrides},
          {"evaluation", "twins; episodes 1000000 + " + std::to_string(kEvalSeedStride) +
                             " seed + i; g_r with mirrored noise"},
          {"pusht",
           {{"demos", pusht.demos},
            {"demo_counts", pusht.demo_counts},
            {"action_noise", pusht.action_noise},
            {"train", fm::pusht_recipe(name)}}}};
  if (!tasks.empty()) j["tasks"] = tasks;
  return j;
}

namespace {
// A budget's record without its selections (methods, tasks).
nlohmann::json without_selections(nlohmann::json budget) {
  if (budget.is_object()) {
    budget.erase("methods");
    budget.erase("tasks");
  }
  return budget;
}
}  // namespace

nlohmann::json Budget::protocol_json() const { return without_selections(to_json()); }

const std::vector<ExperimentInfo>& experiments() {
  static const std::vector<ExperimentInfo> kAll = {
      {"table1", {"box_lift", "cabinet_open"}, run_table1},
      {"sample-efficiency", {"reach", "box_lift", "cabinet_open", "can_in_bowl"},
       run_sample_efficiency},
      {"spatial", {"reach", "cabinet_open"}, run_spatial},
      {"can-in-bowl", {"can_in_bowl"}, run_can_in_bowl},
      {"pusht", {"pusht"}, run_pusht}};
  return kAll;
}

const std::vector<std::string>& experiment_tasks(const std::string& experiment) {
  std::string names;
  for (const ExperimentInfo& e : experiments()) {
    if (e.name == experiment) return e.tasks;
    names += (names.empty() ? "" : ", ") + e.name;
  }
  throw std::invalid_argument("unknown experiment '" + experiment + "': expected one of " + names);
}

std::vector<std::string> Budget::select_tasks(const std::string& experiment) const {
  std::vector<std::string> out;
  for (const std::string& t : experiment_tasks(experiment))
    if (tasks.empty() || std::find(tasks.begin(), tasks.end(), t) != tasks.end())
      out.push_back(t);
  return out;
}

std::string CellSpec::data_name() const {
  return task + "-" + (variant.empty() ? "default" : variant) + "-" +
         fm::config_set_name(demo_configs) + "-" + std::to_string(demos);
}

std::string CellSpec::run_name() const {
  return data_name() + "/" + fm::method_name(method) + "/seed" + std::to_string(seed);
}

Experiment::Experiment(fs::path out_dir, Budget budget, std::string name, Sweep sweep)
    : out_(std::move(out_dir)), budget_(std::move(budget)), name_(std::move(name)),
      sweep_(sweep), t0_(sweep.started >= 0 ? sweep.started : now_seconds()) {
  // "train" is the configuration every cell trains with, up to the cell's method and seed; made
  // first, so that bad train overrides are refused before anything is written.
  const fm::TrainConfig train = train_config(name_);
  fs::create_directories(out_);
  if (sweep_.pass == Pass::kWork) counter_ = sweep_.comm->make_counter();  // collective
  if (!reporting()) return;
  nlohmann::json cfg = {
      {"experiment", name_}, {"budget", budget_.to_json()}, {"train", fm::to_json(train)}};
  write_file_atomic(out_ / "config.json", cfg.dump(2) + "\n");
  // The logs list this run's cells (resumed ones included), each once per listing.
  write_file_atomic(out_ / "metrics.jsonl", "");
  write_file_atomic(out_ / "data.jsonl", "");
}

double Experiment::seconds() const { return now_seconds() - t0_; }

void Experiment::write(const Table& t, const fs::path& stem) const {
  if (reporting()) t.write(stem);
}

void Experiment::plot(const fs::path& stem, const FigureSpec& fig,
                      const std::vector<Series>& series) const {
  if (reporting()) exp::plot(stem, fig, series);
}

void Experiment::print(const std::string& text) const {
  if (reporting()) std::fputs(text.c_str(), stdout);
}

fm::TrainConfig Experiment::train_config(const std::string& task) const {
  // The same preset as `symflow train --budget` on this task's data (clean-chunk output, the
  // Push-T recipe on pusht).
  fm::TrainConfig cfg =
      fm::TrainConfig::preset(budget_.name, task, fm::arch_of(budget_.train_overrides));
  if (!budget_.train_overrides.empty()) {
    for (const char* own : {"method", "seed", "budget"})
      if (budget_.train_overrides.contains(own))
        throw std::invalid_argument(std::string("the train overrides set '") + own +
                                    "', which each cell sets itself (use --methods / --seeds / "
                                    "--budget)");
    cfg = fm::train_config_from_json(budget_.train_overrides, cfg);
    cfg.validate();
  }
  if (sweep_.threads > 0) cfg.threads = sweep_.threads;
  return cfg;
}

// <data>.h5 and its record <data>.json (what data.jsonl lists); both written atomically, the
// record last, so a data set without its record is collected again. Two ranks that need the
// same data set at once both collect it (identically: episode i is seeded by i).
fs::path Experiment::data_file(const std::string& data_name, const char* ext) const {
  return out_ / "data" / (data_name + ext);
}

std::string Experiment::dataset(const std::string& task, const std::string& variant,
                                fm::ConfigSet configs, int demos) {
  CellSpec s{task, variant, configs, demos, fm::Method::kBaseline, 0};
  const fs::path path = data_file(s.data_name(), ".h5"),
                 record_path = data_file(s.data_name(), ".json");
  if (fs::exists(path) && fs::exists(record_path)) return path.string();
  fs::create_directories(path.parent_path());
  fm::CollectOptions o;
  o.episodes = demos;
  o.seed = 0;
  o.configs = configs;
  if (task == "pusht") o.action_noise = budget_.pusht.action_noise;
  if (sweep_.threads > 0) o.threads = sweep_.threads;
  const double t = now_seconds();
  fm::CollectResult r = fm::collect_demos(task, variant, o, path.string());
  const double dt = now_seconds() - t;
  std::fprintf(stderr, "[%s] collected %d demos of %s (%s): expert success %.2f, %.1f s\n",
               name_.c_str(), r.episodes, task.c_str(), fm::config_set_name(configs),
               r.success_rate, dt);
  const nlohmann::json record = {{"dataset", s.data_name()},
                                 {"task", task},
                                 {"variant", variant},
                                 {"configs", fm::config_set_name(configs)},
                                 {"expert", o.expert.empty() ? "default" : o.expert},
                                 {"action_noise", o.action_noise},
                                 {"episodes", r.episodes},
                                 {"expert_success", r.success_rate},
                                 {"steps", r.steps},
                                 {"seconds", dt}};
  write_file_atomic(record_path, record.dump() + "\n");
  return path.string();
}

void Experiment::log_dataset(const CellSpec& spec) {
  const std::string name = spec.data_name();
  if (!logged_data_.insert(name).second) return;
  const fs::path record_path = data_file(name, ".json");
  std::ifstream in(record_path);
  nlohmann::json record = nlohmann::json::parse(in, nullptr, false);
  if (!in || record.is_discarded())
    throw std::runtime_error(record_path.string() + ": missing or not JSON (the record of a "
                             "collected data set)");
  append_jsonl(out_ / "data.jsonl", record);
}

namespace {

CellResult result_from_cell(const CellSpec& spec, const nlohmann::json& cell) {
  const nlohmann::json& rec = cell.at("record");
  CellResult res;
  res.spec = spec;
  res.e = fm::EvalResult::from_json(rec.at("eval_e"));
  res.gr = fm::EvalResult::from_json(rec.at("eval_g_r"));
  res.twins = fm::TwinAgreement::from_json(rec.at("twins"));
  res.train_seconds = rec.at("train_seconds").get<double>();
  res.eval_seconds = rec.at("eval_seconds").get<double>();
  res.final_loss = rec.at("final_loss").get<double>();
  return res;
}

}  // namespace

nlohmann::json Experiment::read_cell(const CellSpec& spec, const fs::path& cell_file) const {
  std::ifstream in(cell_file);
  nlohmann::json cell = nlohmann::json::parse(in, nullptr, false);
  if (!in || cell.is_discarded() || !cell.is_object() || !cell.contains("record"))
    throw std::runtime_error(cell_file.string() + ": not a cell file (expected JSON with a "
                             "'record'); delete it to run the cell again");
  // A cell of another configuration would mix two experiments in one table.
  fm::TrainConfig cfg = train_config(spec.task);
  cfg.method = spec.method;
  cfg.seed = spec.seed;
  const nlohmann::json want_train = fm::to_json(cfg), want_budget = budget_.protocol_json();
  // The selections (methods, tasks) of the run that wrote the cell do not matter.
  const nlohmann::json got_budget = without_selections(cell.value("budget", nlohmann::json()));
  const nlohmann::json got_train = cell.value("train", nlohmann::json());
  using Pair = std::tuple<const char*, const nlohmann::json*, const nlohmann::json*>;
  for (const auto& [key, got, want] :
       {Pair{"train", &got_train, &want_train}, Pair{"budget", &got_budget, &want_budget}})
    if (*got != *want)
      throw std::runtime_error(cell_file.string() + ": the cell was run with a different '" +
                               key + "' than this run has; use a new output folder (or delete "
                               "the cell file to run it again)");
  return cell;
}

nlohmann::json Experiment::compute_cell(const CellSpec& spec, const fs::path& cell_file) {
  const std::string data = dataset(spec.task, spec.variant, spec.demo_configs, spec.demos);
  const fs::path run_dir = out_ / "runs" / spec.run_name();

  fm::TrainConfig cfg = train_config(spec.task);
  cfg.method = spec.method;
  cfg.seed = spec.seed;
  fm::TrainOptions topt;
  topt.progress = ::isatty(2) && (sweep_.comm == nullptr || sweep_.comm->size() == 1);
  double t = now_seconds();
  fm::TrainResult tr = fm::train(cfg, data, run_dir.string(), topt);
  const double train_seconds = now_seconds() - t;

  t = now_seconds();
  fm::TwinEvalOptions eo;
  eo.episodes = budget_.eval_episodes;
  eo.seed = Budget::eval_seed(spec.seed);
  if (sweep_.threads > 0) eo.threads = sweep_.threads;
  const fm::TwinEvalResult ev = fm::evaluate_twins(run_dir.string(), eo);
  const fm::EvalResult &e = ev.e, &gr = ev.gr;
  // Each evaluation's record names the configuration and seed it was run with.
  nlohmann::json eval_e = e.to_json(), eval_gr = gr.to_json();
  eval_e["config"] = "e";
  eval_gr["config"] = "g_r";
  eval_e["seed"] = eval_gr["seed"] = eo.seed;
  eval_gr["mirror_noise"] = true;
  const double eval_seconds = now_seconds() - t;

  std::string who = "[" + name_ + "]";
  if (sweep_.comm && sweep_.comm->size() > 1)
    who = "[" + name_ + " rank " + std::to_string(sweep_.comm->rank()) + "]";
  std::fprintf(stderr, "%s %-40s e %.2f  g_r %.2f  (train %.1f s, eval %.1f s)\n", who.c_str(),
               spec.run_name().c_str(), e.success_rate, gr.success_rate, train_seconds,
               eval_seconds);

  if (spec.seed == 0 && budget_.render_episodes > 0) {
    const fs::path prefix = out_ / "renders" / spec.run_name();
    fs::create_directories(prefix.parent_path());
    for (int i = 0; i < budget_.render_episodes; ++i) {
      const uint64_t seed = fm::kEvalSeedOffset + i;
      render_policy_rollout(run_dir.string(), sims::MirrorSide::kE, seed,
                            prefix.string() + "-e-" + std::to_string(i));
      render_policy_rollout(run_dir.string(), sims::MirrorSide::kGr, seed,
                            prefix.string() + "-g_r-" + std::to_string(i));
    }
  }

  nlohmann::json record = {{"experiment", name_},
                           {"budget", budget_.name},
                           {"task", spec.task},
                           {"variant", spec.variant},
                           {"demo_configs", fm::config_set_name(spec.demo_configs)},
                           {"demos", spec.demos},
                           {"method", fm::method_name(spec.method)},
                           {"seed", spec.seed},
                           {"success_e", e.success_rate},
                           {"success_g_r", gr.success_rate},
                           {"success_total", 0.5 * (e.success_rate + gr.success_rate)},
                           {"eval_e", eval_e},
                           {"eval_g_r", eval_gr},
                           {"twins", ev.twins.to_json()},
                           {"train_steps", tr.steps},
                           {"final_loss", tr.final_loss},
                           {"val_loss", tr.val_loss},
                           {"train_seconds", train_seconds},
                           {"eval_seconds", eval_seconds}};
  nlohmann::json cell = {{"cell", spec.run_name()},
                         {"budget", budget_.to_json()},
                         {"train", fm::to_json(cfg)},
                         {"record", record}};
  // The cell file last: it is what says "done" to a resumed run.
  write_file_atomic(cell_file, cell.dump(1) + "\n");
  return cell;
}

CellResult Experiment::run_cell(const CellSpec& spec) {
  const std::string name = spec.run_name();
  CellResult placeholder;
  placeholder.spec = spec;
  if (sweep_.pass == Pass::kWork) {
    // The k-th distinct cell is this rank's if the ticket it took is k. A rank takes a ticket
    // when it has passed the cell of its last one, so a new ticket is never below k: every rank
    // sees every cell, and each cell is run by exactly one.
    auto [it, fresh] = mine_.try_emplace(name, false);
    if (fresh) {
      const int64_t k = int64_t(mine_.size()) - 1;
      if (taken_ < k) taken_ = counter_->next();
      it->second = taken_ == k;
    }
    if (!it->second) return placeholder;
  }

  const fs::path cell_file = out_ / "cells" / (name + ".json");
  fs::path error_file = cell_file;
  error_file.replace_extension(".error");
  nlohmann::json cell;
  if (fs::exists(cell_file)) {
    cell = read_cell(spec, cell_file);
    if (sweep_.stats && sweep_.pass != Pass::kReport) ++sweep_.stats->cells_resumed;
  } else if (sweep_.pass == Pass::kReport) {
    throw std::logic_error(cell_file.string() + ": missing after the work pass");
  } else {
    try {
      cell = compute_cell(spec, cell_file);
      std::error_code ec;
      fs::remove(error_file, ec);
    } catch (const std::exception& e) {
      if (sweep_.pass != Pass::kWork)
        throw std::runtime_error("[" + name_ + "] cell " + name + ": " + e.what());
      // The other ranks go on; run_experiment() reports the cell after the work pass.
      const std::string what = name + ": " + e.what();
      std::fprintf(stderr, "[%s rank %d] cell %s failed: %s\n", name_.c_str(),
                   sweep_.comm->rank(), name.c_str(), e.what());
      write_file_atomic(error_file, what + "\n");
      if (sweep_.stats) sweep_.stats->failed.push_back(what);
      return placeholder;
    }
    if (sweep_.stats) ++sweep_.stats->cells_run;
  }
  if (reporting()) {
    log_dataset(spec);
    append_jsonl(out_ / "metrics.jsonl", cell.at("record"));
  }
  return result_from_cell(spec, cell);
}

void run_experiment(dist::Comm& comm, int threads,
                    const std::function<void(const Sweep&)>& experiment) {
  SweepStats stats;
  const double t0 = now_seconds();
  if (comm.size() == 1) {
    experiment(Sweep{nullptr, Pass::kAll, threads, &stats, t0});
    if (stats.cells_resumed > 0)
      std::fprintf(stderr, "resumed %d cells from an earlier run, ran %d\n", stats.cells_resumed,
                   stats.cells_run);
    return;
  }
  experiment(Sweep{&comm, Pass::kWork, threads, &stats, t0});
  // Every rank learns how many cells failed, and each names its own.
  double sums[3] = {double(stats.cells_run), double(stats.cells_resumed),
                    double(stats.failed.size())};
  comm.allreduce_sum(sums, 3);
  if (sums[2] > 0) {
    std::string msg = std::to_string(int(sums[2])) +
                      " cell(s) failed; the cells that succeeded are kept, and running the same "
                      "command again resumes from them (each failure is in cells/<cell>.error)";
    if (!stats.failed.empty()) msg += ". Failed on this rank:";
    for (const auto& f : stats.failed) msg += "\n  " + f;
    throw dist::CollectiveError(msg);
  }
  comm.barrier();  // every cell file is written
  if (comm.is_root()) {
    std::fprintf(stderr, "sweep over %d ranks: ran %.0f cells, resumed %.0f\n", comm.size(),
                 sums[0], sums[1]);
    SweepStats report_stats;
    experiment(Sweep{&comm, Pass::kReport, threads, &report_stats, t0});
  }
  comm.barrier();
}

Aggregate aggregate(const std::vector<CellResult>& cells) {
  std::vector<double> e, gr, tot, se, sg;
  for (const auto& c : cells) {
    e.push_back(c.e.success_rate);
    gr.push_back(c.gr.success_rate);
    tot.push_back(c.total());
    se.push_back(c.e.mean_score);
    sg.push_back(c.gr.mean_score);
  }
  return {spread_of(e), spread_of(gr), spread_of(tot), spread_of(se), spread_of(sg)};
}

namespace {

// The per-episode values `field` (e.g. &fm::EvalResult::success) of every cell's e or g_r
// evaluation, one seed after another.
template <class V>
std::vector<V> pooled(const std::vector<CellResult>& cells, bool gr,
                      std::vector<V> fm::EvalResult::*field) {
  std::vector<V> v;
  for (const auto& c : cells) {
    const std::vector<V>& s = (gr ? c.gr : c.e).*field;
    v.insert(v.end(), s.begin(), s.end());
  }
  return v;
}

std::vector<uint8_t> pooled(const std::vector<CellResult>& cells, bool gr) {
  return pooled(cells, gr, &fm::EvalResult::success);
}

std::string fixed(double v, int digits) {
  char b[48];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

std::string p_value(double p) {
  char b[48];
  if (p < 1e-4)
    std::snprintf(b, sizeof b, "%.1e", p);
  else
    std::snprintf(b, sizeof b, "%.4f", p);
  return b;
}

std::string with_interval(const std::vector<uint8_t>& s, const Spread& over_seeds) {
  int k = 0;
  for (uint8_t x : s) k += x != 0;
  const auto [lo, hi] = stats::wilson_interval(k, int(s.size()));
  return std::to_string(k) + "/" + std::to_string(s.size()) + " = " +
         fixed(s.empty() ? 0.0 : double(k) / double(s.size()), 2) + " [" + fixed(lo, 2) + ", " +
         fixed(hi, 2) + "]; " + format_spread(over_seeds);
}

std::vector<double> pooled_scores(const std::vector<CellResult>& cells, bool gr) {
  return pooled(cells, gr, &fm::EvalResult::score);
}

std::string mcnemar_cell(const std::vector<uint8_t>& a, const std::vector<uint8_t>& b) {
  const stats::Paired p = stats::paired(a, b);
  return std::to_string(p.only_a) + " / " + std::to_string(p.only_b) + ", p = " +
         p_value(stats::mcnemar_exact_p(p.only_a, p.only_b));
}

bool is_placeholder(const std::vector<CellResult>& cells) {
  for (const auto& c : cells)
    if (c.e.episodes == 0) return true;
  return cells.empty();
}

// The group of g's data whose method is `method`, if its cells pair with g's episode for
// episode (the same training seeds, so the same evaluation episodes, and as many of them);
// nullptr for g itself, a missing or placeholder group, or cells that do not pair.
const StatGroup* paired_group(const std::vector<StatGroup>& groups, const StatGroup& g,
                              const std::string& method) {
  if (g.method == method) return nullptr;
  const StatGroup* ref = nullptr;
  for (const StatGroup& h : groups)
    if (h.data == g.data && h.method == method && !is_placeholder(h.cells)) ref = &h;
  if (!ref || ref->cells.size() != g.cells.size()) return nullptr;
  for (size_t i = 0; i < g.cells.size(); ++i)
    if (ref->cells[i].spec.seed != g.cells[i].spec.seed ||
        ref->cells[i].e.episodes != g.cells[i].e.episodes)
      return nullptr;
  return ref;
}

}  // namespace

Table statistics_table(const std::vector<StatGroup>& groups) {
  Table t;
  t.header = {"data",
              "method",
              "seeds x episodes",
              "e: successes [Wilson 95 %]; mean ± sd over seeds",
              "g_r: successes [Wilson 95 %]; mean ± sd over seeds",
              "e vs g_r: e only / g_r only, McNemar p",
              "score e / g_r, Wilcoxon p",
              "vs baseline in e: method only / baseline only, p",
              "vs baseline in g_r: method only / baseline only, p",
              "vs symaug in e: method only / symaug only, p",
              "vs symaug in g_r: method only / symaug only, p",
              "twins: outcomes agree",
              "twins: trajectories agree",
              "twins: median max obs deviation"};
  for (const StatGroup& g : groups) {
    if (is_placeholder(g.cells)) continue;
    const Aggregate a = aggregate(g.cells);
    const std::vector<uint8_t> e = pooled(g.cells, false), gr = pooled(g.cells, true);
    std::vector<std::string> row = {
        g.data, g.method,
        std::to_string(g.cells.size()) + " x " + std::to_string(g.cells[0].e.episodes),
        with_interval(e, a.e), with_interval(gr, a.gr), mcnemar_cell(e, gr)};
    {
      const std::vector<double> se = pooled_scores(g.cells, false);
      const std::vector<double> sg = pooled_scores(g.cells, true);
      double me = 0, mg = 0;
      for (size_t i = 0; i < se.size(); ++i) {
        me += se[i] / double(se.size());
        mg += sg[i] / double(sg.size());
      }
      row.push_back(fixed(me, 3) + " / " + fixed(mg, 3) + ", p = " +
                    p_value(stats::wilcoxon_signed_rank_p(se, sg)));
    }
    for (const char* reference : {"baseline", "symaug"}) {
      const StatGroup* ref = paired_group(groups, g, reference);
      row.push_back(ref ? mcnemar_cell(e, pooled(ref->cells, false)) : "-");
      row.push_back(ref ? mcnemar_cell(gr, pooled(ref->cells, true)) : "-");
    }
    int outcomes = 0, trajectories = 0, n = 0;
    std::vector<double> dev;
    for (const auto& c : g.cells) {
      outcomes += c.twins.outcomes_agree;
      trajectories += c.twins.trajectories_agree;
      n += int(c.twins.diverged_at.size());
      dev.insert(dev.end(), c.twins.obs_deviation.begin(), c.twins.obs_deviation.end());
    }
    row.push_back(std::to_string(outcomes) + "/" + std::to_string(n));
    char tol[32];
    std::snprintf(tol, sizeof tol, "%g", g.cells[0].twins.tolerance);
    row.push_back(std::to_string(trajectories) + "/" + std::to_string(n) + " (tolerance " + tol +
                  ")");
    if (dev.empty()) {
      row.push_back("-");
    } else {
      std::nth_element(dev.begin(), dev.begin() + dev.size() / 2, dev.end());
      char b[32];
      std::snprintf(b, sizeof b, "%.2g", dev[dev.size() / 2]);
      row.push_back(b);
    }
    t.rows.push_back(row);
  }
  return t;
}

bool render_policy_rollout(const std::string& run_dir, sims::MirrorSide config, uint64_t seed,
                           const std::string& prefix, const RenderOptions& opt) {
  const int size = opt.size, max_frames = opt.max_frames;
  fm::Policy policy = fm::Policy::load(run_dir);
  auto env = fm::make_task_env(policy.model().task, policy.model().variant);
  env->reset(seed, config);
  policy.reset(1, seed, /*mirror_noise=*/config == sims::MirrorSide::kGr);
  const int every = std::max(1, (env->max_steps() + max_frames - 1) / std::max(1, max_frames));
  std::vector<double> obs(env->obs_dim()), act(env->act_dim());
  std::vector<sims::Image> frames;
  frames.push_back(env->render(size, size));
  sims::StepResult r;
  do {
    env->observe(obs.data());
    policy.act(obs.data(), act.data());
    r = env->step(act.data());
    if (r.done || env->steps() % every == 0) frames.push_back(env->render(size, size));
  } while (!r.done);
  const double fps = opt.fps > 0 ? opt.fps : 1.0 / (env->control_dt() * every);
  sims::write_gif(prefix + ".gif", frames, fps);
  sims::write_png(prefix + ".png", sims::make_strip(frames, opt.strip, opt.columns));
  return r.success;
}

}  // namespace symflow::exp
