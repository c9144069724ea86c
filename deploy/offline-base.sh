#!/bin/sh
# Without an image registry: a stand-in for the base image python:3.11-slim, made from a
# Debian bookworm root file system (debootstrap, from Debian's packages) with its Python 3.11,
# pip and venv (and libgomp1, numba's OpenMP layer), imported into the local Docker engine
# under that tag. Then `docker compose build` works as it does with the official image.
#   usage: sudo deploy/offline-base.sh [ROOTFS_DIR]        (default: a temporary folder)
set -eu
command -v debootstrap >/dev/null 2>&1 || { echo "offline-base.sh: apt-get install debootstrap" >&2; exit 2; }
command -v docker >/dev/null 2>&1 || { echo "offline-base.sh: docker not found" >&2; exit 2; }
root=${1:-$(mktemp -d)}
if [ ! -x "$root/usr/bin/python3" ]; then
    debootstrap --variant=minbase \
        --include=python3,python3-pip,python3-venv,python-is-python3,ca-certificates,libgomp1 \
        bookworm "$root" http://deb.debian.org/debian
fi
# the certificate authorities this host trusts come along (a proxy's own CA, say), so that pip
# in the build reaches the package index as it does here
if [ -d /usr/local/share/ca-certificates ]; then
    cp -r /usr/local/share/ca-certificates/. "$root/usr/local/share/ca-certificates/"
fi
cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
# the image installs with pip into the system Python, as the official image allows
rm -f "$root"/usr/lib/python3*/EXTERNALLY-MANAGED
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import -c 'CMD ["python3"]' - python:3.11-slim
echo "offline-base.sh: imported $root as python:3.11-slim"
