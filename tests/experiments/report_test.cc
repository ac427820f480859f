#include "experiments/report.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "tests/support/scratch.h"

namespace fs = std::filesystem;
using namespace symflow::exp;

static std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(Report, SpreadIsMeanAndSampleStd) {
  Spread s = spread_of({0.5, 0.7, 0.9});
  EXPECT_NEAR(s.mean, 0.7, 1e-12);
  EXPECT_NEAR(s.std, 0.2, 1e-12);
  EXPECT_EQ(format_spread(s), "0.70 ± 0.20");
  EXPECT_EQ(format_spread(spread_of({0.25})), "0.25");
}

TEST(Report, TableWritesMarkdownCsvJson) {
  fs::path dir = symflow::test::scratch_path("report_test");
  fs::remove_all(dir);
  Table t{{"method", "e, success"}, {{"baseline", "0.5"}, {"sym\"aug", "0.7"}}};
  t.write(dir / "table");
  EXPECT_EQ(slurp(dir / "table.md"),
            "| method | e, success |\n| --- | --- |\n| baseline | 0.5 |\n| sym\"aug | 0.7 |\n");
  EXPECT_EQ(slurp(dir / "table.csv"), "method,\"e, success\"\nbaseline,0.5\n\"sym\"\"aug\",0.7\n");
  auto j = nlohmann::json::parse(slurp(dir / "table.json"));
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[1]["method"], "sym\"aug");
  // No temporary file is left behind.
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  fs::remove_all(dir);
}

TEST(Report, PlotWritesPngAndSvg) {
  fs::path dir = symflow::test::scratch_path("plot_test");
  fs::remove_all(dir);
  FigureSpec spec;
  spec.title = "t";
  spec.bars = true;
  spec.categories = {"e", "g_r"};
  std::vector<Series> s = {{"baseline", {0, 1}, {0.6, 0.0}, {0.05, 0.0}},
                           {"symaug", {0, 1}, {0.6, 0.6}, {0.05, 0.04}}};
  ASSERT_TRUE(plot(dir / "fig", spec, s));
  EXPECT_GT(fs::file_size(dir / "fig.png"), 1000u);
  EXPECT_NE(slurp(dir / "fig.svg").find("<svg"), std::string::npos);
  fs::remove_all(dir);
}
