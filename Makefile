# The two commands of the README: `make demo` and `make test`. Each installs the missing
# Debian packages first (apt-get, as root or through sudo), then builds in build/.

BUILD       ?= build
JOBS        ?= 2
BUILD_TYPE  ?= RelWithDebInfo
# Line tables only (-g1): backtraces keep file:line, and the Eigen-heavy test files compile in
# about 0.6x the time of full -g (docs/performance.md, "Build and CI time").
OPT_FLAGS   ?= -O2 -g1 -DNDEBUG
# The sanitizer build: -Og instead of -O0 runs the suite about 10x faster under ASan/UBSan and
# compiles faster too; assertions stay on (no NDEBUG), Eigen's bounds checks included.
SAN_FLAGS   ?= -Og -g1
PYTHON      ?= /usr/bin/python3
PACKAGES    := cmake g++ make libeigen3-dev libfcl-dev libccd-dev catch2 libbenchmark-dev \
               python3-matplotlib python3-numpy
SUDO        := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: all deps configure build test sanitize demo bench format clean

all: build

deps:
	@missing=""; for p in $(PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  $(SUDO) apt-get update -q && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $$missing; \
	else echo "all Debian packages present"; fi

configure: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=$(BUILD_TYPE) \
	  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$(OPT_FLAGS)"

build: configure
	cmake --build $(BUILD) -j $(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure --no-tests=error -j $(JOBS)

# The whole unit suite again under AddressSanitizer + UndefinedBehaviorSanitizer.
sanitize: deps
	cmake -S . -B $(BUILD)-sanitize -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="$(SAN_FLAGS)" \
	  -DUNDERSTORY_SANITIZE=ON \
	  -DUNDERSTORY_BUILD_BENCHMARKS=OFF -DUNDERSTORY_BUILD_EXAMPLES=OFF
	cmake --build $(BUILD)-sanitize -j $(JOBS)
	cd $(BUILD)-sanitize && ctest --output-on-failure --no-tests=error -j $(JOBS) -L sanitize

# The main job: one dense-forest flight at S_max = 2 m/s (default seed), its metrics, CSVs
# and plots in build/demo/. Without matplotlib the plots are skipped with a hint.
demo: build
	./$(BUILD)/examples/forest_flight $(BUILD)/demo
	@$(PYTHON) examples/plot_flight.py --dir $(BUILD)/demo || \
	  echo "plots skipped: apt-get install python3-matplotlib python3-numpy, then make demo"

bench: deps
	cmake -S . -B $(BUILD)-release -DCMAKE_BUILD_TYPE=Release -DUNDERSTORY_BUILD_TESTS=OFF
	cmake --build $(BUILD)-release -j $(JOBS)
	@for b in $(BUILD)-release/benchmarks/bench_*; do [ -x $$b ] && echo "== $$b" && $$b; done

format:
	clang-format -i $$(git ls-files '*.hpp' '*.cpp')

clean:
	rm -rf $(BUILD) $(BUILD)-sanitize $(BUILD)-release
