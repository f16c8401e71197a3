#!/bin/sh
# make install into a scratch root: every file in place, the systemd unit
# complete (Type=notify, its user, the hardening, the paths filled in), the
# installed configs pass goniod --check, and an edited config survives a
# second install. Ends with "install: N passed, N failed".
. tests/checks.sh
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
P=/usr/local
make -s install DESTDIR="$root" PREFIX=$P >"$root/log" 2>&1 && ok || { bad "make install: $(cat "$root/log")"; }
for f in $P/bin/gonio $P/bin/goniod /etc/udev/rules.d/60-goniolab.rules /etc/systemd/system/goniod.service \
    /etc/sysusers.d/goniolab.conf /etc/goniolab/goniod.ini $P/share/goniolab/goniod-mocklab.ini \
    $P/share/goniolab/demo-scan.json $P/share/doc/goniolab/README.md; do
    [ -s "$root$f" ] && ok || bad "missing $f"
done
unit="$root/etc/systemd/system/goniod.service"
for key in "Type=notify" "User=gonio" "ExecStart=$P/bin/goniod -c /etc/goniolab/goniod.ini" "StateDirectory=goniolab" \
    "NoNewPrivileges=yes" "ProtectSystem=strict" "ProtectHome=yes" "PrivateTmp=yes" "CapabilityBoundingSet=" \
    "SystemCallFilter=@system-service" "DevicePolicy=closed" "WantedBy=multi-user.target"; do
    grep -qx "$key" "$unit" && ok || bad "unit lacks '$key'"
done
grep "@" "$unit" | grep -v "@system-service" | grep -q . && bad "unit has unfilled @VARS@" || ok
# every non-comment line of the unit is [Section] or Key=value
awk '!/^(#|$|\[[A-Za-z]+\]$|[A-Za-z]+=)/ { exit 1 }' "$unit" && ok || bad "unit has a malformed line"
if command -v systemd-analyze >/dev/null 2>&1; then
    echo "install: systemd-analyze present, verifying the unit's syntax"
    systemd-analyze verify --man=no "$unit" 2>&1 | grep -v "not found\|Failed to\|executable\|Unit is bound\|Command" \
        | grep -i "unknown\|invalid" && bad "systemd-analyze" || ok
fi
"$root$P/bin/goniod" -c "$root/etc/goniolab/goniod.ini" --check >/dev/null && ok || bad "installed goniod.ini --check"
"$root$P/bin/goniod" -c "$root$P/share/goniolab/goniod-mocklab.ini" --check >/dev/null && ok || bad "mock lab --check"
echo "; edited" >>"$root/etc/goniolab/goniod.ini"
make -s install DESTDIR="$root" PREFIX=$P >/dev/null 2>&1
tail -n 1 "$root/etc/goniolab/goniod.ini" | grep -q "; edited" && ok || bad "a second install overwrote the config"
summary install
