#!/usr/bin/env bash
# sonoservo-igtl against the OpenIGTLink reference library (Debian's
# libopenigtlink-dev, OpenIGTLink 1.11, header version 1): the library's
# messages decode here to what it reads in them, ours read in the library
# as its own, and pyigtl's (crates/igtl/tests/data, version 1) read the
# same in both. Installs the package when missing. Run from the
# repository's top: bash tools/igtl/conformance.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ ! -f /usr/include/openigtlink/igtlMessageBase.h ]; then
  echo "conformance: installing libopenigtlink-dev"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libopenigtlink-dev) >/dev/null
fi
work="${CARGO_TARGET_DIR:-target}/igtl-conformance"
rm -rf "$work"
mkdir -p "$work/cpp" "$work/rust"
g++ -std=c++17 -O1 -I/usr/include/openigtlink tools/igtl/reference_peer.cpp -lOpenIGTLink -o "$work/peer"
cargo build --quiet --workspace --example conformance
ours="${CARGO_TARGET_DIR:-target}/debug/examples/conformance"
"$work/peer" write "$work/cpp"
"$ours" encode "$work/rust"
same() { # name, file a, file b
  if ! diff -u "$2" "$3"; then echo "conformance: $1 differ"; exit 1; fi
}
# The library's messages: what it reads in them, and what we read.
"$work/peer" read "$work"/cpp/*.bin > "$work/cpp-by-cpp.txt"
"$ours" decode "$work"/cpp/*.bin > "$work/cpp-by-rust.txt"
same "the reference library's messages read by both" "$work/cpp-by-cpp.txt" "$work/cpp-by-rust.txt"
# Ours, the same contents: the library reads what it reads in its own.
"$work/peer" read "$work"/rust/*.bin > "$work/rust-by-cpp.txt"
same "our messages read by the reference library" "$work/cpp-by-cpp.txt" "$work/rust-by-cpp.txt"
# pyigtl's version-1 messages, read by both.
py=crates/igtl/tests/data
"$work/peer" read $py/transform_v1.bin $py/image_v1.bin $py/string_v1.bin > "$work/py-by-cpp.txt"
"$ours" decode $py/transform_v1.bin $py/image_v1.bin $py/string_v1.bin > "$work/py-by-rust.txt"
same "pyigtl's messages read by both" "$work/py-by-cpp.txt" "$work/py-by-rust.txt"
echo "conformance: $(wc -l < "$work/cpp-by-cpp.txt") reference-library messages both ways and $(wc -l < "$work/py-by-cpp.txt") pyigtl messages agree"
