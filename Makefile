# metawall: the two commands a new machine needs.
#   make demo   install what is missing, build, generate the default data set, run the whole
#               stack on loopback (tools/demo.sh: out/demo/wall.mp4, wall/, stats.json)
#   make live   the same set-up, then the stack live in a window until Ctrl-C, steered from a
#               phone's browser (tools/live.sh; needs a display)
#   make test   the same set-up, then every test (ctest)
#   make sanitize  the unit tests and fuzz replays under ASan and UBSan (build-asan/)
#   make bench  the same set-up, then the benchmarks
#   make package  the same set-up, then the Debian package (cpack: $(BUILD)/package/metawall_*.deb)
# CI sets WERROR=ON so that a warning fails the build.

BUILD     ?= build
JOBS      ?= $(shell nproc)
# Unset: the build directory keeps what it was configured with (no needless full rebuilds).
WERROR    ?=
SANITIZE  ?=
BUILDTYPE ?= RelWithDebInfo
CMAKE_ARGS ?=

# What the demo runs (tools/demo.sh): make demo builds only these, not the tests.
DEMO_TARGETS := metawall-prep metawall-launch metawall-stated metawall-renderd \
                metawall-compositord metawall-handheld
# make live also runs the web handheld and pairs phones with metawall-ctl.
LIVE_TARGETS := $(DEMO_TARGETS) metawall-webd metawall-ctl
# install-deps.sh runs again only when it changed since it last succeeded for this build tree
# (it installs only what is missing; `make deps` runs it whatever the stamp says).
DEPS_STAMP := $(BUILD)/.install-deps.stamp

.PHONY: all deps configure build build-demo demo live test sanitize bench fuzz format package clean

all: build

$(DEPS_STAMP): deploy/install-deps.sh
	./deploy/install-deps.sh
	@mkdir -p $(BUILD) && touch $@

deps:
	./deploy/install-deps.sh
	@mkdir -p $(BUILD) && touch $(DEPS_STAMP)

configure: $(DEPS_STAMP)
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=$(BUILDTYPE) \
	  $(if $(WERROR),-DMETAWALL_WERROR=$(WERROR)) $(if $(SANITIZE),-DMETAWALL_SANITIZE=$(SANITIZE)) \
	  $(CMAKE_ARGS)

build: configure
	cmake --build $(BUILD) -j $(JOBS)

build-demo: configure
	cmake --build $(BUILD) -j $(JOBS) --target $(DEMO_TARGETS)

demo: build-demo
	./tools/demo.sh $(BUILD)

live: configure
	cmake --build $(BUILD) -j $(JOBS) --target $(LIVE_TARGETS)
	./tools/live.sh $(BUILD)

test: build
	ctest --test-dir $(BUILD) --output-on-failure -j $(JOBS) -LE 'bench|soak'

# The unit tests and the fuzz replays built with AddressSanitizer and UBSan in their own tree
# (the daemons' integration tests stay in make test: under ASan they would take most of CI's time).
SAN_BUILD ?= build-asan
sanitize: $(DEPS_STAMP)
	cmake -S . -B $(SAN_BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMETAWALL_SANITIZE=ON \
	  $(if $(WERROR),-DMETAWALL_WERROR=$(WERROR)) $(CMAKE_ARGS)
	cmake --build $(SAN_BUILD) -j $(JOBS) --target metawall_unit_tests
	ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
	  ctest --test-dir $(SAN_BUILD) --output-on-failure -j $(JOBS) -L 'unit|fuzz' -LE 'bench|soak'

bench: build
	cmake --build $(BUILD) -j $(JOBS) --target metawall_bench
	./tests/bench/run.sh $(BUILD)

# The Debian package of the install rules (cmake/Packaging.cmake), from the built tree.
package: build
	cd $(BUILD) && cpack --config CPackConfig.cmake

# Coverage-guided fuzzing of every decoder with clang's libFuzzer, FUZZ_SECONDS each.
FUZZ_SECONDS ?= 60
fuzz:
	./deploy/install-deps.sh --fuzz
	CC=clang CXX=clang++ cmake -S . -B build-fuzz -DMETAWALL_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo
	cmake --build build-fuzz -j $(JOBS) --target $$(cd tests/fuzz && ls *_fuzz.cpp | sed 's/\.cpp//')
	for t in tests/fuzz/*_fuzz.cpp; do n=$$(basename $$t .cpp); c=tests/fuzz/corpus/$${n%_fuzz}; \
	  mkdir -p out/fuzz/$$n && ./build-fuzz/bin/$$n -max_total_time=$(FUZZ_SECONDS) out/fuzz/$$n $$c || exit 1; done

format:
	clang-format -i $$(git ls-files '*.cpp' '*.h')

clean:
	rm -rf $(BUILD)
