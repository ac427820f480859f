// The smoke budget of every experiment, end to end: collect, train, evaluate, tables, figures,
// renders. It checks that every output exists and parses, that every success rate and score is
// within its bounds and consistent with the per-episode records, that each cell was evaluated in
// both e and g_r (records named by the options they ran with) on the budget's number of episodes,
// and (by re-evaluating a run folder) that the recorded evaluations are the real ones. Not the
// values: smoke numbers mean nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "experiments/experiment.h"
#include "flowmatch/dataset.h"
#include "flowmatch/evaluate.h"
#include "sims/env.h"
#include "tests/support/scratch.h"

namespace fs = std::filesystem;
using namespace symflow;

namespace {

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A table stem: .md with a header line and one row per method or count, .csv, .json.
void expect_table(const fs::path& stem, size_t min_rows) {
  SCOPED_TRACE(stem.string());
  ASSERT_TRUE(fs::exists(stem.string() + ".md"));
  const std::string md = slurp(stem.string() + ".md");
  EXPECT_EQ(md.rfind("| ", 0), 0u);
  auto j = nlohmann::json::parse(slurp(stem.string() + ".json"));
  ASSERT_TRUE(j.is_array());
  EXPECT_GE(j.size(), min_rows);
  const std::string csv = slurp(stem.string() + ".csv");
  EXPECT_GE(std::count(csv.begin(), csv.end(), '\n'), long(min_rows + 1));
  const std::string png = slurp(stem.string() + ".png");
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_NE(slurp(stem.string() + ".svg").find("<svg"), std::string::npos);
}

// A success rate or score: in [0, 1] (every task's reward, hence its score, is in [0, 1]).
void expect_unit(double v, const std::string& what) {
  EXPECT_GE(v, 0.0) << what;
  EXPECT_LE(v, 1.0) << what;
}

// One evaluation record (EvalResult::to_json): `n` episodes, each counted once, every number
// within its bounds and the summaries equal to what the per-episode lists give.
void expect_eval(const nlohmann::json& ev, int n, int max_steps, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_EQ(ev.at("episodes").get<int>(), n);
  const auto success = ev.at("success").get<std::vector<int>>();
  const auto steps = ev.at("steps").get<std::vector<int>>();
  const auto score = ev.at("score").get<std::vector<double>>();
  ASSERT_EQ(success.size(), size_t(n));
  ASSERT_EQ(steps.size(), size_t(n));
  ASSERT_EQ(score.size(), size_t(n));
  int successes = 0;
  double step_sum = 0, score_sum = 0;
  for (int i = 0; i < n; ++i) {
    EXPECT_TRUE(success[i] == 0 || success[i] == 1) << "episode " << i;
    EXPECT_GE(steps[i], 1) << "episode " << i;
    EXPECT_LE(steps[i], max_steps) << "episode " << i;
    expect_unit(score[i], "score of episode " + std::to_string(i));
    successes += success[i];
    step_sum += steps[i];
    score_sum += score[i];
  }
  const double p = ev.at("success_rate").get<double>();
  EXPECT_EQ(ev.at("successes").get<int>(), successes);
  EXPECT_DOUBLE_EQ(p, double(successes) / n);
  expect_unit(p, "success_rate");
  EXPECT_NEAR(ev.at("std_error").get<double>(), std::sqrt(p * (1 - p) / n), 1e-12);
  const double lo = ev.at("ci95_low").get<double>(), hi = ev.at("ci95_high").get<double>();
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(lo, p);
  EXPECT_GE(hi, p);
  EXPECT_LE(hi, 1.0);
  EXPECT_NEAR(ev.at("mean_steps").get<double>(), step_sum / n, 1e-9);
  EXPECT_NEAR(ev.at("mean_score").get<double>(), score_sum / n, 1e-12);
  expect_unit(ev.at("mean_score").get<double>(), "mean_score");
}

// metrics.jsonl: `cells` records, one per distinct cell, each with both configurations
// evaluated on `episodes` episodes (eval_e, eval_g_r) and every success number in bounds and
// consistent with its evaluation record. Returns the records.
std::vector<nlohmann::json> expect_metrics(const fs::path& dir, size_t cells, int episodes) {
  SCOPED_TRACE((dir / "metrics.jsonl").string());
  std::ifstream in(dir / "metrics.jsonl");
  std::string line;
  std::vector<nlohmann::json> records;
  std::set<std::string> distinct;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line);
    const std::string cell =
        j.at("task").get<std::string>() + "/" + j.at("variant").get<std::string>() + "/" +
        j.at("demo_configs").get<std::string>() + "/" + std::to_string(j.at("demos").get<int>()) +
        "/" + j.at("method").get<std::string>() + "/" + std::to_string(j.at("seed").get<int>());
    SCOPED_TRACE(cell);
    EXPECT_TRUE(distinct.insert(cell).second) << "cell recorded twice";
    EXPECT_EQ(j.at("budget"), "smoke");
    const int max_steps =
        sims::make_env(j.at("task").get<std::string>(), j.at("variant").get<std::string>())
            ->max_steps();
    for (const char* c : {"e", "g_r"}) {
      const nlohmann::json& ev = j.at(std::string("eval_") + c);
      // Named by the options the evaluation ran with: each configuration evaluated, once.
      EXPECT_EQ(ev.at("config"), c);
      EXPECT_EQ(ev.at("seed"), 0);
      expect_eval(ev, episodes, max_steps, std::string("eval_") + c);
      const double rate = j.at(std::string("success_") + c).get<double>();
      expect_unit(rate, std::string("success_") + c);
      EXPECT_EQ(rate, ev.at("success_rate").get<double>()) << c;
    }
    const double total = j.at("success_total").get<double>();
    expect_unit(total, "success_total");
    EXPECT_DOUBLE_EQ(total,
                     0.5 * (j.at("success_e").get<double>() + j.at("success_g_r").get<double>()));
    EXPECT_GT(j.at("train_steps").get<int64_t>(), 0);
    records.push_back(j);
  }
  EXPECT_EQ(records.size(), cells);
  auto cfg = nlohmann::json::parse(slurp(dir / "config.json"));
  EXPECT_EQ(cfg.at("budget").at("name"), "smoke");
  return records;
}

// Every number in a table's result columns (all but the labels and the paper's numbers) is a
// success rate, a score or a spread of them: in [0, 1].
void expect_table_numbers_in_unit_range(const fs::path& stem) {
  SCOPED_TRACE(stem.string());
  const auto rows = nlohmann::json::parse(slurp(stem.string() + ".json"));
  const std::regex number(R"([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)");
  int checked = 0;
  for (const auto& row : rows)
    for (auto it = row.begin(); it != row.end(); ++it) {
      const std::string& col = it.key();
      if (col == "method" || col == "data" || col == "demos" || col.rfind("paper", 0) == 0)
        continue;
      const std::string cell = it->get<std::string>();
      int in_cell = 0;
      for (std::sregex_iterator m(cell.begin(), cell.end(), number), e; m != e; ++m, ++in_cell)
        expect_unit(std::stod(m->str()), col + ": '" + cell + "'");
      EXPECT_GT(in_cell, 0) << col << ": '" << cell << "' has no number";
      checked += in_cell;
    }
  EXPECT_GT(checked, 0);
}

// Re-evaluates a run folder in e and in g_r (with the mirrored noise of the twins), on the
// evaluation seed of its training seed: each must be exactly the evaluation the metrics recorded
// under its name (evaluation is deterministic and independent of the thread count).
void expect_reevaluation_matches(const fs::path& run_dir, const nlohmann::json& record,
                                 int episodes) {
  SCOPED_TRACE(run_dir.string());
  const uint64_t seed = exp::Budget::eval_seed(record.at("seed").get<uint64_t>());
  for (const sims::MirrorSide config : {sims::MirrorSide::kE, sims::MirrorSide::kGr}) {
    fm::EvalOptions eo;
    eo.episodes = episodes;
    eo.seed = seed;
    eo.threads = 1;
    eo.config = config;
    eo.mirror_noise = true;  // ignored in e
    const fm::EvalResult r = fm::evaluate(run_dir.string(), eo);
    const std::string key = std::string("eval_") + sims::config_name(config);
    const nlohmann::json& ev = record.at(key);
    EXPECT_EQ(ev.at("seed").get<uint64_t>(), seed) << key;
    EXPECT_EQ(ev.at("steps").get<std::vector<int>>(), r.steps) << key;
    EXPECT_EQ(ev.at("score").get<std::vector<double>>(), r.score) << key;
    const std::vector<int> success(r.success.begin(), r.success.end());
    EXPECT_EQ(ev.at("success").get<std::vector<int>>(), success) << key;
  }
}

// Each test has its own folder in its process's own scratch folder (unique per run).
class ReproduceSmoke : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = symflow::test::scratch_dir() /
            ::testing::UnitTest::GetInstance()->current_test_info()->name();
    fs::remove_all(root_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(root_);
  }
  fs::path root() const { return root_; }
  fs::path root_;
};

TEST_F(ReproduceSmoke, Table1) {
  const exp::Budget b = exp::Budget::named("smoke");
  exp::run_table1(root() / "table1", b);
  expect_table(root() / "table1" / "table1", 4);
  expect_table_numbers_in_unit_range(root() / "table1" / "table1");
  const auto records = expect_metrics(root() / "table1", 2u * 4u * b.seeds, b.eval_episodes);
  // The table shows the metrics' success rates (one seed: the rate itself, two decimals).
  const auto table = nlohmann::json::parse(slurp((root() / "table1" / "table1.json").string()));
  for (const auto& r : records) {
    const std::string m = r.at("method").get<std::string>(), task = r.at("task").get<std::string>();
    for (const auto& row : table)
      if (row.at("method") == m)
        for (const char* c : {"e", "g_r"}) {
          char want[16];
          std::snprintf(want, sizeof want, "%.2f", r.at(std::string("success_") + c).get<double>());
          EXPECT_EQ(row.at(task + " " + c).get<std::string>(), want) << task << " " << m;
        }
  }
  // The recorded evaluations are the real ones: re-evaluating a run folder (the cheapest one)
  // in e and in g_r gives exactly the records. (At this budget the e and g_r results are often
  // equal, all failures at the step limit, so the records' `config` names are what tell them
  // apart.)
  for (const auto& r : records)
    if (r.at("method") == "baseline" && r.at("task") == "cabinet_open" && r.at("seed") == 0)
      expect_reevaluation_matches(
          root() / "table1" / "runs" / "cabinet_open-default-e-3" / "baseline" / "seed0", r,
          b.eval_episodes);
  // The statistics: a row per (task, method), pooled over the seeds' episodes; the baseline
  // and symaug have no comparison with themselves, every other method one with each.
  const auto stats =
      nlohmann::json::parse(slurp((root() / "table1" / "table1_stats.json").string()));
  ASSERT_EQ(stats.size(), 8u);
  for (const auto& row : stats) {
    const std::string against = row.at("vs baseline in e: method only / baseline only, p");
    EXPECT_EQ(against == "-", row.at("method") == "baseline") << row.dump();
    EXPECT_EQ(row.at("vs symaug in e: method only / symaug only, p") == "-",
              row.at("method") == "symaug")
        << row.dump();
    EXPECT_NE(row.at("e vs g_r: e only / g_r only, McNemar p").get<std::string>().find("p = "),
              std::string::npos);
    EXPECT_EQ(row.at("twins: outcomes agree").get<std::string>().substr(
                  row.at("twins: outcomes agree").get<std::string>().find('/') + 1),
              std::to_string(b.seeds * b.eval_episodes));
  }
  for (const auto& r : records) {
    const auto tw = fm::TwinAgreement::from_json(r.at("twins"));
    EXPECT_EQ(tw.obs_deviation.size(), size_t(b.eval_episodes));
  }
  // The demonstrations are a valid data set from e only.
  fm::DemoDataset d =
      fm::load_dataset((root() / "table1" / "data" / "box_lift-default-e-3.h5").string());
  EXPECT_EQ(d.episodes.size(), 3u);
  for (const auto& ep : d.episodes) EXPECT_EQ(ep.config, sims::MirrorSide::kE);
  // Policy renders in e and g_r.
  for (const char* c : {"e", "g_r"}) {
    const fs::path png = root() / "table1" / "renders" / "box_lift-default-e-3" / "symaug" /
                         (std::string("seed0-") + c + "-0.png");
    EXPECT_TRUE(fs::exists(png)) << png;
    const fs::path gif = png.parent_path() / (std::string("seed0-") + c + "-0.gif");
    EXPECT_EQ(slurp(gif).substr(0, 3), "GIF");
  }
}

// Budget::train_overrides (`symflow reproduce --set`) reach every cell's training, are recorded,
// and a folder made with other overrides is not resumed into this run.
TEST_F(ReproduceSmoke, TrainOverridesReachEveryCell) {
  exp::Budget b = exp::Budget::named("smoke");
  b.methods = {"baseline", "equivnet"};
  b.eval_episodes = 1;
  b.render_episodes = 0;
  // Every value differs from the smoke preset's (transformer pair, 200 steps): the MLP's own
  // preset, the equivariant MLP, another width.
  b.train_overrides = {{"arch", "mlp"}, {"equivnet_arch", "emlp"}, {"width", 24}, {"steps", 20}};
  exp::run_can_in_bowl(root() / "can", b);
  const auto config = nlohmann::json::parse(slurp((root() / "can" / "config.json").string()));
  EXPECT_EQ(config.at("budget").at("train_overrides"), b.train_overrides);
  EXPECT_EQ(config.at("train").at("arch"), "mlp");
  for (const char* m : {"baseline", "equivnet"}) {
    const auto run = nlohmann::json::parse(slurp(
        (root() / "can" / "runs" / "can_in_bowl-default-e-3" / m / "seed0" / "config.json")
            .string()));
    const auto& t = run.at("train");
    EXPECT_EQ(t.at("arch"), "mlp") << m;
    EXPECT_EQ(t.at("equivnet_arch"), "emlp") << m;
    EXPECT_EQ(t.at("width"), 24) << m;
    EXPECT_EQ(t.at("steps"), 20) << m;
    EXPECT_EQ(t.at("method"), m);
  }
  exp::Budget other = b;
  other.train_overrides["width"] = 32;
  EXPECT_THROW(
      {
        try {
          exp::run_can_in_bowl(root() / "can", other);
        } catch (const std::exception& e) {
          EXPECT_NE(std::string(e.what()).find("different 'train'"), std::string::npos)
              << e.what();
          throw;
        }
      },
      std::exception);
  exp::Budget own = b;
  own.train_overrides["seed"] = 3;
  EXPECT_THROW(exp::run_can_in_bowl(root() / "can2", own), std::invalid_argument);
  // Methods and tasks are selections, not protocol: a run of fewer methods reuses the cells
  // (the cell file is not written again), and a task selection without can_in_bowl runs
  // nothing.
  const fs::path cell =
      root() / "can" / "cells" / "can_in_bowl-default-e-3" / "baseline" / "seed0.json";
  const std::string before = slurp(cell.string());
  const auto written = fs::last_write_time(cell);
  exp::Budget fewer = b;
  fewer.methods = {"baseline"};
  fewer.tasks = {"can_in_bowl"};
  exp::run_can_in_bowl(root() / "can", fewer);
  EXPECT_EQ(fs::last_write_time(cell), written);
  EXPECT_EQ(slurp(cell.string()), before);
  const std::string table = slurp((root() / "can" / "can_in_bowl.md").string());
  EXPECT_NE(table.find("baseline"), std::string::npos);
  EXPECT_EQ(table.find("equivnet"), std::string::npos);
  exp::Budget elsewhere = b;
  elsewhere.tasks = {"box_lift"};
  exp::run_can_in_bowl(root() / "can3", elsewhere);
  EXPECT_FALSE(fs::exists(root() / "can3"));
}

TEST(Budget, TasksAreASelectionOfTheExperimentsOwnInItsOrder) {
  exp::Budget b = exp::Budget::named("smoke");
  EXPECT_EQ(b.select_tasks("table1"), (std::vector<std::string>{"box_lift", "cabinet_open"}));
  b.tasks = {"cabinet_open", "reach"};
  EXPECT_EQ(b.select_tasks("table1"), (std::vector<std::string>{"cabinet_open"}));
  EXPECT_EQ(b.select_tasks("sample-efficiency"),
            (std::vector<std::string>{"reach", "cabinet_open"}));
  EXPECT_TRUE(b.select_tasks("pusht").empty());
  EXPECT_THROW(b.select_tasks("table2"), std::invalid_argument);
  // One registry names the experiments (in the order of `reproduce all`) and their tasks; the
  // error for another name lists them.
  std::vector<std::string> names;
  for (const exp::ExperimentInfo& e : exp::experiments()) {
    names.push_back(e.name);
    EXPECT_FALSE(e.tasks.empty()) << e.name;
    EXPECT_NE(e.run, nullptr) << e.name;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"table1", "sample-efficiency", "spatial",
                                             "can-in-bowl", "pusht"}));
  try {
    exp::experiment_tasks("table2");
    ADD_FAILURE() << "no error for an unknown experiment";
  } catch (const std::invalid_argument& e) {
    for (const std::string& n : names) EXPECT_NE(std::string(e.what()).find(n), std::string::npos);
  }
  // The protocol leaves the selections out; the record keeps them.
  const nlohmann::json p = b.protocol_json();
  EXPECT_FALSE(p.contains("methods"));
  EXPECT_FALSE(p.contains("tasks"));
  EXPECT_EQ(b.to_json().at("tasks"), b.tasks);
  b.methods = {"baseline"};
  EXPECT_EQ(b.protocol_json(), p);
}

TEST_F(ReproduceSmoke, OtherExperiments) {
  exp::Budget b = exp::Budget::named("smoke");
  b.render_episodes = 0;
  const size_t per_data = b.methods.size() * size_t(b.seeds), counts = b.demo_counts.size();
  exp::run_can_in_bowl(root() / "can", b);
  expect_table(root() / "can" / "can_in_bowl", 1);
  expect_table_numbers_in_unit_range(root() / "can" / "can_in_bowl");
  expect_metrics(root() / "can", per_data, b.eval_episodes);
  exp::run_spatial(root() / "spatial", b);
  for (const char* t : {"spatial_reach", "spatial_cabinet_open"}) {
    expect_table(root() / "spatial" / t, 2);
    expect_table_numbers_in_unit_range(root() / "spatial" / t);
  }
  expect_metrics(root() / "spatial", 2 * 2 * per_data, b.eval_episodes);  // 2 tasks x 2 variants
  exp::run_pusht(root() / "pusht", b);
  for (const char* t : {"pusht_sample_efficiency", "pusht_zero_shot"}) {
    expect_table(root() / "pusht" / t, 1);
    expect_table_numbers_in_unit_range(root() / "pusht" / t);
  }
  expect_metrics(root() / "pusht", (counts + 1) * per_data, b.eval_episodes);
  exp::run_sample_efficiency(root() / "eff", b);
  for (const char* t : {"reach", "box_lift", "cabinet_open", "can_in_bowl"}) {
    expect_table(root() / "eff" / (std::string("sample_efficiency_") + t), 1);
    expect_table_numbers_in_unit_range(root() / "eff" / (std::string("sample_efficiency_") + t));
  }
  expect_metrics(root() / "eff", 4 * counts * per_data, b.eval_episodes);
}

}  // namespace
