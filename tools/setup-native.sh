#!/bin/sh
# Installs the native parts lightgap needs when they are missing, with apt when it can.
#   llvm      a libLLVM of version 16 or newer (Dr.Jit's LLVM backend; LLVM 15 aborts)
#   chromium  Debian's chromium, the real browser of the report's tests
set -u
what=$1

have_llvm() {
    for f in /usr/lib/x86_64-linux-gnu/libLLVM*.so* /usr/lib/aarch64-linux-gnu/libLLVM*.so* \
             /usr/lib/llvm-*/lib/libLLVM*.so* /usr/local/lib/libLLVM*.so*; do
        [ -e "$f" ] || continue
        v=$(basename "$f" | sed -n 's/^libLLVM-\{0,1\}\([0-9][0-9]*\).*/\1/p')
        [ -n "$v" ] && [ "$v" -ge 16 ] && return 0
    done
    return 1
}

apt_install() {
    if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null 2>&1; then
        echo "lightgap: $1 is missing and apt cannot be used here (not root or no apt-get)." >&2
        echo "lightgap: install it by hand: apt-get install $1" >&2
        return 1
    fi
    echo "lightgap: installing $1 with apt ..."
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -qq --no-install-recommends "$1" >/dev/null 2>&1 || {
        apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq --no-install-recommends "$1" >/dev/null
    }
}

case "$what" in
    llvm)
        have_llvm || apt_install libllvm19 || \
            echo "lightgap: without libLLVM >= 16 Mitsuba falls back to its slow scalar variant." >&2
        ;;
    chromium)
        command -v chromium >/dev/null 2>&1 || apt_install chromium
        ;;
    *)
        echo "usage: setup-native.sh llvm|chromium" >&2; exit 2 ;;
esac
exit 0
