#include "experiments/report.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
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

// A gnuplot string literal holding `s` as plain text. Single-quoted: gnuplot runs `...` inside
// double-quoted strings as a shell command and expands backslash escapes there, but takes a
// single-quoted string literally ('' stands for one quote). A line break would end the command
// and start another, so control characters become spaces.
static std::string gp_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) {
    if (c == '\'') {
      q += "''";
    } else if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) {
      q += ' ';
    } else {
      q += c;
    }
  }
  return q + "'";
}

extern "C" char** environ;

namespace {

// The outcome of a program run without a shell.
struct ProcessResult {
  bool started = false;  // false: `error` says why it could not be started
  int exit_status = -1;  // its exit status when it exited, else -1
  int signal = 0;        // the signal that ended it, else 0
  std::string output;    // what it wrote to stdout and stderr
  std::string error;
};

// Runs args[0] (looked up on PATH) with the arguments args[1..] in the folder `dir`, through
// posix_spawnp: no shell ever sees an argument, so nothing in a path can execute. Standard input
// is /dev/null; standard output and error are collected. Waits for the program to end.
ProcessResult run_program(const std::vector<std::string>& args, const fs::path& dir) {
  ProcessResult r;
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    r.error = std::string("pipe: ") + std::strerror(errno);
    return r;
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
  posix_spawn_file_actions_adddup2(&fa, fds[1], 2);
  posix_spawn_file_actions_addchdir_np(&fa, dir.c_str());
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int rc = ::posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  ::close(fds[1]);
  if (rc != 0) {
    ::close(fds[0]);
    r.error = "cannot run " + args[0] + " in '" + dir.string() + "': " + std::strerror(rc);
    return r;
  }
  r.started = true;
  char buf[512];
  for (;;) {
    const ssize_t n = ::read(fds[0], buf, sizeof buf);
    if (n > 0) {
      r.output.append(buf, static_cast<size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) {
      r.error = std::string("waitpid: ") + std::strerror(errno);
      return r;
    }
  }
  if (WIFEXITED(status)) r.exit_status = WEXITSTATUS(status);
  if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
  return r;
}

}  // namespace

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
      cmd << (k ? ", \\\n     " : "") << gp_quote(dat_name) << " index " << k << " using ($1+"
          << off << "):2 with boxes title " << gp_quote(series[k].name) << ", "
          << gp_quote(dat_name) << " index " << k << " using ($1+" << off
          << "):2:3 with yerrorbars lc rgb 'black' pt 0 notitle";
    }
  } else {
    cmd << "plot ";
    for (size_t k = 0; k < series.size(); ++k)
      cmd << (k ? ", \\\n     " : "") << gp_quote(dat_name) << " index " << k
          << " using 1:2:3 with yerrorlines lw 2 title " << gp_quote(series[k].name);
  }
  // gnuplot writes the figures under temporary names, renamed into place once it succeeded. The
  // saved script names the final files (run by hand it remakes them); the temporary names come
  // in as variables on gnuplot's command line, so the script's bytes depend on nothing else.
  AtomicFile png_out(base + ".png"), svg_out(base + ".svg");
  const std::string png = png_out.tmp().filename().string();
  const std::string svg = svg_out.tmp().filename().string();
  const std::string file_stem = fs::path(base).filename().string();
  gp << "if (!exists('png_file')) png_file = " << gp_quote(file_stem + ".png") << "\n"
     << "if (!exists('svg_file')) svg_file = " << gp_quote(file_stem + ".svg") << "\n"
     << "set terminal pngcairo noenhanced size 900,540 font 'sans,11'\nset output png_file\n"
     << cmd.str() << "\n"
     << "set terminal svg noenhanced size 900,540 dynamic\nset output svg_file\n"
     << cmd.str() << "\nunset output\n";
  write_file_atomic(base + ".gp", gp.str());
  // gnuplot runs in the figure's folder (the script names its files relative to it), from an
  // argument vector: the path is never parsed by a shell. "./" keeps a name starting with '-'
  // from being read as an option.
  const fs::path dir =
      fs::path(base).has_parent_path() ? fs::path(base).parent_path() : fs::path(".");
  const std::string script = "./" + fs::path(base + ".gp").filename().string();
  const ProcessResult r = run_program(
      {"gnuplot", "-e", "png_file = " + gp_quote(png) + "; svg_file = " + gp_quote(svg), script},
      dir);
  if (!r.started) {
    std::fprintf(stderr, "symflow: cannot plot %s: %s\n", base.c_str(), r.error.c_str());
    return false;
  }
  if (r.exit_status != 0) {
    if (r.signal != 0) {
      std::fprintf(stderr, "symflow: gnuplot was killed by signal %d for %s: %s\n", r.signal,
                   base.c_str(), r.output.c_str());
    } else {
      std::fprintf(stderr, "symflow: gnuplot exited with status %d for %s: %s%s\n", r.exit_status,
                   base.c_str(), r.output.c_str(), r.error.c_str());
    }
    return false;
  }
  if (!fs::exists(png_out.tmp()) || !fs::exists(svg_out.tmp())) {
    std::fprintf(stderr, "symflow: gnuplot exited with status 0 but wrote no %s.png/.svg: %s\n",
                 base.c_str(), r.output.c_str());
    return false;
  }
  png_out.commit();
  svg_out.commit();
  return true;
}

}  // namespace symflow::exp
