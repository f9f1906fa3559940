#!/usr/bin/env bash
# The whole test suite on a fresh Debian (bookworm) machine, as root: installs what the build
# and the tests need (scripts/setup.sh's compiler, make and perl; a ROS 1 master and tools from
# Debian's packages; cyclictest; systemd-analyze; Chromium, its WebDriver and Selenium for the
# live view's browser test; iproute2 for the stations' network namespaces; PyPI's `mcap`
# reader in a virtual environment), builds every binary,
# checks formatting and lints, runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."

# Debian packages the tests use (the build's own come from setup.sh).
./scripts/setup.sh python3 python3-venv python3-rosmaster python3-rostopic python3-rospy \
  python3-genpy python3-genmsg python3-std-msgs python3-geometry-msgs python3-sensor-msgs python3-nav-msgs \
  rt-tests systemd chromium chromium-driver python3-selenium iproute2

# A reader of MCAP that nobody here wrote: PyPI's `mcap`, in a venv beside the build.
target=${CARGO_TARGET_DIR:-target}
venv="$target/py-venv"
if ! "$venv/bin/python3" -c "import mcap" 2>/dev/null; then
  /usr/bin/python3 -m venv "$venv"
  "$venv/bin/pip" install -q "mcap==1.6.0"
fi
export TELEOP_MCAP_PYTHON="$PWD/$venv/bin/python3"
[ "${target#/}" != "$target" ] && export TELEOP_MCAP_PYTHON="$venv/bin/python3"

# One clean build: incremental caches would only add gigabytes to the disk (Cargo.toml's
# [profile.dev] says why that matters). A caller may still ask for them.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

# House rules first, so a lint fails fast: formatting (rustfmt.toml) and every clippy warning.
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
  command -v rustup >/dev/null 2>&1 && rustup component add rustfmt clippy
fi
cargo fmt --all -- --check
cargo clippy --workspace --all-targets -- -D warnings

# The end-to-end tests start the real binaries, so build them all first.
cargo build --workspace --all-targets
cargo test --workspace --no-fail-fast "$@"
