// dist::Comm over MPI (built only when CMake finds MPI: -DSYMFLOW_WITH_MPI=AUTO|ON, the
// definition SYMFLOW_HAVE_MPI). Open MPI from Debian (libopenmpi-dev, openmpi-bin) is the one
// tested; any MPI-3 library should do.
//
//   int main(int argc, char** argv) {
//     symflow::dist::MpiSession mpi(&argc, &argv);   // MPI_Init iff started by mpirun / srun
//     symflow::dist::Comm& world = mpi.world();      // MPI_COMM_WORLD, or dist::serial()
//     ...
//   }                                                // MPI_Finalize
#pragma once

#include "common/dist.h"

namespace symflow::dist {

class MpiSession {
 public:
  // Initialises MPI (thread level FUNNELED: only the main thread calls MPI, OpenMP threads
  // compute) when the process was started by an MPI launcher, and does nothing otherwise, so
  // that the program runs without mpirun exactly as a build without MPI does.
  MpiSession(int* argc, char*** argv);
  ~MpiSession();  // MPI_Finalize
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;

  Comm& world();
  bool active() const { return active_; }

  // Whether the environment shows an MPI launcher (Open MPI's mpirun, PMIx or PMI: srun).
  static bool launched_by_mpi();

 private:
  bool active_ = false;
};

}  // namespace symflow::dist
