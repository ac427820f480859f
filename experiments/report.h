// Output of the experiments: tables (markdown, CSV, JSON), figures (PNG and SVG through gnuplot),
// JSON-lines metrics, all written atomically (temporary file, then rename).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/atomic_file.h"

namespace symflow::exp {

// Files are written with symflow::write_file_atomic / symflow::AtomicFile (common/atomic_file.h).
using symflow::write_file_atomic;

// Appends one JSON object as a line to a JSON-lines file (creates it if needed).
void append_jsonl(const std::filesystem::path& path, const nlohmann::json& record);

// Mean and sample standard deviation of per-seed values (std = 0 for a single value).
struct Spread {
  double mean = 0.0;
  double std = 0.0;
  int n = 0;
};
Spread spread_of(const std::vector<double>& values);
// "0.63 ± 0.05" (or "0.63" when n == 1).
std::string format_spread(const Spread& s, int digits = 2);

// A table of strings with a header row, written as markdown, CSV and JSON (a list of objects).
struct Table {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;

  std::string markdown() const;
  std::string csv() const;
  nlohmann::json json() const;
  // Writes <stem>.md, <stem>.csv, <stem>.json.
  void write(const std::filesystem::path& stem) const;
};

// A named series of (x, y, y_err) points for a figure.
struct Series {
  std::string name;
  std::vector<double> x, y, err;
};

struct FigureSpec {
  std::string title;
  std::string xlabel;
  std::string ylabel;
  bool bars = false;  // grouped bar chart over categories (x = category index) instead of lines
  std::vector<std::string> categories;  // bar-chart category labels
  double ymin = 0.0, ymax = 1.05;
  bool logx = false;
};

// Draws the figure with gnuplot into <stem>.png and <stem>.svg (data in <stem>.dat, script in
// <stem>.gp so a user can edit and re-run it). Returns false, with a message on stderr, when
// gnuplot is missing or fails: the numbers are still in the tables.
bool plot(const std::filesystem::path& stem, const FigureSpec& spec, const std::vector<Series>& series);

}  // namespace symflow::exp
