#include "common/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <system_error>

namespace symflow {

namespace fs = std::filesystem;

namespace {
std::atomic<unsigned long> g_counter{0};

// fsync(2) of a file by name; 0 or the errno of the open or the fsync. O_NONBLOCK: a FIFO in the
// way must not hang the open (its fsync then fails with EINVAL).
int fsync_file(const fs::path& p) {
  const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return errno;
  int err = 0;
  while (::fsync(fd) != 0) {
    if (errno == EINTR) continue;
    err = errno;
    break;
  }
  ::close(fd);
  return err;
}

// fsync(2) of a folder, best effort: some file systems refuse it, and the file is complete and
// in place either way.
void fsync_folder(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;
  while (::fsync(fd) != 0 && errno == EINTR) {
  }
  ::close(fd);
}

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
  // The data must be on disk before the name points at it: without the fsync a crash soon after
  // the rename can leave the new name on an empty or partial file (ext4, xfs: the rename may
  // reach the journal before the data blocks).
  if (const int err = fsync_file(tmp_)) {
    std::error_code ignored;
    fs::remove(tmp_, ignored);
    throw std::runtime_error(path_.string() + ": cannot flush the temporary file '" +
                             tmp_.string() + "' to disk (fsync): " + std::strerror(err));
  }
  fs::rename(tmp_, path_, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp_, ignored);
    throw std::runtime_error(path_.string() + ": cannot rename the temporary file '" +
                             tmp_.string() + "' into place: " + ec.message());
  }
  committed_ = true;
  // The folder's entry for the new name on disk too.
  fsync_folder(path_.has_parent_path() ? path_.parent_path() : fs::path("."));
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
