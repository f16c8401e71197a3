# goniolab - one entry point: make, make test, make bench, make run, make install.
CC      ?= cc
PREFIX  ?= /usr/local
DESTDIR ?=
PKGS    := gsl inih jansson libmodbus libusb-1.0 libgpiod sqlite3 libmicrohttpd libcurl
CFLAGS  ?= -O2 -g
CFLAGS  += -std=c11 -D_XOPEN_SOURCE=700 -Wall -Wextra -Werror $(INC) $(PKG_CFLAGS)
LDLIBS   = $(PKG_LIBS) -lm -pthread -lutil
# The packages' flags are asked for when a rule first needs them, once
# (deferred, then kept): `make test` and `make run` install the packages
# before anything is compiled, so pkg-config must not run while the
# Makefile is read (a fresh machine printed a dozen "Package gsl was not
# found" before the installation).
PKG_CFLAGS = $(eval PKG_CFLAGS := $(shell pkg-config --cflags $(PKGS)))$(PKG_CFLAGS)
PKG_LIBS = $(eval PKG_LIBS := $(shell pkg-config --libs $(PKGS)))$(PKG_LIBS)
TEST_LIBS = $(eval TEST_LIBS := $(shell pkg-config --libs cmocka 2>/dev/null))$(TEST_LIBS)

# Each layer sees its own public headers (<module>/include/) and those of
# the layers below it, nothing else: an upward or internal include does not
# compile. A module's internal headers sit beside its sources, where only
# its own files find them (#include "..." looks beside the including file
# first). The daemon's public headers name types of sim/, fit/ and
# drivers/, so its clients see those public headers too. Tests, fuzz
# targets and the reference solver are white-box: they see everything.
INC_SIM    := -Isim/include
INC_FIT    := -Ifit/include $(INC_SIM)
INC_DRV    := -Idrivers/include
INC_MOCK   := -Itests/mock/include $(INC_DRV) $(INC_SIM)
INC_DAEMON := -Idaemon/include $(INC_FIT) $(INC_DRV) -Itests/mock/include
INC_WEB    := -Iweb/include $(INC_DAEMON)
INC_CLI    := -Icli -Iweb/include $(INC_DAEMON)
# everything, for the white-box rest (each layer's objects get their own below)
INC        := $(INC_WEB) -Isim -Ifit -Idrivers -Idaemon -Iweb -Icli -Itests -Itests/mock

SIM_SRC := $(wildcard sim/*.c)
FIT_SRC := $(wildcard fit/*.c)
DRV_SRC := $(wildcard drivers/*.c)
# the mocks the tests link; *_server.c are stand-alone programs
MOCK_SRC := $(filter-out %_server.c,$(wildcard tests/mock/*.c))
CLI_SRC := $(wildcard cli/*.c)
# the daemon's library (goniod.c is its program) and the HTTP server's
DMN_SRC := $(filter-out daemon/goniod.c,$(wildcard daemon/*.c))
WEB_SRC := $(wildcard web/*.c)
TESTS   := $(patsubst tests/%.c,%,$(wildcard tests/test_*.c)) test_plate_ref
# emulated devices for the real USB and GPIO drivers (umockdev; the
# test_emu_* programs run under umockdev-wrapper)
EMU_SRC := $(wildcard tests/emu/*.c)
EMU_CFLAGS := $(shell pkg-config --cflags umockdev-1.0 2>/dev/null) -D_DEFAULT_SOURCE
EMU_LIBS := $(shell pkg-config --libs umockdev-1.0 2>/dev/null)

# Three builds from one source list: build/ (release), build/asan/ and
# build/fuzz/ (clang, coverage for libFuzzer, with the same sanitizers).
B  := build
BA := build/asan
BF := build/fuzz
SAN := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
FUZZ_CC := clang
FUZZ := $(patsubst tests/fuzz/%.c,%,$(wildcard tests/fuzz/fuzz_*.c))

.PHONY: all test check bench run fuzz install deps clean
all: $(B)/gonio $(B)/goniod $(B)/mock-stage-server

# Every header: a change to one rebuilds what may include it (tests too).
HDRS := $(wildcard sim/*.h fit/*.h drivers/*.h daemon/*.h web/*.h cli/*.h tests/mock/*.h) $(wildcard */include/*.h) \
        $(wildcard tests/mock/include/*.h tests/*.h)

# The include paths by layer (every build; tests keep INC).
define LAYERS
$(1)/sim/%.o: INC := $(INC_SIM)
$(1)/fit/%.o: INC := $(INC_FIT)
$(1)/drivers/%.o: INC := $(INC_DRV)
$(1)/tests/mock/%.o: INC := $(INC_MOCK)
$(1)/daemon/%.o $(1)/mocklab.o: INC := $(INC_DAEMON)
$(1)/web/%.o $(1)/page.o: INC := $(INC_WEB)
$(1)/cli/%.o: INC := $(INC_CLI)
endef
$(foreach b,$(B) $(BA) $(BF),$(eval $(call LAYERS,$(b))))
# goniod's main puts the daemon and the HTTP server together
$(B)/daemon/goniod.o $(BA)/daemon/goniod.o: INC := $(INC_WEB)

$(B)/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BA)/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(SAN_OPT) $(SAN) -c $< -o $@
$(BF)/%.o: %.c $(HDRS)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(CFLAGS) -O1 $(SAN) -fsanitize=fuzzer-no-link -c $< -o $@

# The sanitizer build at -O1 (its stacks read best), but the simulator and
# the fit, whose tests are numerical work, at -O2 (the same checks, 30 %
# less time: test_plate's sanitizer run 137 -> 90 s).
SAN_OPT := -O1
$(BA)/sim/%.o $(BA)/fit/%.o: SAN_OPT := -O2

# The fast engine's evaluation is a few long multiply-adds over the plan's
# store: -O3 lets GCC vectorise them (-O2's cost model does not), 9 -> 7 ms.
$(B)/sim/plan_eval.o $(B)/sim/lu.o: CFLAGS += -O3

# The libraries of one build ($(1): $(B), $(BA) or $(BF)).
define LIBRARIES
$(1)/libsim.a: $(SIM_SRC:%.c=$(1)/%.o)
	ar rcs $$@ $$^
$(1)/libfit.a: $(FIT_SRC:%.c=$(1)/%.o)
	ar rcs $$@ $$^
$(1)/libdrivers.a: $(DRV_SRC:%.c=$(1)/%.o)
	ar rcs $$@ $$^
$(1)/libmock.a: $(MOCK_SRC:%.c=$(1)/%.o)
	ar rcs $$@ $$^
$(1)/libdaemon.a: $(DMN_SRC:%.c=$(1)/%.o) $(1)/mocklab.o
	ar rcs $$@ $$^
$(1)/libweb.a: $(WEB_SRC:%.c=$(1)/%.o) $(1)/page.o
	ar rcs $$@ $$^
endef
$(foreach b,$(B) $(BA) $(BF),$(eval $(call LIBRARIES,$(b))))
# text compiled in as a C string: the mock lab's config and the page ("?"
# escaped: C11 would read "??" followed by another character as a trigraph)
EMBED = { echo 'const char $(1)[] ='; sed 's/\\/\\\\/g; s/"/\\"/g; s/?/\\?/g; s/.*/    "&\\n"/' $(2); echo ';'; } > $(3)
$(B)/mocklab.c: daemon/mocklab.ini
	@mkdir -p $(dir $@)
	$(call EMBED,gd_mocklab_ini,$<,$@)
# the page with what it includes (uPlot, its stylesheet and licence, from
# web/vendor/) put in place of each "<!-- include FILE -->" line
PAGE_PARTS = $(wildcard web/vendor/uplot/*)
$(B)/page.html: web/page.html $(PAGE_PARTS)
	@mkdir -p $(dir $@)
	awk '/^<!-- include [^ ]+ -->$$/ { f = "web/" $$3; n = 0; while ((r = (getline l < f)) > 0) { print l; n++ } \
	    if (r < 0 || !n) { print "page: cannot include " f > "/dev/stderr"; exit 1 } close(f); next } { print }' $< > $@ \
	    || { rm -f $@; exit 1; }
$(B)/page.c: $(B)/page.html
	@mkdir -p $(dir $@)
	$(call EMBED,gd_page_html,$<,$@)
$(BA)/mocklab.c $(BA)/page.c: $(BA)/%.c: $(B)/%.c
	@mkdir -p $(dir $@)
	cp $< $@
$(BF)/mocklab.c $(BF)/page.c: $(BF)/%.c: $(B)/%.c
	@mkdir -p $(dir $@)
	cp $< $@
GONIOD_LIBS = $(1)/libweb.a $(1)/libdaemon.a $(1)/libmock.a $(1)/libdrivers.a $(1)/libfit.a $(1)/libsim.a
$(B)/goniod: $(B)/daemon/goniod.o $(call GONIOD_LIBS,$(B))
	$(CC) $(CFLAGS) -o $@ $^ $(LDLIBS)
$(BA)/goniod: $(BA)/daemon/goniod.o $(call GONIOD_LIBS,$(BA))
	$(CC) $(CFLAGS) $(SAN) -o $@ $^ $(LDLIBS)
# the mock stage controller as a program (README, "Modbus stage"); the
# controller's own tests also run it
$(B)/mock-stage-server: tests/mock/mock_stage_server.c $(B)/libmock.a
	$(CC) $(CFLAGS) -o $@ $^ $(LDLIBS)
$(BA)/mock-stage-server: tests/mock/mock_stage_server.c $(BA)/libmock.a
	$(CC) $(CFLAGS) -O1 $(SAN) -o $@ $^ $(LDLIBS)
$(B)/tests/test_stage_peer: $(B)/mock-stage-server
$(BA)/tests/test_stage_peer: $(BA)/mock-stage-server

$(B)/gonio: $(CLI_SRC:%.c=$(B)/%.o) $(B)/web/token.o $(B)/libdaemon.a $(B)/libmock.a $(B)/libdrivers.a $(B)/libfit.a $(B)/libsim.a
	$(CC) $(CFLAGS) -o $@ $^ $(LDLIBS)
$(BA)/gonio: $(CLI_SRC:%.c=$(BA)/%.o) $(BA)/web/token.o $(BA)/libdaemon.a $(BA)/libmock.a $(BA)/libdrivers.a $(BA)/libfit.a $(BA)/libsim.a
	$(CC) $(CFLAGS) $(SAN) -o $@ $^ $(LDLIBS)

CLI_LIB := $(filter-out cli/main.c,$(CLI_SRC))
TEST_DEPS = $(CLI_LIB:%.c=$(1)/%.o) $(1)/libweb.a $(1)/libdaemon.a $(1)/libmock.a $(1)/libdrivers.a $(1)/libfit.a $(1)/libsim.a
$(B)/tests/%: tests/%.c $(call TEST_DEPS,$(B)) $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -o $@ $< $(call TEST_DEPS,$(B)) $(LDLIBS) $(TEST_LIBS)
$(BA)/tests/%: tests/%.c $(call TEST_DEPS,$(BA)) $(HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -O1 $(SAN) -o $@ $< $(call TEST_DEPS,$(BA)) $(LDLIBS) $(TEST_LIBS)
EMU_TESTS := $(filter test_emu_%,$(TESTS))
$(B)/tests/emu/%.o $(BA)/tests/emu/%.o: CFLAGS += $(EMU_CFLAGS)
$(EMU_TESTS:%=$(B)/tests/%): $(B)/tests/%: tests/%.c $(EMU_SRC:%.c=$(B)/%.o) $(call TEST_DEPS,$(B))
	$(CC) $(CFLAGS) $(EMU_CFLAGS) -o $@ $< $(EMU_SRC:%.c=$(B)/%.o) $(call TEST_DEPS,$(B)) $(LDLIBS) $(EMU_LIBS) $(TEST_LIBS)
$(EMU_TESTS:%=$(BA)/tests/%): $(BA)/tests/%: tests/%.c $(EMU_SRC:%.c=$(BA)/%.o) $(call TEST_DEPS,$(BA))
	$(CC) $(CFLAGS) $(EMU_CFLAGS) -O1 $(SAN) -o $@ $< $(EMU_SRC:%.c=$(BA)/%.o) $(call TEST_DEPS,$(BA)) $(LDLIBS) $(EMU_LIBS) $(TEST_LIBS)

# libFuzzer targets, one per parser of outside input (tests/fuzz/).
$(FUZZ:%=$(BF)/%): $(BF)/%: tests/fuzz/%.c tests/fuzz/fuzz.h $(call TEST_DEPS,$(BF))
	$(FUZZ_CC) $(CFLAGS) -O1 $(SAN) -fsanitize=fuzzer -Icli -o $@ $< $(call TEST_DEPS,$(BF)) $(LDLIBS)

# The independent reference solver of the plate (tests/ref/plate_ref.h):
# build/plate-ref prints its diffuse BSDF for gonio sim's scene options, for
# benches; not part of `make all`. test_plate_ref runs in `make test`.
REF_OBJ = $(1)/tests/ref/plate_ref.o
$(B)/tests/ref/plate_ref.o $(BA)/tests/ref/plate_ref.o: tests/ref/plate_ref.h
$(B)/tests/test_plate_ref: tests/ref/test_plate_ref.c tests/ref/plate_ref.h tests/testutil.h $(call REF_OBJ,$(B)) \
                          $(B)/libsim.a
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Itests/ref -o $@ $(filter-out %.h,$^) $(LDLIBS) $(TEST_LIBS)
$(BA)/tests/test_plate_ref: tests/ref/test_plate_ref.c tests/ref/plate_ref.h tests/testutil.h $(call REF_OBJ,$(BA)) \
                           $(BA)/libsim.a
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -O1 $(SAN) -Itests/ref -o $@ $(filter-out %.h,$^) $(LDLIBS) $(TEST_LIBS)
$(B)/plate-ref: tests/ref/plate_ref_main.c tests/ref/plate_ref.h $(call REF_OBJ,$(B)) $(B)/cli/cmd_sim.o \
                $(B)/cli/settings.o $(B)/libsim.a
	$(CC) $(CFLAGS) -Icli -Itests/ref -o $@ $(filter-out %.h,$^) $(LDLIBS)

# the reference's convergence study (README, "Reference solver")
$(B)/ref-study: tests/ref/ref_study.c tests/ref/plate_ref.h $(call REF_OBJ,$(B)) $(B)/cli/cmd_sim.o \
                $(B)/cli/settings.o $(B)/libsim.a
	$(CC) $(CFLAGS) -Icli -Itests/ref -o $@ $(filter-out %.h,$^) $(LDLIBS)

$(B)/bench_sim: bench/bench_sim.c bench/benchutil.h tests/ref/plate_ref.h $(call REF_OBJ,$(B)) $(B)/libsim.a
	$(CC) $(CFLAGS) -Itests/ref -o $@ $(filter-out %.h,$^) $(LDLIBS)
$(B)/bench_fit: bench/bench_fit.c bench/benchutil.h $(B)/libfit.a $(B)/libsim.a
	$(CC) $(CFLAGS) -o $@ $(filter-out %.h,$^) $(LDLIBS)
$(B)/bench_scatter: bench/bench_scatter.c bench/benchutil.h $(B)/libfit.a $(B)/libsim.a
	$(CC) $(CFLAGS) -o $@ $(filter-out %.h,$^) $(LDLIBS)
$(B)/bench_adaptive: bench/bench_adaptive.c bench/benchutil.h $(call TEST_DEPS,$(B))
	$(CC) $(CFLAGS) -o $@ $< $(call TEST_DEPS,$(B)) $(LDLIBS)

# The packages first, then a fresh make: pkg-config above runs at parse
# time, so the real work must be parsed after the install.
test: deps
	@$(MAKE) --no-print-directory check

# Every test, in the release build and under ASan+UBSan; then the shell
# checks and a short run of every fuzz target.
check: $(B)/gonio $(BA)/gonio $(B)/goniod $(BA)/goniod $(TESTS:%=$(B)/tests/%) $(TESTS:%=$(BA)/tests/%) \
       $(FUZZ:%=$(BF)/%)
	@GONIO=$(B)/gonio GONIO_ASAN=$(BA)/gonio sh tests/run.sh $(TESTS)

# Longer fuzzing: FUZZ_SECONDS per target (default 60).
fuzz: deps
	@$(MAKE) --no-print-directory $(FUZZ:%=$(BF)/%)
	@BF=$(BF) FUZZ_SECONDS=$${FUZZ_SECONDS:-60} sh tests/fuzz/run.sh

bench: deps
	@$(MAKE) --no-print-directory $(B)/bench_sim $(B)/bench_fit $(B)/bench_scatter $(B)/bench_adaptive
	$(B)/bench_sim
	$(B)/bench_fit
	$(B)/bench_scatter
	$(B)/bench_adaptive

# The main job: goniod on the built-in mock lab serves the page, the demo
# scan runs over HTTP, its fit follows, the fitted parameters are printed
# next to the virtual sample's; goniod keeps serving until Ctrl-C
# (DEMO_STAY=0 stops it when done). The database is build/run/goniolab-mock.db.
run: deps
	@$(MAKE) --no-print-directory $(B)/goniod $(B)/gonio
	@B=$(B) sh scripts/demo.sh

deps:
	@B=$(B) sh scripts/deps.sh

# A variable's value, for the shell checks (tests/layers_test.sh).
print-%:
	@echo '$($*)'

UDEVDIR ?= /etc/udev/rules.d
SYSTEMDDIR ?= /etc/systemd/system
SYSUSERSDIR ?= /etc/sysusers.d
CONFDIR ?= /etc/goniolab
install: $(B)/gonio $(B)/goniod
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/goniolab $(DESTDIR)$(PREFIX)/share/doc/goniolab \
	    $(DESTDIR)$(UDEVDIR) $(DESTDIR)$(SYSTEMDDIR) $(DESTDIR)$(SYSUSERSDIR) $(DESTDIR)$(CONFDIR)
	install -m 0644 udev/60-goniolab.rules $(DESTDIR)$(UDEVDIR)/60-goniolab.rules
	install -m 0755 $(B)/gonio $(DESTDIR)$(PREFIX)/bin/gonio
	install -m 0755 $(B)/goniod $(DESTDIR)$(PREFIX)/bin/goniod
	install -m 0644 scenes/standard.ini $(DESTDIR)$(PREFIX)/share/goniolab/standard.ini
	install -m 0644 scenes/demo-scan.json $(DESTDIR)$(PREFIX)/share/goniolab/demo-scan.json
	install -m 0644 daemon/mocklab.ini $(DESTDIR)$(PREFIX)/share/goniolab/goniod-mocklab.ini
	install -m 0644 daemon/goniod.ini.example $(DESTDIR)$(PREFIX)/share/goniolab/goniod.ini.example
	install -m 0644 README.md $(DESTDIR)$(PREFIX)/share/doc/goniolab/README.md
	sed -e 's|@BINDIR@|$(PREFIX)/bin|g' -e 's|@DOCDIR@|$(PREFIX)/share/doc/goniolab|g' \
	    systemd/goniod.service.in > $(DESTDIR)$(SYSTEMDDIR)/goniod.service
	install -m 0644 systemd/goniolab.sysusers $(DESTDIR)$(SYSUSERSDIR)/goniolab.conf
	@# an edited config is never overwritten
	[ -e $(DESTDIR)$(CONFDIR)/goniod.ini ] || install -m 0640 daemon/goniod.ini.example $(DESTDIR)$(CONFDIR)/goniod.ini

clean:
	rm -rf $(B)
