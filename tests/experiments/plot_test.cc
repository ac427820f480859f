// The plot step runs gnuplot without a shell, and its script holds every string as text: nothing
// in an output path, a title or a series name may execute.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "experiments/report.h"

namespace fs = std::filesystem;
using namespace symflow::exp;

static std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

static bool on_path(const std::string& program) {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "");
  std::string d;
  while (std::getline(dirs, d, ':'))
    if (!d.empty() && ::access((fs::path(d) / program).c_str(), X_OK) == 0) return true;
  return false;
}

// A unique tag for this run's file names (several runs may share the temporary folder).
static std::string unique_tag() {
  return std::to_string(::getpid()) + "_" + std::to_string(std::random_device{}());
}

// Asserts that none of `names` exists in the test's working folder (where a shell started by the
// test would run) or in any of `dirs`, then removes whatever did appear.
static void expect_not_created(const std::vector<std::string>& names,
                               const std::vector<fs::path>& dirs) {
  std::vector<fs::path> where = dirs;
  where.push_back(fs::current_path());
  for (const auto& name : names) {
    for (const auto& d : where) {
      EXPECT_FALSE(fs::exists(d / name)) << (d / name) << " was created";
      fs::remove(d / name);
    }
  }
}

static const FigureSpec kSpec = {"t", "x", "y", false, {}, 0.0, 1.0, false};
static const std::vector<Series> kSeries = {{"a", {1, 2}, {0.2, 0.4}, {0.01, 0.02}}};

// Nothing in an output path may execute: gnuplot is started from an argument vector, no shell.
TEST(Report, PlotIntoAFolderNamedLikeShellCodeRunsNothing) {
  if (!on_path("gnuplot")) GTEST_SKIP() << "gnuplot is not on PATH";
  const std::string tag = unique_tag();
  const std::vector<std::string> m = {"pwned_sub_" + tag, "pwned_semi_" + tag, "pwned_tick_" + tag};
  const fs::path root = fs::temp_directory_path() / ("symflow_plot_folder_" + tag);
  const fs::path dir =
      root / ("x$(touch " + m[0] + ");touch " + m[1] + ";`touch " + m[2] + "` 'q\" \\");
  const bool ok = plot(dir / "fig", kSpec, kSeries);
  expect_not_created(m, {root, dir});
  ASSERT_TRUE(ok);
  EXPECT_GT(fs::file_size(dir / "fig.png"), 1000u);
  EXPECT_NE(slurp(dir / "fig.svg").find("<svg"), std::string::npos);
  fs::remove_all(root);
}

// Nor in a label: gnuplot runs `...` inside double-quoted strings and `!...` as a command, so the
// script holds every string single-quoted on one line.
TEST(Report, PlotLabelsAreTextNotGnuplotCommands) {
  if (!on_path("gnuplot")) GTEST_SKIP() << "gnuplot is not on PATH";
  const std::string tag = unique_tag();
  const std::vector<std::string> m = {"pwned_title_" + tag, "pwned_newline_" + tag,
                                      "pwned_series_" + tag};
  const fs::path dir = fs::temp_directory_path() / ("symflow_plot_labels_" + tag);
  FigureSpec spec = kSpec;
  spec.title = "t`touch " + m[0] + "`";
  spec.xlabel = "x\n!touch " + m[1];
  spec.ylabel = "it's \"y\" \\";
  std::vector<Series> s = {{"a`touch " + m[2] + "`", {1, 2}, {0.2, 0.4}, {0.01, 0.02}},
                           {"b\n!touch " + m[1], {1, 2}, {0.3, 0.5}, {}}};
  const bool ok = plot(dir / "fig", spec, s);
  expect_not_created(m, {dir});
  ASSERT_TRUE(ok);
  const std::string svg = slurp(dir / "fig.svg");
  EXPECT_NE(svg.find("touch " + m[0]), std::string::npos) << "the title is drawn as given";
  EXPECT_NE(svg.find("it's"), std::string::npos);
  fs::remove_all(dir);
}

// A figure stem starting with '-' is a file name, not a gnuplot option.
TEST(Report, PlotStemStartingWithDashIsAFile) {
  if (!on_path("gnuplot")) GTEST_SKIP() << "gnuplot is not on PATH";
  const fs::path dir = fs::temp_directory_path() / ("symflow_plot_dash_" + unique_tag());
  ASSERT_TRUE(plot(dir / "-e", kSpec, kSeries));
  EXPECT_GT(fs::file_size(dir / "-e.png"), 1000u);
  fs::remove_all(dir);
}

// A failing gnuplot is reported with its exit status and its message, and leaves no figure.
TEST(Report, PlotReportsGnuplotsExitStatus) {
  if (!on_path("gnuplot")) GTEST_SKIP() << "gnuplot is not on PATH";
  const fs::path dir = fs::temp_directory_path() / ("symflow_plot_fail_" + unique_tag());
  // A series without points: gnuplot stops with "x range is invalid" and exit status 1.
  testing::internal::CaptureStderr();
  const bool ok = plot(dir / "fig", kSpec, {{"empty", {}, {}, {}}});
  const std::string err = testing::internal::GetCapturedStderr();
  EXPECT_FALSE(ok);
  EXPECT_NE(err.find("gnuplot exited with status 1"), std::string::npos) << err;
  EXPECT_NE(err.find("range is invalid"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir / "fig.png"));
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  fs::remove_all(dir);
}

// The saved script names the final figures, not the temporary files gnuplot wrote first: run by
// hand in its folder it remakes them, and two runs of the same figure save the same script.
TEST(Report, SavedScriptNamesTheFinalFiguresAndRemakesThem) {
  if (!on_path("gnuplot")) GTEST_SKIP() << "gnuplot is not on PATH";
  const fs::path dir = fs::temp_directory_path() / ("symflow_plot_" + unique_tag());
  fs::create_directories(dir);
  ASSERT_TRUE(plot(dir / "fig", kSpec, kSeries));
  const std::string script = slurp(dir / "fig.gp");
  EXPECT_EQ(script.find(".tmp."), std::string::npos) << script;
  EXPECT_NE(script.find("'fig.png'"), std::string::npos) << script;
  ASSERT_TRUE(plot(dir / "fig", kSpec, kSeries));
  EXPECT_EQ(slurp(dir / "fig.gp"), script);
  fs::remove(dir / "fig.png");
  fs::remove(dir / "fig.svg");
  const std::string cmd = "cd '" + dir.string() + "' && gnuplot fig.gp > /dev/null 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_GT(fs::file_size(dir / "fig.png"), 8u);
  EXPECT_GT(fs::file_size(dir / "fig.svg"), 8u);
  fs::remove_all(dir);
}
