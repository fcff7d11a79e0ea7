#!/usr/bin/env bash
# Builds igloo's C library and installs it for C and C++ hosts (Linux):
#
#   ffi/install.sh --prefix /usr/local        (default /usr/local; DESTDIR=... stages it)
#
#   PREFIX/include/igloo.h
#   PREFIX/lib/libigloo.so.X.Y.Z              SONAME libigloo.so.X (ffi/build.rs)
#   PREFIX/lib/libigloo.so.X -> libigloo.so.X.Y.Z
#   PREFIX/lib/libigloo.so   -> libigloo.so.X
#   PREFIX/lib/libigloo.a
#   PREFIX/lib/pkgconfig/igloo.pc             pkg-config igloo
#   PREFIX/lib/cmake/igloo/iglooConfig.cmake  find_package(igloo): igloo::igloo, igloo::igloo_static
#   PREFIX/lib/cmake/igloo/iglooConfigVersion.cmake   (SameMajorVersion)
#
# X.Y.Z is the version of ffi/Cargo.toml. Options:
#   --prefix DIR   where to install (absolute; default /usr/local)
#   --libdir DIR   the library folder, relative to the prefix (default lib)
#   --no-build     install what the last `cargo build --release -p igloo-ffi` left
# The build honours CARGO_TARGET_DIR, CARGO and cargo's other settings. Needs cargo, install(1)
# and sed; nothing here needs CMake or pkg-config.
set -euo pipefail

usage() {
    sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0"
    exit "${1:-0}"
}

prefix=/usr/local
libdir=lib
build=1
while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) [ $# -ge 2 ] || usage 2; prefix=$2; shift 2 ;;
        --prefix=*) prefix=${1#--prefix=}; shift ;;
        --libdir) [ $# -ge 2 ] || usage 2; libdir=$2; shift 2 ;;
        --libdir=*) libdir=${1#--libdir=}; shift ;;
        --no-build) build=0; shift ;;
        -h | --help) usage 0 ;;
        *) echo "install.sh: unknown argument '$1'" >&2; usage 2 ;;
    esac
done
case "$prefix" in
    /*) ;;
    *) echo "install.sh: --prefix must be absolute (igloo.pc records it), got '$prefix'" >&2; exit 2 ;;
esac
prefix=${prefix%/}
case "$libdir" in
    /* | *..* | '') echo "install.sh: --libdir must be a path inside the prefix, got '$libdir'" >&2; exit 2 ;;
esac
libdir=${libdir%/}

cd "$(dirname "$0")/.."
root=$PWD
cargo=${CARGO:-cargo}

# The version: the first `version = "..."` of ffi/Cargo.toml, its [package] table's.
version=$(sed -n 's/^version *= *"\([^"]*\)".*/\1/p' ffi/Cargo.toml | head -n 1)
if ! [[ "$version" =~ ^([0-9]+)\.([0-9]+)\.([0-9]+)$ ]]; then
    echo "install.sh: ffi/Cargo.toml's version '$version' is not MAJOR.MINOR.PATCH" >&2
    exit 1
fi
major=${BASH_REMATCH[1]}
minor=${BASH_REMATCH[2]}

if [ "$build" -eq 1 ]; then
    "$cargo" build --release -p igloo-ffi
fi
# Where cargo put it: CARGO_TARGET_DIR, build.target-dir in a config, or ./target.
target_dir=$("$cargo" metadata --no-deps --format-version 1 --offline |
    sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
release=${target_dir:-$root/target}/release
for f in libigloo.so libigloo.a; do
    if [ ! -f "$release/$f" ]; then
        echo "install.sh: $release/$f is missing; run without --no-build" >&2
        exit 1
    fi
done

dest=${DESTDIR:-}$prefix
inc=$dest/include
lib=$dest/$libdir
echo "install.sh: installing igloo $version into ${DESTDIR:+$DESTDIR (staged) for }$prefix"
install -d "$inc" "$lib" "$lib/pkgconfig" "$lib/cmake/igloo"
install -m 644 include/igloo.h "$inc/igloo.h"
install -m 755 "$release/libigloo.so" "$lib/libigloo.so.$version"
ln -sfn "libigloo.so.$version" "$lib/libigloo.so.$major"
ln -sfn "libigloo.so.$major" "$lib/libigloo.so"
install -m 644 "$release/libigloo.a" "$lib/libigloo.a"

# From PREFIX/LIBDIR/cmake/igloo back up to PREFIX: one `..` per folder below the prefix.
up=..
IFS=/ read -r -a parts <<<"$libdir/cmake"
for part in "${parts[@]}"; do
    [ -z "$part" ] || [ "$part" = . ] || up=$up/..
done
# Pointer size of the libraries, for the CMake version check (8 on 64-bit targets).
sizeof_void_p=$(getconf LONG_BIT 2>/dev/null || echo 64)
sizeof_void_p=$((sizeof_void_p / 8))

subst() { # template output
    sed -e "s|@PREFIX@|$prefix|g" \
        -e "s|@LIBDIR@|$libdir|g" \
        -e "s|@VERSION@|$version|g" \
        -e "s|@VERSION_MAJOR@|$major|g" \
        -e "s|@VERSION_MINOR@|$minor|g" \
        -e "s|@NEXT_MAJOR@|$((major + 1))|g" \
        -e "s|@SOVERSION@|$major|g" \
        -e "s|@PREFIX_FROM_CMAKEDIR@|$up|g" \
        -e "s|@SIZEOF_VOID_P@|$sizeof_void_p|g" \
        "$1" >"$2.tmp"
    if grep -n '@[A-Z_]*@' "$2.tmp" >&2; then
        echo "install.sh: $1 has a placeholder this script does not fill" >&2
        rm -f "$2.tmp"
        exit 1
    fi
    chmod 644 "$2.tmp"
    mv "$2.tmp" "$2"
}
subst ffi/pkg/igloo.pc.in "$lib/pkgconfig/igloo.pc"
subst ffi/pkg/iglooConfig.cmake.in "$lib/cmake/igloo/iglooConfig.cmake"
subst ffi/pkg/iglooConfigVersion.cmake.in "$lib/cmake/igloo/iglooConfigVersion.cmake"

echo "install.sh: done. Use it with"
echo "  cmake -DCMAKE_PREFIX_PATH=$prefix ...   and find_package(igloo REQUIRED)"
echo "  PKG_CONFIG_PATH=$prefix/$libdir/pkgconfig pkg-config --cflags --libs igloo"
