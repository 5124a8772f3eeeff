#!/usr/bin/env bash
# Installs what building and testing VOLT-rs needs, skipping whatever is already there:
# the wasm32 target, wasm-bindgen-cli at the exact version Cargo.toml pins, trunk, wasm-opt
# (npm's binaryen, for the release web build) and brotli (its precompressed files), ffmpeg
# from Debian (LeRobot videos are decoded and encoded with it), libhdf5-dev (robomimic and
# ALOHA datasets), Mesa's software Vulkan driver (the simulated cameras), ONNX Runtime's
# shared library from the PyPI onnxruntime wheel (exported policies), and with
# --test also what the tests need: wasm-pack, and from Debian Chromium and ChromeDriver (browser
# tests), Xvfb and ImageMagick (the desktop window test).
set -euo pipefail
cd "$(dirname "$0")/.."

for_tests=false
for arg in "$@"; do
  case "$arg" in
    --test) for_tests=true ;;
    *) echo "install-prereqs: unknown option $arg (use --test)" >&2; exit 2 ;;
  esac
done

say() { printf '[prereqs] %s\n' "$*"; }
export PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  say "adding the wasm32-unknown-unknown target"
  rustup target add wasm32-unknown-unknown
fi
for component in rustfmt clippy; do
  if ! rustup component list --installed | grep -q "^$component"; then
    rustup component add "$component"
  fi
done

# wasm-bindgen-cli must match the wasm-bindgen crate exactly (pinned with = in Cargo.toml).
wbg_version=$(sed -n 's/^wasm-bindgen = "=\([0-9.]*\)".*/\1/p' Cargo.toml)
if [ -z "$wbg_version" ]; then
  echo "install-prereqs: Cargo.toml must pin wasm-bindgen exactly (wasm-bindgen = \"=X.Y.Z\")" >&2
  exit 2
fi
if [ "$(wasm-bindgen --version 2>/dev/null | awk '{print $2}')" != "$wbg_version" ]; then
  say "installing wasm-bindgen-cli $wbg_version (a few minutes)"
  cargo install wasm-bindgen-cli --version "$wbg_version" --force
fi

# trunk is built with the dev profile: its release profile (fat LTO, one codegen unit) took
# 7m20s here on 2 idle cores against 2m48s, and trunk's own work (hashing, copying, calling
# cargo, wasm-bindgen and wasm-opt) takes about a second of a build either way.
trunk_version=0.21.14
if [ "$(trunk --version 2>/dev/null | awk '{print $2}')" != "$trunk_version" ]; then
  say "installing trunk $trunk_version (about 3-5 minutes on 2 cores)"
  CARGO_PROFILE_DEV_DEBUG=0 cargo install trunk --version "$trunk_version" --locked --debug --force
fi

apt_install() {
  say "installing Debian packages: $*"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q "$@"
}

base=()
command -v ffmpeg >/dev/null && command -v ffprobe >/dev/null || base+=(ffmpeg)
# robomimic and ALOHA HDF5 go through the system's libhdf5 (the hdf5-metno crate finds it with pkg-config).
pkg-config --exists hdf5 2>/dev/null || base+=(libhdf5-dev pkg-config)
# The simulated cameras render offscreen with wgpu: Mesa's lavapipe where there is no GPU.
[ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] || base+=(mesa-vulkan-drivers)
command -v brotli >/dev/null || base+=(brotli)
if [ ${#base[@]} -gt 0 ]; then
  apt_install "${base[@]}"
fi

# wasm-opt for the release web build (scripts/build-web.sh): npm's binaryen, pinned; Debian's
# binaryen is too old for the wasm that Rust emits and trunk's own download fails here.
binaryen_version=132.0.0
if [ "$(cat .tools/binaryen/version 2>/dev/null)" != "$binaryen_version" ]; then
  say "installing wasm-opt (npm binaryen $binaryen_version)"
  rm -rf .tools/binaryen
  mkdir -p .tools/binaryen
  npm install --prefix .tools/binaryen --no-audit --no-fund --loglevel=error "binaryen@$binaryen_version" >/dev/null
  echo "$binaryen_version" > .tools/binaryen/version
fi

# ONNX Runtime for the exported policies (`volt deploy`, the export tests): the shared library
# of PyPI's onnxruntime wheel, loaded at run time (ort's own binary download fails here).
ort_version=1.32.0
ort_lib=.tools/onnxruntime/libonnxruntime.so.$ort_version
if [ ! -f "$ort_lib" ]; then
  say "fetching libonnxruntime $ort_version from the PyPI onnxruntime wheel"
  wheel_dir=$(mktemp -d)
  python3 -m pip download --quiet --no-deps --only-binary=:all: --dest "$wheel_dir" "onnxruntime==$ort_version"
  mkdir -p .tools/onnxruntime
  python3 - "$wheel_dir" "$ort_lib" <<'PY'
import pathlib, sys, zipfile
wheel = next(pathlib.Path(sys.argv[1]).glob("onnxruntime-*.whl"))
target = pathlib.Path(sys.argv[2])
with zipfile.ZipFile(wheel) as z:
    name = next(n for n in z.namelist() if n.endswith("/" + target.name))
    tmp = target.with_suffix(".part")
    tmp.write_bytes(z.read(name))
    tmp.rename(target)
PY
  rm -rf "$wheel_dir"
fi

if $for_tests; then
  wasm_pack_version=0.15.1
  if [ "$(wasm-pack --version 2>/dev/null | awk '{print $2}')" != "$wasm_pack_version" ]; then
    say "installing wasm-pack $wasm_pack_version"
    cargo install wasm-pack --version "$wasm_pack_version" --force
  fi
  missing=()
  command -v chromium >/dev/null || missing+=(chromium)
  command -v chromedriver >/dev/null || missing+=(chromium-driver)
  command -v xvfb-run >/dev/null || missing+=(xvfb)
  command -v import >/dev/null || missing+=(imagemagick)
  if [ ${#missing[@]} -gt 0 ]; then
    apt_install "${missing[@]}"
  fi
fi
say "ready"
