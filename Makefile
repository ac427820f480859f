# Thin wrapper over CMake. `make demo` and `make test` install what is missing, configure, build.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=
BUDGET ?= quick
OUT ?= results/table1-$(BUDGET)
# Extra arguments of `make demo`, e.g. ARGS="--set arch=mlp" for the MLP version.
ARGS ?=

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
	$(BUILD)/experiments/symflow reproduce table1 --budget $(BUDGET) --out $(OUT) $(ARGS)

bench: build
	$(BUILD)/bench/bench_fm_workloads --threads 2
	$(BUILD)/bench/flowmatch_train_step

format:
	find autodiff nn equivariance flowmatch sims experiments bench tests -name '*.h' -o -name '*.cc' | xargs clang-format -i

clean:
	rm -rf $(BUILD)
