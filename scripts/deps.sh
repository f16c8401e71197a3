#!/bin/sh
# Installs the Debian 12 packages the build and the tests need, only those
# missing (so a second run costs about a second). Needs root on a fresh machine.
PKGS="make gcc pkg-config libgsl-dev libinih-dev libcmocka-dev libjansson-dev libmodbus-dev libusb-1.0-0-dev libgpiod-dev libsqlite3-dev libmicrohttpd-dev libcurl4-openssl-dev umockdev libumockdev-dev chromium apache2-utils clang libclang-rt-14-dev"
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
[ -z "$missing" ] && exit 0
echo "deps: installing the Debian packages the build and the tests need (README, \"Dependencies\"):$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO=sudo
$SUDO apt-get update -qq || exit 1
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y --no-install-recommends $missing
