#!/usr/bin/env bash
# Installs the teleop stack as systemd services (as root): binaries to $PREFIX/bin, units to
# /etc/systemd/system, the config to /etc/teleop/teleop.toml (kept if present), and a dedicated
# system user `teleop`. On the teleop workstation the three processes (teleop.target); with
# --robot-guard, on the youBot's onboard computer, the guard node only (robot-proxy and
# teleop-guard.service, plus /etc/teleop/ros.env for its ROS address, kept if present).
#   scripts/install.sh [--robot-guard]              build (release) and install
#   scripts/install.sh [--robot-guard] --uninstall  remove binaries and units (config, user stay)
#   scripts/install.sh [--robot-guard] --purge      remove the config and the user too
# Env: PREFIX (default /usr/local), DESTDIR (staging root, for packaging and tests),
#      NO_BUILD=1 (use the built binaries as they are), PROFILE (default release),
#      TARGET_DIR (default target).
set -euo pipefail
cd "$(dirname "$0")/.."
PREFIX=${PREFIX:-/usr/local}
DESTDIR=${DESTDIR:-}
BIN="$DESTDIR$PREFIX/bin"
UNITS="$DESTDIR/etc/systemd/system"
ETC="$DESTDIR/etc/teleop"

GUARD=0
ACTION=install
for arg in "$@"; do
  case "$arg" in
    --robot-guard) GUARD=1 ;;
    --uninstall) ACTION=uninstall ;;
    --purge) ACTION=purge ;;
    *) echo "usage: $0 [--robot-guard] [--uninstall|--purge]" >&2; exit 2 ;;
  esac
done
if [ "$GUARD" = 1 ]; then
  BINARIES=(robot-proxy)
  UNIT_FILES=(teleop-guard.service)
  MAIN_UNIT=teleop-guard.service
  BUILD=(-p robot-proxy)
else
  BINARIES=(haptic-driver teleopd robot-proxy teleop-lab teleop-link)
  UNIT_FILES=(teleop.target teleop-haptic.service teleop-mapping.service teleop-robot.service teleop-view.service teleop-link@.service)
  MAIN_UNIT=teleop.target
  BUILD=(--workspace)
fi

have_systemd() { [ -z "$DESTDIR" ] && [ -d /run/systemd/system ]; }

uninstall() {
  if have_systemd; then systemctl disable --now "$MAIN_UNIT" 2>/dev/null || true; fi
  for b in "${BINARIES[@]}"; do rm -f "$BIN/$b"; done
  for u in "${UNIT_FILES[@]}"; do rm -f "$UNITS/$u"; done
  if have_systemd; then systemctl daemon-reload; fi
  echo "removed binaries from $BIN and units from $UNITS"
}

case "$ACTION" in
  uninstall) uninstall; exit 0 ;;
  purge)
    uninstall
    rm -rf "$ETC"
    if [ -z "$DESTDIR" ] && id teleop >/dev/null 2>&1; then userdel teleop || true; fi
    echo "removed $ETC and the user teleop"
    exit 0 ;;
esac

PROFILE=${PROFILE:-release}
TARGET_DIR=${TARGET_DIR:-target}
[ "${NO_BUILD:-0}" = 1 ] || cargo build --profile "$PROFILE" "${BUILD[@]}"
install -d -m 0755 "$BIN" "$UNITS"
install -d -m 0750 "$ETC"
for b in "${BINARIES[@]}"; do install -m 0755 "$TARGET_DIR/$PROFILE/$b" "$BIN/$b"; done
for u in "${UNIT_FILES[@]}"; do
  sed "s|/usr/local/bin/|$PREFIX/bin/|g" "systemd/$u" > "$UNITS/$u"
  chmod 0644 "$UNITS/$u"
done
if [ ! -f "$ETC/teleop.toml" ]; then
  # The services keep iceoryx2's files in their state directory (owned by the teleop user).
  sed 's|^root_path = ""|root_path = "/var/lib/teleop/iceoryx2"|' config/teleop.toml > "$ETC/teleop.toml"
  chmod 0640 "$ETC/teleop.toml"
fi
if [ "$GUARD" = 1 ] && [ ! -f "$ETC/ros.env" ]; then
  cat > "$ETC/ros.env" <<'ENV'
# ROS environment of the guard node (teleop-guard.service), as the youBot driver's.
ROS_MASTER_URI=http://127.0.0.1:11311
# The address the teleop workstation reaches this computer at (it subscribes to the guard's
# status here); without it the host name is advertised.
#ROS_IP=192.168.1.10
ENV
  chmod 0640 "$ETC/ros.env"
fi
if [ -z "$DESTDIR" ]; then
  id teleop >/dev/null 2>&1 || useradd --system --no-create-home --home-dir /var/lib/teleop --shell /usr/sbin/nologin teleop
  chgrp teleop "$ETC" "$ETC/teleop.toml"
  if [ "$GUARD" = 1 ]; then chgrp teleop "$ETC/ros.env"; fi
fi
if have_systemd; then
  systemctl daemon-reload
  echo "installed; start with: systemctl enable --now $MAIN_UNIT"
  if [ "$GUARD" = 0 ]; then
    echo "the live view (optional): systemctl enable --now teleop-view.service, then http://127.0.0.1:8765/"
  fi
else
  echo "installed to ${DESTDIR:-/}; systemd is not running here, so nothing was started"
fi
