#include "common/mpi.h"

#include <mpi.h>

#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

namespace symflow::dist {
namespace {

void check(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw std::runtime_error(std::string(what) + ": " + std::string(msg, size_t(len)));
}

// MPI counts are int: a long buffer goes in pieces of at most 2^30 elements.
template <class T>
void allreduce_in_place(T* data, int64_t n, MPI_Datatype type, MPI_Op op, const char* what) {
  constexpr int64_t kChunk = int64_t(1) << 30;
  for (int64_t off = 0; off < n; off += kChunk) {
    const int count = int(std::min(kChunk, n - off));
    check(MPI_Allreduce(MPI_IN_PLACE, data + off, count, type, op, MPI_COMM_WORLD), what);
  }
}

// One int64 on rank 0 (MPI_Win_allocate: shared memory when the ranks share a machine), set and
// then read-and-incremented only by MPI's atomics (MPI_Fetch_and_op), inside one lock_all epoch
// that lasts the counter's life. Destroyed during a rank's stack unwinding, the counter waits in
// MPI_Win_free for the other ranks to end their work pass (each cell is then done by them).
class MpiCounter final : public WorkCounter {
 public:
  explicit MpiCounter(int rank) {
    const MPI_Aint bytes = rank == 0 ? MPI_Aint(sizeof(int64_t)) : 0;
    check(MPI_Win_allocate(bytes, int(sizeof(int64_t)), MPI_INFO_NULL, MPI_COMM_WORLD, &base_,
                           &win_),
          "MPI_Win_allocate (work counter)");
    check(MPI_Win_lock_all(MPI_MODE_NOCHECK, win_), "MPI_Win_lock_all (work counter)");
    if (rank == 0) {
      const int64_t zero = 0;
      int64_t old = 0;
      check(MPI_Fetch_and_op(&zero, &old, MPI_INT64_T, 0, 0, MPI_REPLACE, win_),
            "MPI_Fetch_and_op (work counter)");
      check(MPI_Win_flush(0, win_), "MPI_Win_flush (work counter)");
    }
    // The initial value is in place on rank 0 before any rank takes one.
    check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier (work counter)");
  }
  MpiCounter(const MpiCounter&) = delete;
  MpiCounter& operator=(const MpiCounter&) = delete;
  ~MpiCounter() override {
    MPI_Win_unlock_all(win_);
    MPI_Win_free(&win_);
  }
  int64_t next() override {
    const int64_t one = 1;
    int64_t got = -1;
    check(MPI_Fetch_and_op(&one, &got, MPI_INT64_T, 0, 0, MPI_SUM, win_),
          "MPI_Fetch_and_op (work counter)");
    check(MPI_Win_flush(0, win_), "MPI_Win_flush (work counter)");
    return got;
  }

 private:
  MPI_Win win_ = MPI_WIN_NULL;
  int64_t* base_ = nullptr;
};

class MpiComm final : public Comm {
 public:
  MpiComm() {
    check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
    check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
    MPI_Comm node;
    check(MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node),
          "MPI_Comm_split_type");
    check(MPI_Comm_size(node, &local_size_), "MPI_Comm_size");
    MPI_Comm_free(&node);
    char version[MPI_MAX_LIBRARY_VERSION_STRING];
    int len = 0;
    MPI_Get_library_version(version, &len);
    name_ = std::string(version, size_t(len));
    if (auto nl = name_.find_first_of(",\n"); nl != std::string::npos) name_.resize(nl);
    // Errors come back as return codes (check() turns them into exceptions with MPI's message).
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  }
  int rank() const override { return rank_; }
  int size() const override { return size_; }
  int local_size() const override { return local_size_; }
  std::string name() const override { return name_; }
  void allreduce_sum(float* d, int64_t n) override {
    allreduce_in_place(d, n, MPI_FLOAT, MPI_SUM, "MPI_Allreduce (float sum)");
  }
  void allreduce_sum(double* d, int64_t n) override {
    allreduce_in_place(d, n, MPI_DOUBLE, MPI_SUM, "MPI_Allreduce (double sum)");
  }
  void allreduce_max(int64_t* d, int64_t n) override {
    allreduce_in_place(d, n, MPI_INT64_T, MPI_MAX, "MPI_Allreduce (max)");
  }
  void allreduce_min(int64_t* d, int64_t n) override {
    allreduce_in_place(d, n, MPI_INT64_T, MPI_MIN, "MPI_Allreduce (min)");
  }
  void barrier() override { check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier"); }
  std::unique_ptr<WorkCounter> make_counter() override {
    return std::make_unique<MpiCounter>(rank_);
  }
  [[noreturn]] void abort(int code) override {
    std::fflush(stdout);
    std::fflush(stderr);
    MPI_Abort(MPI_COMM_WORLD, code);
    std::exit(code);  // MPI_Abort does not return; this keeps [[noreturn]] honest
  }

 private:
  int rank_ = 0, size_ = 1, local_size_ = 1;
  std::string name_;
};

std::unique_ptr<MpiComm>& world_comm() {
  static std::unique_ptr<MpiComm> c;
  return c;
}

}  // namespace

bool MpiSession::launched_by_mpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(v) != nullptr) return true;
  return false;
}

MpiSession::MpiSession(int* argc, char*** argv) {
  if (!launched_by_mpi()) return;
  int provided = 0;
  check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  if (provided < MPI_THREAD_FUNNELED) {
    MPI_Finalize();
    throw std::runtime_error("MPI_Init_thread: the MPI library does not provide "
                             "MPI_THREAD_FUNNELED (symflow computes with OpenMP threads)");
  }
  active_ = true;
  world_comm() = std::make_unique<MpiComm>();
}

MpiSession::~MpiSession() {
  if (!active_) return;
  world_comm().reset();
  MPI_Finalize();
}

Comm& MpiSession::world() {
  if (active_) return *world_comm();
  return serial();
}

}  // namespace symflow::dist
