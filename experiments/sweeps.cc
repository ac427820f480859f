// The two shapes of result most experiments share: a sweep over the number of demonstrations,
// and a method-by-method comparison on fixed data sets.
#include <cstdio>
#include <map>

#include "experiments/experiment.h"

namespace symflow::exp {

Table demo_sweep(Experiment& x, const std::string& task, const std::string& variant,
                 fm::ConfigSet configs, const std::vector<int>& counts,
                 const std::filesystem::path& stem, const std::string& title, bool with_score) {
  const Budget& b = x.budget();
  Table t;
  t.header = {"demos"};
  for (const auto& m : b.methods) t.header.push_back(m + " (e / g_r / total)");
  std::map<std::string, Series> series;
  for (const auto& m : b.methods) series[m] = Series{m, {}, {}, {}};
  std::vector<StatGroup> groups;
  for (int n : counts) {
    std::vector<std::string> row = {std::to_string(n)};
    for (const auto& m : b.methods) {
      std::vector<CellResult> cells;
      for (int s = 0; s < b.seeds; ++s)
        cells.push_back(x.run_cell({task, variant, configs, n, fm::parse_method(m), uint64_t(s)}));
      groups.push_back({std::to_string(n) + " demos", m, cells});
      const Aggregate a = aggregate(cells);
      std::string cell =
          format_spread(a.e) + " / " + format_spread(a.gr) + " / " + format_spread(a.total);
      if (with_score)
        cell += " (score " + format_spread(a.score_e) + " / " + format_spread(a.score_gr) + ")";
      row.push_back(cell);
      series[m].x.push_back(n);
      series[m].y.push_back(a.total.mean);
      series[m].err.push_back(a.total.std);
    }
    t.rows.push_back(row);
  }
  x.write(t, stem);
  x.write(statistics_table(groups), stem.string() + "_stats");
  FigureSpec fig;
  fig.title = title;
  fig.xlabel = "demonstrations";
  fig.ylabel = "success rate (mean of e and g_r)";
  fig.logx = counts.size() > 2;
  std::vector<Series> ss;
  for (const auto& m : b.methods) ss.push_back(series[m]);
  x.plot(stem, fig, ss);
  return t;
}

Table method_comparison(Experiment& x, const std::vector<CellSpec>& datasets,
                        const std::vector<std::string>& row_labels,
                        const std::filesystem::path& stem, const std::string& title,
                        bool with_score) {
  const Budget& b = x.budget();
  Table t;
  t.header = {"data"};
  for (const auto& m : b.methods) {
    t.header.push_back(m + " e");
    t.header.push_back(m + " g_r");
    if (with_score) {
      t.header.push_back(m + " score e");
      t.header.push_back(m + " score g_r");
    }
  }
  std::vector<Series> series;
  for (const auto& m : b.methods) series.push_back(Series{m, {}, {}, {}});
  FigureSpec fig;
  fig.title = title;
  fig.ylabel = "success rate";
  fig.bars = true;
  std::vector<StatGroup> groups;
  int cat = 0;
  for (size_t d = 0; d < datasets.size(); ++d) {
    std::vector<std::string> row = {row_labels[d]};
    fig.categories.push_back(row_labels[d] + " e");
    fig.categories.push_back(row_labels[d] + " g_r");
    for (size_t k = 0; k < b.methods.size(); ++k) {
      std::vector<CellResult> cells;
      for (int s = 0; s < b.seeds; ++s) {
        CellSpec spec = datasets[d];
        spec.method = fm::parse_method(b.methods[k]);
        spec.seed = uint64_t(s);
        cells.push_back(x.run_cell(spec));
      }
      groups.push_back({row_labels[d], b.methods[k], cells});
      const Aggregate a = aggregate(cells);
      row.push_back(format_spread(a.e));
      row.push_back(format_spread(a.gr));
      if (with_score) {
        row.push_back(format_spread(a.score_e));
        row.push_back(format_spread(a.score_gr));
      }
      series[k].x.push_back(cat);
      series[k].y.push_back(a.e.mean);
      series[k].err.push_back(a.e.std);
      series[k].x.push_back(cat + 1);
      series[k].y.push_back(a.gr.mean);
      series[k].err.push_back(a.gr.std);
    }
    cat += 2;
    t.rows.push_back(row);
  }
  x.write(t, stem);
  x.write(statistics_table(groups), stem.string() + "_stats");
  x.plot(stem, fig, series);
  return t;
}

}  // namespace symflow::exp
