// The OpenMP wait policy of symflow's programs (the `symflow` program and the benchmarks that
// stand for it).
#pragma once

namespace symflow {

// libgomp's default barrier wait (GOMP_SPINCOUNT 300000) spins for up to a few milliseconds
// before sleeping. Two jobs on the two cores then spin against each other: each training ran at
// 0.22x (MLP) and 0.06x (transformer) of its speed alone. With 1000 spins a waiting thread soon
// gives its core away: 0.55x to 0.6x of the solo speed, and no solo speed measurably lost
// (OMP_WAIT_POLICY=passive lost about 10 % on the MLP step). A spinning OpenMP thread also holds
// the core the helper thread of batch-1 inference needs (autodiff/helper_thread.h): the W1
// velocity took 0.050 ms after a training phase with the default, 0.025 with 1000 spins
// (docs/benchmarks.md). libgomp reads its environment once, when it is loaded, before main; so
// when the user has chosen neither OMP_WAIT_POLICY nor GOMP_SPINCOUNT, this sets
// GOMP_SPINCOUNT=1000 and starts the program again with `argv` (once: the second start finds
// it set). Should the exec fail, the program goes on with the library's default. Call it first
// in main, before any thread exists.
void default_openmp_wait(char** argv);

}  // namespace symflow
