#include "common/atomic_file.h"

#include <unistd.h>

#include <atomic>
#include <fstream>
#include <stdexcept>
#include <system_error>

namespace symflow {

namespace fs = std::filesystem;

namespace {
std::atomic<unsigned long> g_counter{0};
}  // namespace

AtomicFile::AtomicFile(fs::path path) : path_(std::move(path)) {
  if (path_.empty()) throw std::invalid_argument("AtomicFile: empty file name");
  if (path_.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(path_.parent_path(), ec);
    if (ec)
      throw std::runtime_error(path_.string() + ": cannot create the folder '" +
                               path_.parent_path().string() + "': " + ec.message());
  }
  tmp_ = path_;
  tmp_ += ".tmp." + std::to_string(::getpid()) + "." + std::to_string(g_counter++);
}

AtomicFile::~AtomicFile() {
  if (!committed_) {
    std::error_code ec;
    fs::remove(tmp_, ec);  // best effort: nothing to report from a destructor
  }
}

void AtomicFile::commit() {
  if (committed_) return;
  std::error_code ec;
  if (!fs::exists(tmp_, ec))
    throw std::runtime_error(path_.string() + ": the temporary file '" + tmp_.string() +
                             "' was not written");
  fs::rename(tmp_, path_, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp_, ignored);
    throw std::runtime_error(path_.string() + ": cannot rename the temporary file '" +
                             tmp_.string() + "' into place: " + ec.message());
  }
  committed_ = true;
}

void write_file_atomic(const fs::path& path, std::string_view bytes) {
  AtomicFile f(path);
  {
    std::ofstream out(f.tmp(), std::ios::binary | std::ios::trunc);
    if (!out)
      throw std::runtime_error(path.string() + ": cannot open '" + f.tmp().string() +
                               "' for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) throw std::runtime_error(path.string() + ": write failed (disk full?)");
  }
  f.commit();
}

}  // namespace symflow
