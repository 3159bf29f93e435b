#!/usr/bin/env bash
# Debian packages the build needs beyond the Rust toolchain, installed when missing (idempotent):
# OpenSSL's headers for RustDDS's DDS Security (`openssl-sys`) and pkg-config to find them.
# Sourced by torch-env.sh, so every build script gets it.
if ! pkg-config --exists openssl 2>/dev/null; then
  echo "setup-system: installing libssl-dev and pkg-config (DDS Security's OpenSSL)" >&2
  if [ "$(id -u)" = 0 ]; then sudo_=""; else sudo_="sudo"; fi
  if ! { $sudo_ apt-get install -y -q libssl-dev pkg-config >&2 || { $sudo_ apt-get update -q >&2 && $sudo_ apt-get install -y -q libssl-dev pkg-config >&2; }; }; then
    echo "setup-system: could not install libssl-dev and pkg-config; install them (Debian/Ubuntu: apt-get install libssl-dev pkg-config)" >&2
    exit 1
  fi
fi
