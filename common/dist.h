// A group of cooperating processes: what data-parallel training and the reproduction sweep need
// of MPI, behind an interface that the libraries use without depending on MPI.
//
//   dist::serial()          the one-process group (rank 0 of 1): every collective is the identity
//   dist::MpiComm (mpi.h)   MPI_COMM_WORLD, built only when CMake finds MPI (SYMFLOW_WITH_MPI)
//
// Every collective must be called by every rank of the group, in the same order. Sums over
// ranks are MPI's: for a fixed rank count the same bits on every run; the trainer checks that
// every rank holds the same parameters (see fm::Trainer).
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

namespace symflow::dist {

// A counter shared by the ranks of a group, for handing out work to whichever rank asks first:
// next() returns 0, 1, 2, ... over the whole group, each value to exactly one caller, and the
// other ranks take no part in it (under MPI a passive-target atomic on rank 0's window, which
// progresses while rank 0 computes). The counter itself is made and freed collectively
// (Comm::make_counter, the destructor).
class WorkCounter {
 public:
  virtual ~WorkCounter() = default;
  virtual int64_t next() = 0;
};

class Comm {
 public:
  virtual ~Comm() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  // The number of ranks of this group on this machine (to share its cores between them).
  virtual int local_size() const = 0;
  // "serial" or the MPI library's name and version.
  virtual std::string name() const = 0;

  // data[i] <- sum over ranks of data[i], in place, on every rank.
  virtual void allreduce_sum(float* data, int64_t n) = 0;
  virtual void allreduce_sum(double* data, int64_t n) = 0;
  // data[i] <- max / min over ranks, in place, on every rank.
  virtual void allreduce_max(int64_t* data, int64_t n) = 0;
  virtual void allreduce_min(int64_t* data, int64_t n) = 0;
  virtual void barrier() = 0;
  // A new WorkCounter starting at 0. Collective: every rank calls it, in the same order, and
  // every rank destroys its counter (also collectively) before the group ends.
  virtual std::unique_ptr<WorkCounter> make_counter() = 0;
  // Ends every process of the group with `code` (a failure that the other ranks cannot see).
  [[noreturn]] virtual void abort(int code) = 0;

  bool is_root() const { return rank() == 0; }
};

// An error that every rank of the group throws together (after a collective that told each of
// them), so that each can end normally. Any other exception under MPI is one rank's alone, and
// the program must abort the group rather than leave the others waiting in a collective.
class CollectiveError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The group of one process.
Comm& serial();

// True if every rank holds the same `value` (one min and one max reduction).
bool same_on_all_ranks(Comm& comm, int64_t value);

}  // namespace symflow::dist
