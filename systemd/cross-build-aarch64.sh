#!/usr/bin/env bash
# Builds the robot's dyret (no simulator: --no-default-features) for a 64-bit ARM onboard computer
# (Raspberry Pi 4/5, Jetson: aarch64-unknown-linux-gnu) on a Debian 12 x86-64 machine, with Debian's
# own Rust (rustc-web/cargo-web and the arm64 standard library) and the GNU cross linker — no
# rustup target needed. Then runs what it can of the result under qemu-user.
#
#   systemd/cross-build-aarch64.sh            # install the packages (as root) if missing, build, try
#   systemd/cross-build-aarch64.sh --no-try   # build only
#
# The binary: target/cross/aarch64-unknown-linux-gnu/release/dyret (copy it to the robot's
# /usr/local/bin/dyret; see systemd/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."

TARGET=aarch64-unknown-linux-gnu
TRY=1
[ "${1:-}" = "--no-try" ] && TRY=0

packages=(rustc-web cargo-web gcc-aarch64-linux-gnu libc6-dev-arm64-cross libstd-rust-web-dev:arm64 qemu-user)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "== installing ${missing[*]}"
  if ! dpkg --print-foreign-architectures | grep -qx arm64; then
    dpkg --add-architecture arm64
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq "${missing[@]}"
fi

# Debian's toolchain, whatever rustup puts first on PATH.
export RUSTC=/usr/bin/rustc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CC_aarch64_unknown_linux_gnu=aarch64-linux-gnu-gcc
echo "== $(/usr/bin/cargo --version), $($RUSTC --version)"
/usr/bin/cargo build --release --locked --no-default-features --target "$TARGET" \
  --target-dir target/cross --bin dyret
BIN=target/cross/$TARGET/release/dyret
echo "== built $BIN ($(du -h "$BIN" | cut -f1))"

if [ "$TRY" = 1 ]; then
  QEMU=(qemu-aarch64 -L /usr/aarch64-linux-gnu)
  echo "== under qemu-user: dyret version"
  "${QEMU[@]}" "$BIN" version
  echo "== under qemu-user: decoding a Dynamixel ping and its status reply"
  echo "FF FF FD 00 01 03 00 01 19 4E  FF FF FD 00 01 07 00 55 00 06 04 26 65 5D" \
    | "${QEMU[@]}" "$BIN" decode --protocol dynamixel
  echo "== under qemu-user: an Xbus frame"
  echo "FA FF 30 00 D1" | "${QEMU[@]}" "$BIN" decode --protocol xbus
  echo "== under qemu-user: the example configuration"
  "${QEMU[@]}" "$BIN" config check systemd/dyret.toml --calibration calibration/dyret.json
  echo "== under qemu-user: a robot build refuses the simulator"
  if "${QEMU[@]}" "$BIN" evolve --sim --complexity 0.2 --evaluations 64 2>&1; then
    echo "expected evolve --sim to be refused" >&2
    exit 1
  fi
fi
