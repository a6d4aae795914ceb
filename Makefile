# plumb: top-level entry points. Every target first installs missing Debian packages.
#   make          build everything but the benchmarks (build/plumb is the command line)
#   make test     build and run every test
#   make bench    build and run the benchmarks (accuracy and speed figures)
#   make demo     the paper's whole procedure on the built-in simulator
#   make format   clang-format the tree; make format-check fails on unformatted files

BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_BUILD_TYPE ?= RelWithDebInfo

.PHONY: all deps bench-deps configure cmake-build demo-build build test unit-test bench demo format format-check clean

all: build

# Subsystems add their own targets and steps in mk/*.mk:
#   BUILD_STEPS += my-target  (built by `make` with the CMake build, before any test)
#   TEST_STEPS += my-step     (run by `make test`, beside the unit tests under -j)
#   BENCH_STEPS += my-bench   (run by `make bench`)
#   DEMO_STEPS += my-demo     (run by `make demo`)
BUILD_STEPS :=
TEST_STEPS :=
BENCH_STEPS :=
DEMO_STEPS :=
# Ordering: make -j runs the prerequisites of a target in any order, so nothing may rely on
# the order in which they are listed. Every rule whose recipe runs an installed tool depends on
# `deps`, directly or through `configure` or `build`; a file target names it order-only
# (`out: in | deps`) so that it is not remade every time. `deps` runs once per make.
-include mk/*.mk

deps:
	@bash scripts/install-deps.sh

configure: deps
	@cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=$(CMAKE_BUILD_TYPE) >/dev/null

build: cmake-build $(BUILD_STEPS)

cmake-build: configure
	@cmake --build $(BUILD) -j $(JOBS)

# make demo builds only what it runs: the command line and the INDI driver (not the tests,
# the benchmarks or the AVR images, which the demo's simulated nodes do not use: they run the
# host build of the same firmware; `make firmware` builds the images).
DEMO_TARGETS := plumb indi_plumb
demo-build: configure
	@cmake --build $(BUILD) -j $(JOBS) --target $(DEMO_TARGETS)

unit-test: build
	@cd $(BUILD) && ctest --output-on-failure -j $(JOBS) --timeout 600

test: unit-test format-check $(TEST_STEPS)

bench-deps: deps
	@bash scripts/install-deps.sh bench

bench: build bench-deps $(BENCH_STEPS)
	@cmake --build $(BUILD) -j $(JOBS) --target plumb_benches
	@for b in $(BUILD)/bench/*; do [ -x "$$b" ] || continue; echo "== $$(basename $$b)"; "$$b" || exit 1; done

demo: demo-build $(DEMO_STEPS)

format: deps
	@find src -name '*.h' -o -name '*.cc' | xargs clang-format -i

format-check: deps
	@bad=$$(find src -name '*.h' -o -name '*.cc' | xargs clang-format --dry-run 2>&1 | grep -c warning || true); \
	if [ "$$bad" != "0" ]; then \
	  find src -name '*.h' -o -name '*.cc' | xargs clang-format --dry-run 2>&1 | grep warning | cut -d: -f1 | sort -u; \
	  echo "format-check: the files above are not clang-format clean; run 'make format'"; exit 1; \
	fi

clean:
	rm -rf $(BUILD)
