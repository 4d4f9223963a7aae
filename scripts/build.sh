#!/usr/bin/env bash
# Configures (when needed) and builds trocar; incremental and quiet when nothing changed. Extra
# arguments are passed to `cmake --build` (e.g. --target trocar_cli).
#   TROCAR_SANITIZE=OFF      build/       the normal tree (default)
#   TROCAR_SANITIZE=address  build-asan/  ASan + UBSan, -O1 -g1, no benchmarks, no Java
#   TROCAR_SANITIZE=thread   build-tsan/  ThreadSanitizer, -O1 -g1, no Java (scripts/test.sh builds
#                                         only the targets that start threads)
#   TROCAR_BUILD_DIR         another tree; TROCAR_STRICT=OFF drops -Werror (default ON);
#   TROCAR_CCACHE=OFF        no ccache even where it is installed (CI has none).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
strict="${TROCAR_STRICT:-ON}"
sanitize="${TROCAR_SANITIZE:-OFF}"
args=(-G Ninja -DCMAKE_BUILD_TYPE=Release -DTROCAR_STRICT="$strict")
case "$sanitize" in
  OFF) tree=build ;;
  address) tree=build-asan
    args+=(-DTROCAR_SANITIZE=address -DTROCAR_BUILD_BENCHMARKS=OFF -DCMAKE_DISABLE_FIND_PACKAGE_Java=ON) ;;
  thread) tree=build-tsan
    args+=(-DTROCAR_SANITIZE=thread -DCMAKE_DISABLE_FIND_PACKAGE_Java=ON) ;;
  *) echo "build.sh: TROCAR_SANITIZE='$sanitize': expected OFF, address or thread" >&2; exit 2 ;;
esac
dir="${TROCAR_BUILD_DIR:-$root/$tree}"
if [ "${TROCAR_CCACHE:-ON}" != OFF ] && command -v ccache >/dev/null; then
  args+=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
else
  args+=(-UCMAKE_CXX_COMPILER_LAUNCHER -UCMAKE_C_COMPILER_LAUNCHER)
fi
# Configured again only when these arguments change (a stamp in the tree): ninja re-runs cmake
# itself when a CMakeLists.txt changes.
stamp="$dir/.trocar-configure-args"
if [ ! -f "$dir/build.ninja" ] || [ "$(cat "$stamp" 2>/dev/null)" != "${args[*]}" ]; then
  echo "build: configuring ${dir#"$root"/}/" >&2
  cmake -S "$root" -B "$dir" "${args[@]}" >/dev/null
  echo "${args[*]}" >"$stamp"
fi
# ninja's progress lines become one line (scripts/progress.sh): an up-to-date tree prints nothing
# but ninja's one-liner, a first build about a dozen lines in a log.
source "$root/scripts/progress.sh"
set +e
cmake --build "$dir" "$@" 2>&1 | progress build
status=${PIPESTATUS[0]}
set -e
# `import trocar` (docs/python.md): a .pth file in the site folder of Debian's python3, and of the
# python3 first on PATH when that is another interpreter whose extension suffix the module has, names
# this tree's python/ folder, as an editable install would; rewritten only when it names another tree.
if [ "$status" = 0 ] && [ "$sanitize" = OFF ] && [ -d "$dir/python/trocar" ]; then
  for py in /usr/bin/python3 "$(command -v python3 || true)"; do
    [ -x "$py" ] || continue
    suffix=$("$py" -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))' 2> /dev/null) || continue
    compgen -G "$dir/python/trocar/_trocar$suffix" > /dev/null || continue
    site=$("$py" -c 'import site; print(site.getsitepackages()[0])')
    pth="$site/trocar-build.pth"
    [ "$(cat "$pth" 2> /dev/null)" = "$dir/python" ] && continue
    if mkdir -p "$site" 2> /dev/null && echo "$dir/python" > "$pth" 2> /dev/null; then
      echo "build: import trocar ($py): $pth names $dir/python" >&2
    else
      echo "build: cannot write $pth: use PYTHONPATH=$dir/python" >&2
    fi
  done
fi
exit "$status"
