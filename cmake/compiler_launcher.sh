#!/bin/sh
# The compiler launcher (CMAKE_CXX_COMPILER_LAUNCHER): compiler_launcher.sh <ccache> <compiler> <args...>
#
# ccache with precompiled headers (its manual, "Precompiled headers"):
#   - pch_defines,time_macros: without them ccache does not cache a file
#     compiled with a precompiled header;
#   - include_file_mtime,include_file_ctime: the header is precompiled moments
#     before its users compile, which ccache would take for a header still
#     being written;
#   - pch_external_checksum: a hit would otherwise hash the whole 190 MB .gch
#     once per source file (0.7 s of a 0.75 s hit, measured); ccache hashes
#     <header>.gch.sum instead, which this launcher writes from the .gch's
#     SHA-256 right after compiling it, and removes before, so that a .sum
#     never outlives its header.
export CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime
export CCACHE_PCH_EXTSUM=true
out= prev=
for arg in "$@"; do
  [ "$prev" = "-o" ] && out=$arg
  prev=$arg
done
case $out in
  *.gch)
    rm -f "$out.sum"
    "$@" || exit $?
    sum=$(sha256sum "$out") || exit $?
    printf '%s\n' "${sum%% *}" > "$out.sum.tmp" && mv -f "$out.sum.tmp" "$out.sum"
    ;;
  *) exec "$@" ;;
esac
