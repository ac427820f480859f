// Table I of the paper: zero-shot mirror transfer. Demonstrations come from the original
// configuration `e` only; every method is trained on them with several seeds and evaluated in
// `e` and in its mirror image `g_r`. A symmetry-agnostic policy has never seen g_r; the
// symmetry-informed ones should transfer.
#include <cstdio>
#include <map>

#include "experiments/experiment.h"

namespace symflow::exp {

namespace {

// The paper's Table I: success e / g_r / total per method and task.
struct PaperRow {
  const char* method;
  double box[3];
  double cabinet[3];
};
constexpr PaperRow kPaper[] = {
    {"baseline", {0.59, 0.00, 0.29}, {0.89, 0.00, 0.44}},
    {"symaug", {0.63, 0.67, 0.65}, {0.90, 0.88, 0.89}},
    {"equivreg", {0.70, 0.72, 0.71}, {0.85, 0.87, 0.86}},
    {"equivnet", {0.67, 0.66, 0.67}, {0.87, 0.83, 0.85}},
};

std::string fmt3(const double v[3]) {
  char b[64];
  std::snprintf(b, sizeof b, "%.2f / %.2f / %.2f", v[0], v[1], v[2]);
  return b;
}

}  // namespace

void run_table1(const std::filesystem::path& out_dir, const Budget& budget,
                const Sweep& sweep) {
  const std::vector<std::string> tasks = budget.select_tasks("table1");
  if (tasks.empty()) return;
  Experiment x(out_dir, budget, "table1", sweep);
  std::map<std::pair<std::string, std::string>, Aggregate> agg;  // (task, method)
  std::vector<StatGroup> groups;
  for (const auto& task : tasks) {
    for (const auto& m : budget.methods) {
      std::vector<CellResult> cells;
      for (int s = 0; s < budget.seeds; ++s)
        cells.push_back(x.run_cell(
            {task, "", fm::ConfigSet::kE, budget.demos, fm::parse_method(m), uint64_t(s)}));
      agg[{task, m}] = aggregate(cells);
      groups.push_back({task, m, cells});
    }
  }

  Table t;
  t.header = {"method"};
  for (const auto& task : tasks)
    for (const char* c : {" e", " g_r", " total"}) t.header.push_back(task + c);
  for (const auto& task : tasks) t.header.push_back("paper " + task + " e / g_r / total");
  for (const auto& m : budget.methods) {
    std::vector<std::string> row = {m};
    for (const auto& task : tasks) {
      const Aggregate& a = agg[{task, m}];
      row.push_back(format_spread(a.e));
      row.push_back(format_spread(a.gr));
      row.push_back(format_spread(a.total));
    }
    for (const auto& p : kPaper)
      if (m == p.method)
        for (const auto& task : tasks) row.push_back(fmt3(task == "box_lift" ? p.box : p.cabinet));
    row.resize(t.header.size());
    t.rows.push_back(row);
  }
  x.write(t, out_dir / "table1");
  const Table stats = statistics_table(groups);
  x.write(stats, out_dir / "table1_stats");

  FigureSpec fig;
  fig.title = "Zero-shot mirror transfer (" + budget.name + " budget, " +
              std::to_string(budget.seeds) + " seeds x " + std::to_string(budget.eval_episodes) +
              " rollouts per configuration)";
  fig.ylabel = "success rate";
  fig.bars = true;
  for (const auto& task : tasks)
    for (const char* c : {" e", " g_r"}) fig.categories.push_back(task + c);
  std::vector<Series> series;
  for (const auto& m : budget.methods) {
    Series s{m, {}, {}, {}};
    int i = 0;
    for (const auto& task : tasks) {
      const Aggregate& a = agg[{task, m}];
      for (const Spread* sp : {&a.e, &a.gr}) {
        s.x.push_back(i++);
        s.y.push_back(sp->mean);
        s.err.push_back(sp->std);
      }
    }
    series.push_back(s);
  }
  x.plot(out_dir / "table1", fig, series);
  char head[96];
  std::snprintf(head, sizeof head, "Table I (%s budget, %.0f s):\n", budget.name.c_str(),
                x.seconds());
  x.print(head + t.markdown() + "\nStatistics (table1_stats.md):\n" + stats.markdown());
}

}  // namespace symflow::exp
