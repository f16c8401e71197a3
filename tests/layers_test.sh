#!/bin/sh
# layers_test.sh - the layers hold by themselves (README, "Layers the
# compiler enforces"): with each library's include paths from the Makefile,
# its own and its lower layers' public headers compile, an upward include
# or another module's internal header does not; and reading the Makefile
# runs no pkg-config (a fresh machine's first screen shows the install, not
# "Package gsl was not found").
. tests/checks.sh
CC=${CC:-cc}
inc() { make -s --no-print-directory print-"$1"; }
# compiles LAYER HEADER: the header is reachable from that layer
compiles() {
    printf '#include "%s"\nint x;\n' "$2" | $CC -std=c11 -D_XOPEN_SOURCE=700 $(inc "$1") $(pkg-config --cflags libmodbus libusb-1.0 2>/dev/null) \
        -fsyntax-only -x c - 2>/dev/null
}
can() { if compiles "$1" "$2"; then ok; else bad "$1 cannot include $2"; fi; }
cannot() { if compiles "$1" "$2"; then bad "$1 can include $2"; else ok; fi; }

can INC_SIM sim.h
can INC_SIM rough.h
cannot INC_SIM sim_plan.h   # sim's internal header: only beside its sources
cannot INC_SIM fit.h        # upward
can INC_FIT fit.h
can INC_FIT export.h
cannot INC_FIT quad.h       # sim's internal
cannot INC_FIT lsq.h        # fit's own internal: beside its sources only
cannot INC_FIT daemon.h
can INC_DRV stage.h
cannot INC_DRV sim.h        # drivers stand alone
cannot INC_DRV usbtmc.h
can INC_DAEMON daemon.h
can INC_DAEMON mock_stage.h # the built-in lab
cannot INC_DAEMON http.h    # web is above the daemon
cannot INC_DAEMON stage_peer.h
can INC_WEB http.h
can INC_WEB store.h
cannot INC_WEB daemon_int.h
cannot INC_WEB lab.h
can INC_CLI token.h
can INC_CLI fit.h
can INC_CLI store.h         # gonio export reads goniod's database (the CLI is a program on top)
cannot INC_CLI daemon_int.h # but not the daemon's internals
cannot INC_CLI store_int.h

# parsing the Makefile asks pkg-config nothing
out=$(PKG_CONFIG_LIBDIR=/nonexistent PKG_CONFIG_PATH= make -n deps 2>&1)
case "$out" in
*"was not found"*) bad "make -n deps asks pkg-config while reading the Makefile: $out" ;;
*) ok ;;
esac
summary layers
