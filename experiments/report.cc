#include "experiments/report.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "common/atomic_file.h"

namespace symflow::exp {

namespace fs = std::filesystem;

void append_jsonl(const fs::path& path, const nlohmann::json& record) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::app);
  if (!out) throw std::runtime_error("cannot open '" + path.string() + "' for appending");
  out << record.dump() << '\n';
}

Spread spread_of(const std::vector<double>& v) {
  Spread s;
  s.n = static_cast<int>(v.size());
  if (v.empty()) return s;
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  if (v.size() > 1) {
    double ss = 0;
    for (double x : v) ss += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(ss / (v.size() - 1));
  }
  return s;
}

std::string format_spread(const Spread& s, int digits) {
  char buf[64];
  if (s.n <= 1)
    std::snprintf(buf, sizeof buf, "%.*f", digits, s.mean);
  else
    std::snprintf(buf, sizeof buf, "%.*f ± %.*f", digits, s.mean, digits, s.std);
  return buf;
}

std::string Table::markdown() const {
  std::ostringstream o;
  auto row = [&](const std::vector<std::string>& r) {
    o << "|";
    for (const auto& c : r) o << " " << c << " |";
    o << "\n";
  };
  row(header);
  o << "|";
  for (size_t i = 0; i < header.size(); ++i) o << " --- |";
  o << "\n";
  for (const auto& r : rows) row(r);
  return o.str();
}

static std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += (c == '"') ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string Table::csv() const {
  std::ostringstream o;
  auto row = [&](const std::vector<std::string>& r) {
    for (size_t i = 0; i < r.size(); ++i) o << (i ? "," : "") << csv_field(r[i]);
    o << "\n";
  };
  row(header);
  for (const auto& r : rows) row(r);
  return o.str();
}

nlohmann::json Table::json() const {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& r : rows) {
    nlohmann::json obj;
    for (size_t i = 0; i < header.size() && i < r.size(); ++i) obj[header[i]] = r[i];
    j.push_back(obj);
  }
  return j;
}

void Table::write(const fs::path& stem) const {
  write_file_atomic(fs::path(stem.string() + ".md"), markdown());
  write_file_atomic(fs::path(stem.string() + ".csv"), csv());
  write_file_atomic(fs::path(stem.string() + ".json"), json().dump(2) + "\n");
}

static std::string gp_quote(const std::string& s) {
  std::string q = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') q += '\\';
    q += c;
  }
  return q + "\"";
}

bool plot(const fs::path& stem, const FigureSpec& spec, const std::vector<Series>& series) {
  const std::string base = stem.string();
  // Data: one block per series (separated by two blank lines, addressed by `index`).
  std::ostringstream dat;
  for (const auto& s : series) {
    dat << "# " << s.name << "\n";
    for (size_t i = 0; i < s.x.size(); ++i)
      dat << s.x[i] << " " << s.y[i] << " " << (i < s.err.size() ? s.err[i] : 0.0) << "\n";
    dat << "\n\n";
  }
  write_file_atomic(base + ".dat", dat.str());

  std::ostringstream gp;
  gp << "set title " << gp_quote(spec.title) << "\n"
     << "set xlabel " << gp_quote(spec.xlabel) << "\n"
     << "set ylabel " << gp_quote(spec.ylabel) << "\n"
     << "set yrange [" << spec.ymin << ":" << spec.ymax << "]\n"
     << "set key outside right top\nset grid ytics\n";
  if (spec.logx) gp << "set logscale x 2\n";
  const std::string dat_name = fs::path(base + ".dat").filename().string();
  std::ostringstream cmd;
  if (spec.bars) {
    const int n = static_cast<int>(series.size());
    const double w = 0.8 / std::max(n, 1);
    gp << "set style fill solid 0.8 border -1\nset boxwidth " << w << "\n";
    gp << "set xtics (";
    for (size_t i = 0; i < spec.categories.size(); ++i)
      gp << (i ? ", " : "") << gp_quote(spec.categories[i]) << " " << i;
    gp << ")\nset xrange [-0.6:" << (spec.categories.size() - 0.4) << "]\n";
    cmd << "plot ";
    for (int k = 0; k < n; ++k) {
      const double off = (k - (n - 1) / 2.0) * w;
      cmd << (k ? ", \\\n     " : "") << gp_quote(dat_name) << " index " << k << " using ($1+" << off
          << "):2 with boxes title " << gp_quote(series[k].name) << ", " << gp_quote(dat_name)
          << " index " << k << " using ($1+" << off << "):2:3 with yerrorbars lc rgb 'black' pt 0 notitle";
    }
  } else {
    cmd << "plot ";
    for (size_t k = 0; k < series.size(); ++k)
      cmd << (k ? ", \\\n     " : "") << gp_quote(dat_name) << " index " << k
          << " using 1:2:3 with yerrorlines lw 2 title " << gp_quote(series[k].name);
  }
  // gnuplot writes the figures under temporary names, renamed into place once it succeeded.
  AtomicFile png_out(base + ".png"), svg_out(base + ".svg");
  const std::string png = png_out.tmp().filename().string();
  const std::string svg = svg_out.tmp().filename().string();
  gp << "set terminal pngcairo noenhanced size 900,540 font 'sans,11'\nset output " << gp_quote(png) << "\n"
     << cmd.str() << "\n"
     << "set terminal svg noenhanced size 900,540 dynamic\nset output " << gp_quote(svg) << "\n"
     << cmd.str() << "\nunset output\n";
  write_file_atomic(base + ".gp", gp.str());
  const fs::path dir = fs::path(base).has_parent_path() ? fs::path(base).parent_path() : fs::path(".");
  const std::string run = "cd " + gp_quote(dir.string()) + " && gnuplot " +
                          gp_quote(fs::path(base + ".gp").filename().string()) + " 2>&1";
  FILE* p = ::popen(run.c_str(), "r");
  if (!p) {
    std::fprintf(stderr, "symflow: cannot start gnuplot for %s\n", base.c_str());
    return false;
  }
  std::string out;
  char buf[256];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int rc = ::pclose(p);
  if (rc != 0 || !fs::exists(png_out.tmp()) || !fs::exists(svg_out.tmp())) {
    std::fprintf(stderr, "symflow: gnuplot failed for %s: %s\n", base.c_str(), out.c_str());
    return false;
  }
  png_out.commit();
  svg_out.commit();
  return true;
}

}  // namespace symflow::exp
