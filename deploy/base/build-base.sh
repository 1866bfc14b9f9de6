#!/usr/bin/env bash
# Build a local Debian base image with Python 3.11, for a Docker engine that cannot pull images.
#
#   deploy/base/build-base.sh            # builds kagami-base:bookworm unless it exists
#   deploy/base/build-base.sh --force    # rebuilds it
#
# It debootstraps Debian bookworm (python3 3.11, python3-venv, ca-certificates) into
# deploy/base/rootfs/ (git-ignored) and `docker import`s that folder. Needs root and debootstrap
# (installed with apt-get when missing). Certificates added to this machine's trust store
# (/usr/local/share/ca-certificates/*.crt, e.g. a TLS-intercepting proxy's CA) are copied into the
# image so that `pip`/`uv` inside `docker build` trust the same hosts the machine trusts.
#
# Environment: KAGAMI_BASE_IMAGE (image name, default kagami-base:bookworm),
#              DEBIAN_SUITE (default bookworm), DEBIAN_MIRROR (default http://deb.debian.org/debian).
set -euo pipefail

image="${KAGAMI_BASE_IMAGE:-kagami-base:bookworm}"
suite="${DEBIAN_SUITE:-bookworm}"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
rootfs="$here/rootfs"
force=0

for arg in "$@"; do
  case "$arg" in
    --force) force=1 ;;
    -h|--help) sed -n '2,15p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-base.sh: unknown argument $arg (use --force or --help)" >&2; exit 2 ;;
  esac
done

say() { echo "build-base: $*" >&2; }

command -v docker >/dev/null || { say "docker is not installed"; exit 1; }
docker info >/dev/null 2>&1 || { say "the Docker engine is not reachable (docker info fails)"; exit 1; }

if [[ $force == 0 ]] && docker image inspect "$image" >/dev/null 2>&1; then
  say "$image exists; nothing to do (--force rebuilds it)"
  exit 0
fi

[[ $(id -u) == 0 ]] || { say "debootstrap needs root"; exit 1; }
if ! command -v debootstrap >/dev/null; then
  say "installing debootstrap"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
fi

# Always start from an empty folder: a half-built one from an interrupted run is discarded (the
# image is imported only after every step succeeded).
tmp="$rootfs"
rm -rf "$tmp"
log="$(mktemp -t kagami-debootstrap.XXXXXX.log)"
say "debootstrapping $suite into $tmp (about a minute; log: $log)"
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
  "$suite" "$tmp" "$mirror" >"$log" 2>&1 \
  || { say "debootstrap failed"; tail -20 "$log" >&2; exit 1; }
rm -f "$log"

shopt -s nullglob
extra=(/usr/local/share/ca-certificates/*.crt)
if (( ${#extra[@]} )); then
  say "adding ${#extra[@]} locally trusted CA certificate(s)"
  cp "${extra[@]}" "$tmp/usr/local/share/ca-certificates/"
  chroot "$tmp" update-ca-certificates >/dev/null 2>&1
fi

# Keep the image small and free of this machine's state.
chroot "$tmp" apt-get clean
rm -rf "$tmp"/var/lib/apt/lists/* "$tmp"/var/cache/apt/*.bin "$tmp"/var/log/*.log "$tmp"/tmp/*
: >"$tmp/etc/hostname"

say "importing $rootfs as $image"
tar -C "$rootfs" --numeric-owner -c . | docker import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["/bin/bash"]' \
  --message "Debian $suite with python3 and python3-venv (kagami deploy/base/build-base.sh)" \
  - "$image" >/dev/null
docker run --rm "$image" python3 -c 'import sys, venv, ssl; print("build-base: python", sys.version.split()[0])' >&2
say "done: $image"
