#!/usr/bin/env bash
# Makes the Debian 12 base image trocar/debian:12 without an image registry: debootstrap (minbase)
# from the Debian mirror this machine's apt already uses, then `docker import`. Idempotent: an
# existing image is kept (TROCAR_DOCKER_REBUILD_BASE=1 makes it again).
#   DOCKER_HOST      the engine (default: docker's own)
#   TROCAR_DEBIAN_MIRROR  another mirror (default: the first deb.debian.org-style URI of apt's sources)
set -euo pipefail
image="${TROCAR_BASE_IMAGE:-trocar/debian:12}"
if [ "${TROCAR_DOCKER_REBUILD_BASE:-0}" != 1 ] && docker image inspect "$image" > /dev/null 2>&1; then
  exit 0
fi
for tool in debootstrap docker; do
  command -v "$tool" > /dev/null || { echo "docker_base: $tool not found (Debian packages debootstrap, docker.io)" >&2; exit 2; }
done
mirror="${TROCAR_DEBIAN_MIRROR:-}"
if [ -z "$mirror" ]; then
  # deb822 (.sources: "URIs: ...") or one-line (.list: "deb URI suite ..."); the security archive is not a mirror.
  mirror=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '/^URIs:/ && $2 !~ /security/ {print $2; exit}')
  [ -z "$mirror" ] && mirror=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
                               awk '$1 == "deb" && $0 !~ /security/ {for (i = 2; i <= NF; ++i) if ($i ~ /^https?:/) {print $i; exit}}')
  [ -z "$mirror" ] && { echo "docker_base: no Debian mirror in apt's sources; set TROCAR_DEBIAN_MIRROR" >&2; exit 2; }
fi
work=$(mktemp -d /tmp/trocar-debootstrap.XXXXXX)
# A failed debootstrap can leave proc and sys mounted inside the tree: unmount before removing.
cleanup() {
  awk -v w="$work/" 'index($2, w) == 1 {print $2}' /proc/mounts | sort -r | xargs -r -n 1 umount -l 2> /dev/null
  rm -rf --one-file-system "$work" || true
}
trap cleanup EXIT
t0=$SECONDS
echo "docker_base: debootstrap --variant=minbase bookworm from $mirror (log: $work/debootstrap.log)" >&2
if ! debootstrap --variant=minbase bookworm "$work/root" "$mirror" > "$work/debootstrap.log" 2>&1; then
  tail -n 20 "$work/debootstrap.log" >&2
  echo "docker_base: debootstrap failed" >&2
  exit 1
fi
t1=$SECONDS
# apt inside the image uses the same mirror; no caches or logs of the bootstrap in the layer.
security=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '/^URIs:/ && $2 ~ /security/ {print $2; exit}')
{
  echo "deb $mirror bookworm main"
  echo "deb $mirror bookworm-updates main"
  [ -n "$security" ] && echo "deb $security bookworm-security main"
} > "$work/root/etc/apt/sources.list"
rm -rf "$work/root/var/cache/apt/archives/"*.deb "$work/root/var/lib/apt/lists/"* "$work/root/var/log/"*
tar -C "$work/root" --numeric-owner -c . | docker import --change 'CMD ["bash"]' - "$image" > /dev/null
echo "docker_base: $image: debootstrap $((t1 - t0)) s, import $((SECONDS - t1)) s," \
     "$(docker image inspect -f '{{.Size}}' "$image" | awk '{printf "%.0f MB", $1 / 1e6}')" >&2
