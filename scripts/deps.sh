#!/bin/sh
# Installs what the build and the tests need, only what is missing (so a
# second run costs about a second): the Debian 12 packages (needs root on a
# fresh machine), Node.js and npm when there is none, and the browser
# test's driver, puppeteer-core from npm at the version
# tests/browser/package-lock.json pins, into build/browser/.
PKGS="make gcc pkg-config libgsl-dev libinih-dev libcmocka-dev libjansson-dev libmodbus-dev libusb-1.0-0-dev libgpiod-dev libsqlite3-dev libmicrohttpd-dev libcurl4-openssl-dev umockdev libumockdev-dev chromium apache2-utils clang libclang-rt-14-dev"
missing=""
for p in $PKGS; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
# a Node.js from elsewhere (NodeSource's, with its own npm) serves as well
command -v node >/dev/null 2>&1 || missing="$missing nodejs"
command -v npm >/dev/null 2>&1 || missing="$missing npm"
if [ -n "$missing" ]; then
    echo "deps: installing the Debian packages the build and the tests need (README, \"Dependencies\"):$missing"
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO=sudo
    $SUDO apt-get update -qq || exit 1
    $SUDO env DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 install -y --no-install-recommends $missing \
        || exit 1
fi
dir=${B:-build}/browser
if [ ! -f "$dir/node_modules/puppeteer-core/package.json" ] || ! cmp -s tests/browser/package-lock.json "$dir/package-lock.json"; then
    echo "deps: installing the browser test's driver (npm ci of tests/browser/package-lock.json into $dir)"
    mkdir -p "$dir" && cp tests/browser/package.json tests/browser/package-lock.json "$dir/" &&
        (cd "$dir" && npm ci --no-audit --no-fund --loglevel=error) || exit 1
fi
