# Thin wrapper over CMake. `make demo` and `make test` install what is missing, configure, build.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
BUDGET ?= quick
OUT ?= results/table1-$(BUDGET)
# Extra arguments of `make demo`, e.g. ARGS="--set arch=mlp" for the MLP version.
ARGS ?=
# RANKS=2: `make demo` runs the cells in 2 processes of 1 thread each under mpirun, each cell to
# whichever is free (docs/distributed.md; the same files as the serial run with --threads 1).
# On 2 cores the paper-budget Table I took 51 min against 63 serially (benchmarks.md).
RANKS ?= 1
MPIRUN ?= mpirun
ifeq ($(RANKS),1)
LAUNCH :=
else
# Open MPI refuses to run as root unless told (containers); --oversubscribe: ranks beyond slots.
LAUNCH := OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 $(MPIRUN) --oversubscribe -np $(RANKS)
endif

.PHONY: deps configure build test demo bench clean format

deps:
	bash scripts/install_deps.sh

configure: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)

build: configure
	cmake --build $(BUILD) -j $(JOBS)

# OpenMP threads sleep instead of spinning while they wait (results do not depend on it): CTest
# runs two 2-thread tests at once on 2 cores, and spinning barriers then slow them 10-40x.
test: build
	cd $(BUILD) && OMP_WAIT_POLICY=$${OMP_WAIT_POLICY:-passive} ctest --output-on-failure -j $(JOBS) --timeout 900

demo: build
	$(LAUNCH) $(BUILD)/experiments/symflow reproduce table1 --budget $(BUDGET) --out $(OUT) $(ARGS)

bench: build
	$(BUILD)/bench/bench_fm_workloads --threads 2
	$(BUILD)/bench/flowmatch_train_step

format:
	find autodiff nn equivariance flowmatch sims experiments bench tests -name '*.h' -o -name '*.cc' | xargs clang-format -i

clean:
	rm -rf $(BUILD)
