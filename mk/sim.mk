# The simulated robot (sim/): build/dwt-robot-sim runs the firmware ELF in Debian's
# libsimavr with the motors, drivers, encoders and the robot (lib/dwt, compiled natively)
# around it.
#   make sim        build/dwt-robot-sim
#   make test-hil   pytest host/tests_hil (firmware ELF in the simulated robot)
#   make test-sim-sanitized  the same on build/san/dwt-robot-sim (ASan, UBSan)
#   make bench-sim  flash/RAM/stack/cycle/tick-rate figures into bench/results.json
#   make bench-stages  the control step's library stages, each timed alone: bench/stages.json
#   make bench-usb  the USB stack's flash and RAM, the step's start jitter with USB busy
#   make sim-sanitized  build/san/dwt-robot-sim (ASan, UBSan)
.PHONY: sim sim-sanitized test-hil test-sim-sanitized bench-sim

APT_EXTRA += libsimavr-dev libelf-dev pkg-config

SIM_BIN      := build/dwt-robot-sim
SIM_SRCS     := $(wildcard sim/*.cpp)
SIM_LIB_SRCS := $(wildcard lib/dwt/src/*.cpp)

SIM_CXX ?= g++
# Recursive (=): pkg-config runs only when building, after setup installed libsimavr-dev.
# avr-libc's headers come after the host's (-idirafter): only <avr/iom328p.h> is taken
# from there, for the register addresses (sim/avr_regs.h).
SIM_CXXFLAGS = -std=gnu++17 -O2 -Wall -Wextra -MMD -MP -Ilib/dwt/src -Isim \
               -idirafter /usr/lib/avr/include $(shell pkg-config --cflags simavr)
SIM_LDLIBS   = $(shell pkg-config --libs simavr) -lelf -lutil -lpthread

sim: $(SIM_BIN)

# The simulator $(1), its objects in $(2), built with the extra flags $(3): once as the
# user's binary, once under the sanitizers (test-sim-sanitized below). The whole native
# library goes into an archive: the linker takes only what the simulator uses.
define sim_build
$(1): $(patsubst sim/%.cpp,$(2)/sim/%.o,$(SIM_SRCS)) $(2)/libdwt-native.a
	$$(SIM_CXX) $(3) -o $$@ $$^ $$(SIM_LDLIBS)

$(2)/libdwt-native.a: $(patsubst lib/dwt/src/%.cpp,$(2)/lib/%.o,$(SIM_LIB_SRCS))
	rm -f $$@
	ar rcs $$@ $$^

$(2)/sim/%.o: sim/%.cpp | $$(SETUP_STAMP)
	@mkdir -p $$(@D)
	$$(SIM_CXX) $$(SIM_CXXFLAGS) $(3) -c $$< -o $$@

$(2)/lib/%.o: lib/dwt/src/%.cpp | $$(SETUP_STAMP)
	@mkdir -p $$(@D)
	$$(SIM_CXX) $$(SIM_CXXFLAGS) $(3) -c $$< -o $$@

-include $(patsubst sim/%.cpp,$(2)/sim/%.d,$(SIM_SRCS)) \
         $(patsubst lib/dwt/src/%.cpp,$(2)/lib/%.d,$(SIM_LIB_SRCS))
endef

$(eval $(call sim_build,$(SIM_BIN),build/sim-obj,))

# Under ASan and UBSan, every finding fatal. libsimavr itself is not instrumented.
SIM_SAN_BIN   := build/san/dwt-robot-sim
SIM_SAN_FLAGS := -O1 -g -fno-omit-frame-pointer -fno-sanitize-recover=all \
                 -fsanitize=address,undefined,float-cast-overflow
$(eval $(call sim_build,$(SIM_SAN_BIN),build/san/obj,$(SIM_SAN_FLAGS)))

sim-sanitized: $(SIM_SAN_BIN)

# The HIL suite builds the firmware itself (and skips, with the reason, if it cannot).
test-hil: $(SETUP_STAMP) sim
	$(call header,test-hil: pytest host/tests_hil)
	$(VENV)/bin/pytest -q host/tests_hil

bench-sim: $(SETUP_STAMP) sim firmware
	$(call header,bench-sim)
	$(PYTHON) host/tests_hil/bench_sim.py --repo . --out bench/results.json

# The HIL suite again, on the sanitized simulator (simrobot.py's DWT_HIL_SIM), through
# tools/sim-sanitized, which copies the simulator's stderr into SIM_SAN_LOG: any
# sanitizer report there fails the step, whatever the tests made of it.
SIM_SAN_LOG := build/san/stderr.log
SIM_SAN_REPORT := runtime error:|ERROR: [A-Za-z]+Sanitizer|SUMMARY: [A-Za-z]+Sanitizer
test-sim-sanitized: $(SETUP_STAMP) $(SIM_SAN_BIN) firmware
	$(call header,test-sim-sanitized: pytest host/tests_hil on $(SIM_SAN_BIN))
	: >$(SIM_SAN_LOG)
	status=0; DWT_HIL_SIM=tools/sim-sanitized DWT_SAN_LOG=$(CURDIR)/$(SIM_SAN_LOG) \
	  $(VENV)/bin/pytest -q -p no:cacheprovider host/tests_hil || status=$$?; \
	if grep -E -m 20 -B 2 -A 12 '$(SIM_SAN_REPORT)' $(SIM_SAN_LOG); then \
	  echo "test-sim-sanitized: sanitizer reports in $(SIM_SAN_LOG)" >&2; status=1; fi; \
	exit $$status

TEST_STEPS  += test-hil test-sim-sanitized
BENCH_STEPS += bench-sim

.PHONY: bench-usb
bench-usb: $(SETUP_STAMP) sim firmware
	$(call header,bench-usb)
	$(PYTHON) host/tests_hil/bench_usb.py --repo . --out bench/results.json

BENCH_STEPS += bench-usb

# host/tests has one end-to-end `dwt hil` test that needs the simulator and the ELF: build
# them first so that it runs rather than skips.
test-python: sim firmware

# The control step's library stages, each timed alone on the AVR (bench/stages/main.cpp,
# built by env bench_stages of platformio.ini) in the simulator: bench/stages.json.
# bench-stages-elf only builds it (test_bench_stages.py runs it too).
.PHONY: bench-stages bench-stages-elf
bench-stages-elf: $(SETUP_STAMP)
	$(PIO) run -e bench_stages

bench-stages: bench-stages-elf sim
	$(call header,bench-stages)
	$(PYTHON) host/tests_hil/bench_stages.py --out bench/stages.json

BENCH_STEPS += bench-stages

# sim/checks: programs that check a rule of the chip on the simulated one (env sim_checks;
# test_interrupt_timing.py builds them with this).
.PHONY: sim-checks-elf
sim-checks-elf: $(SETUP_STAMP)
	$(PIO) run -e sim_checks
