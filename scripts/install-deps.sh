#!/usr/bin/env bash
# Installs the Debian 12 packages that plumb needs and that are missing.
# Every make target calls this first; it does nothing when all are present.
# Add a package here the moment the code starts using it.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config clang clang-format libclang-rt-14-dev
  # scripts (firmware stack analysis)
  python3
  # libraries
  libeigen3-dev liberfa-dev nlohmann-json3-dev libcli11-dev libasio-dev
  libsqlite3-dev sqlite3 libceres-dev
  # FITS images with WCS (plate-solved references)
  libcfitsio-dev wcslib-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # firmware and firmware-in-the-loop
  gcc-avr avr-libc binutils-avr simavr libsimavr-dev
  # INDI driver and its tests
  libindi-dev indi-bin libnova-dev
  # plots
  gnuplot-nox
)

# `install-deps.sh bench` adds what only the benchmarks use: astrometry.net's solve-field and
# its smallest Tycho-2 index (fields 60'-2000', 22 MB download; plate_solve_bench). `make bench`
# asks for them; `make demo` and `make test` do not.
if [[ "${1:-}" == "bench" ]]; then
  packages+=(astrometry.net astrometry-data-tycho2-10-19)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]} == 0)); then
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
if [[ $(id -u) -ne 0 ]]; then
  echo "install-deps: missing packages and not root; run: sudo apt-get install ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${missing[@]}"
