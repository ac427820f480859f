// The smoke budget of every experiment, end to end: collect, train, evaluate, tables, figures,
// renders. It checks that every output exists and parses, not the numbers (smoke numbers mean
// nothing).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "experiments/experiment.h"
#include "flowmatch/dataset.h"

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

// Every line of metrics.jsonl parses and carries both success rates in [0, 1].
size_t expect_metrics(const fs::path& dir) {
  std::ifstream in(dir / "metrics.jsonl");
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line);
    EXPECT_GE(j.at("success_e").get<double>(), 0.0);
    EXPECT_LE(j.at("success_g_r").get<double>(), 1.0);
    ++n;
  }
  EXPECT_GT(n, 0u) << dir;
  auto cfg = nlohmann::json::parse(slurp(dir / "config.json"));
  EXPECT_EQ(cfg.at("budget").at("name"), "smoke");
  return n;
}

// Each test has its own folder (CTest runs them as separate processes, possibly at once).
class ReproduceSmoke : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            (std::string("symflow_reproduce_smoke_") +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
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
  EXPECT_EQ(expect_metrics(root() / "table1"), 2u * 4u * b.seeds);
  // The demonstrations are a valid data set from e only.
  fm::DemoDataset d = fm::load_dataset((root() / "table1" / "data" / "box_lift-default-e-3.h5").string());
  EXPECT_EQ(d.episodes.size(), 3u);
  for (const auto& ep : d.episodes) EXPECT_EQ(ep.config, sims::Config::kE);
  // Policy renders in e and g_r.
  for (const char* c : {"e", "g_r"}) {
    const fs::path png = root() / "table1" / "renders" / "box_lift-default-e-3" / "symaug" /
                         (std::string("seed0-") + c + "-0.png");
    EXPECT_TRUE(fs::exists(png)) << png;
    const fs::path gif = png.parent_path() / (std::string("seed0-") + c + "-0.gif");
    EXPECT_EQ(slurp(gif).substr(0, 3), "GIF");
  }
}

TEST_F(ReproduceSmoke, OtherExperiments) {
  exp::Budget b = exp::Budget::named("smoke");
  b.render_episodes = 0;
  exp::run_can_in_bowl(root() / "can", b);
  expect_table(root() / "can" / "can_in_bowl", 1);
  exp::run_spatial(root() / "spatial", b);
  expect_table(root() / "spatial" / "spatial_reach", 2);
  expect_table(root() / "spatial" / "spatial_cabinet_open", 2);
  exp::run_pusht(root() / "pusht", b);
  expect_table(root() / "pusht" / "pusht_sample_efficiency", 1);
  expect_table(root() / "pusht" / "pusht_zero_shot", 1);
  exp::run_sample_efficiency(root() / "eff", b);
  for (const char* t : {"reach", "box_lift", "cabinet_open", "can_in_bowl"})
    expect_table(root() / "eff" / (std::string("sample_efficiency_") + t), 1);
}

}  // namespace
