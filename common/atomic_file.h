// Files that appear whole or not at all.
//
// Every file symflow writes (checkpoints, datasets, configs, tables, figures, videos) goes through
// AtomicFile: the bytes are written under a temporary name in the destination's folder and
// renamed into place once complete. rename(2) within one file system is atomic, so a reader (or a
// run interrupted by Ctrl-C, a full disk or an exception) sees either the old file or the
// complete new one, never half a file. The file's data is fsync'ed before the rename, so a
// machine crash cannot leave the new name on data that never reached the disk.
#pragma once

#include <filesystem>
#include <string>
#include <string_view>

namespace symflow {

class AtomicFile {
 public:
  // Creates the missing parent folders of `path`. The temporary name is
  // "<path>.tmp.<pid>.<n>", unique across processes and threads.
  explicit AtomicFile(std::filesystem::path path);
  // Removes the temporary file if commit() was not reached.
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  // Write here, by name (also for C libraries that open files themselves: HDF5, giflib, cairo).
  const std::filesystem::path& tmp() const { return tmp_; }
  const std::filesystem::path& path() const { return path_; }

  // Flushes the temporary file to disk (fsync), renames it onto path(), then fsyncs the folder
  // (best effort). Throws std::runtime_error naming both files if the temporary file is missing
  // or the fsync or the rename fails (the temporary file is then removed).
  void commit();

 private:
  std::filesystem::path path_, tmp_;
  bool committed_ = false;
};

// Writes `bytes` to `path` through an AtomicFile. Throws std::runtime_error naming the file when
// it cannot be opened or written (disk full) or renamed.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

}  // namespace symflow
