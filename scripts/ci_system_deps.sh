#!/usr/bin/env bash
# The Debian packages CI's steps use, installed in one transaction when missing: SuiteSparse
# (the build), Chromium (the 3-D view's browser test), clang (libFuzzer), valgrind, and the
# aarch64 cross compiler, qemu-user and arm64 SuiteSparse (make neon-check). Each make target
# also installs its own when run alone; one `apt-get update` here saves four.
set -euo pipefail
SUDO=$( [ "$(id -u)" = 0 ] || echo sudo )
have() { command -v "$1" >/dev/null; }
need=() cross=()
[ -f /usr/include/suitesparse/klu.h ] || pkg-config --exists KLU 2>/dev/null || need+=(libsuitesparse-dev)
have chromium || have chromium-browser || need+=(chromium)
have clang || need+=(clang)
have valgrind || need+=(valgrind)
have aarch64-linux-gnu-gcc || cross+=(gcc-aarch64-linux-gnu libc6-dev-arm64-cross)
have qemu-aarch64 || cross+=(qemu-user)
[ -e /usr/lib/aarch64-linux-gnu/libklu.so ] || cross+=(libsuitesparse-dev:arm64)
[ ${#need[@]} -eq 0 ] && [ ${#cross[@]} -eq 0 ] && { echo "system packages: all present"; exit 0; }
[ ${#cross[@]} -eq 0 ] || $SUDO dpkg --add-architecture arm64
$SUDO apt-get update -q
[ ${#need[@]} -eq 0 ] || $SUDO apt-get install -y -q "${need[@]}"
[ ${#cross[@]} -eq 0 ] || $SUDO apt-get install -y -q --no-install-recommends "${cross[@]}"
