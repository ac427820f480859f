// Spatial generalization: `reach` and `cabinet_open` in their narrow and wide variants
// (demonstrations from e and g_r). The gain of the symmetry-informed methods over the baseline
// should grow with the spread of the task.
#include <cstdio>

#include "experiments/experiment.h"

namespace symflow::exp {

void run_spatial(const std::filesystem::path& out_dir, const Budget& budget,
                 const Sweep& sweep) {
  const std::vector<std::string> tasks = budget.select_tasks("spatial");
  if (tasks.empty()) return;
  Experiment x(out_dir, budget, "spatial", sweep);
  for (const std::string& task : tasks) {
    std::vector<CellSpec> data;
    for (const std::string v : {"narrow", "wide"})
      data.push_back({task, v, fm::ConfigSet::kBoth, budget.demos, fm::Method::kBaseline, 0});
    Table t = method_comparison(x, data, {"narrow", "wide"}, out_dir / ("spatial_" + task),
                                "Spatial generalization, " + task + " (" + budget.name +
                                    " budget)");
    x.print("Spatial generalization, " + task + ":\n" + t.markdown() + "\n");
  }
}

}  // namespace symflow::exp
