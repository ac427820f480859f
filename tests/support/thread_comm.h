// dist::Comm over the threads of one process, for testing data-parallel code without MPI: the
// "ranks" are std::threads, and a sum is taken in rank order (the same bits on every rank and
// every run). ThreadGroup::run(n, body) starts n ranks, calls body(comm) on each, and rethrows
// the first exception once all have returned.
//
//   test::ThreadGroup::run(2, [&](symflow::dist::Comm& comm) { fm::Trainer t(cfg, data, comm); ... });
#pragma once

#include <algorithm>
#include <atomic>
#include <barrier>
#include <deque>
#include <cstdlib>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/dist.h"

namespace symflow::test {

class ThreadGroup {
 public:
  static void run(int n, const std::function<void(dist::Comm&)>& body) {
    ThreadGroup g(n);
    std::vector<std::thread> threads;
    std::exception_ptr error;
    std::mutex m;
    for (int r = 0; r < n; ++r)
      threads.emplace_back([&, r] {
        Rank comm(g, r);
        try {
          body(comm);
        } catch (...) {
          std::lock_guard<std::mutex> lock(m);
          if (!error) error = std::current_exception();
        }
      });
    for (auto& t : threads) t.join();
    if (error) std::rethrow_exception(error);
  }

 private:
  explicit ThreadGroup(int n) : n_(n), slots_(size_t(n)), sync_(n) {}

  class Rank final : public dist::Comm {
   public:
    Rank(ThreadGroup& g, int r) : g_(g), r_(r) {}
    int rank() const override { return r_; }
    int size() const override { return g_.n_; }
    int local_size() const override { return g_.n_; }
    std::string name() const override { return "threads"; }
    void allreduce_sum(float* d, int64_t n) override { reduce(d, n, Op::kSum); }
    void allreduce_sum(double* d, int64_t n) override { reduce(d, n, Op::kSum); }
    void allreduce_max(int64_t* d, int64_t n) override { reduce(d, n, Op::kMax); }
    void allreduce_min(int64_t* d, int64_t n) override { reduce(d, n, Op::kMin); }
    void barrier() override { g_.sync_.arrive_and_wait(); }
    // The k-th counter of every rank is the group's k-th shared atomic.
    std::unique_ptr<dist::WorkCounter> make_counter() override {
      g_.sync_.arrive_and_wait();
      std::atomic<int64_t>* shared = nullptr;
      {
        std::lock_guard<std::mutex> lock(g_.counters_mutex_);
        if (size_t(counters_made_) == g_.counters_.size()) g_.counters_.emplace_back(0);
        shared = &g_.counters_[size_t(counters_made_++)];
      }
      g_.sync_.arrive_and_wait();
      return std::make_unique<Counter>(*shared);
    }
    [[noreturn]] void abort(int) override { std::abort(); }

   private:
    class Counter final : public dist::WorkCounter {
     public:
      explicit Counter(std::atomic<int64_t>& n) : n_(n) {}
      int64_t next() override { return n_.fetch_add(1); }

     private:
      std::atomic<int64_t>& n_;
    };
    enum class Op { kSum, kMax, kMin };
    template <class T>
    void reduce(T* d, int64_t n, Op op) {
      g_.slots_[size_t(r_)] = d;
      g_.sync_.arrive_and_wait();  // every rank's buffer is published
      std::vector<T> out(static_cast<const T*>(g_.slots_[0]),
                         static_cast<const T*>(g_.slots_[0]) + n);
      for (int q = 1; q < g_.n_; ++q) {
        const T* x = static_cast<const T*>(g_.slots_[size_t(q)]);
        for (int64_t i = 0; i < n; ++i)
          out[size_t(i)] = op == Op::kSum   ? out[size_t(i)] + x[i]
                           : op == Op::kMax ? std::max(out[size_t(i)], x[i])
                                            : std::min(out[size_t(i)], x[i]);
      }
      g_.sync_.arrive_and_wait();  // every rank has read every buffer
      std::copy(out.begin(), out.end(), d);
    }
    ThreadGroup& g_;
    int r_;
    int counters_made_ = 0;
  };

  int n_;
  std::vector<void*> slots_;
  std::barrier<> sync_;
  std::mutex counters_mutex_;
  std::deque<std::atomic<int64_t>> counters_;  // deque: the atomics never move
};

}  // namespace symflow::test
