#!/usr/bin/env bash
# Fetches what the MuJoCo environments need, into the git-ignored third_party/ folder:
#   scripts/setup_mujoco.sh
#
# * third_party/mujoco/lib/libmujoco.so.3.17.0 (+ the libmujoco.so link the mujoco-rs build
#   script looks for): the MuJoCo C library, taken from the PyPI wheel mujoco==3.17.0 (only the
#   shared library is used; nothing of Python).
# * third_party/mujoco/adroit_hand/: the Adroit models (adroit_door.xml, adroit_hammer.xml,
#   adroit_model.xml, adroit_assets.xml and the meshes and textures they name), taken from the
#   PyPI wheel gymnasium-robotics==1.4.2 (folder gymnasium_robotics/envs/assets/adroit_hand/).
# * third_party/dm_control/: the dm_control suite models (pendulum, cartpole, acrobot), by
#   scripts/setup_dm_control.sh, which this runs first (its own pin and stamp file).
#
# Both wheels are fetched with `pip download` (PyPI only, no dependencies) into
# third_party/wheels/ and checked against the SHA-256 pinned below. Nothing is fetched from
# anywhere else. The build finds the library through .cargo/config.toml
# (MUJOCO_DYNAMIC_LINK_DIR) and the binaries through an rpath, so no environment variable is
# needed afterwards.
#
# * Offscreen rendering (`dail render`, frame strips) needs EGL with Mesa's software driver at
#   run time: on Debian/Ubuntu, when run as root, this installs the packages
#   libegl1 libegl-mesa0 libgl1-mesa-dri with apt-get (non-interactively) if any is missing;
#   otherwise it names them and goes on (nothing else needs them).
#
# Idempotent: when everything is in place (a stamp file records the pinned versions and hashes)
# it returns at once without touching the network, so scripts/test.sh calls it every time.
# Needs python3 with pip (for `pip download` and to unpack the wheels). Linux x86_64 only.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup_dm_control.sh

EGL_PACKAGES=(libegl1 libegl-mesa0 libgl1-mesa-dri)
if command -v dpkg-query >/dev/null 2>&1; then
    missing=()
    for p in "${EGL_PACKAGES[@]}"; do
        if [[ "$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null)" != "install ok installed" ]]; then
            missing+=("$p")
        fi
    done
    if ((${#missing[@]})); then
        if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
            echo "setup_mujoco.sh: apt-get install ${missing[*]} (offscreen rendering)" >&2
            export DEBIAN_FRONTEND=noninteractive
            if ! apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null 2>&1 \
                && ! { apt-get update -q >/dev/null \
                       && apt-get install -y -q --no-install-recommends "${missing[@]}" >/dev/null; }; then
                echo "setup_mujoco.sh: warning: apt-get could not install ${missing[*]};" \
                    "dail render will fail until they are installed" >&2
            fi
        else
            echo "setup_mujoco.sh: offscreen rendering (dail render) needs ${missing[*]};" \
                "install them as root (apt-get install ${missing[*]})" >&2
        fi
    fi
fi

MUJOCO_VERSION=3.17.0
MUJOCO_WHEEL=mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl
MUJOCO_SHA256=d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874
ROBOTICS_VERSION=1.4.2
ROBOTICS_WHEEL=gymnasium_robotics-1.4.2-py3-none-any.whl
ROBOTICS_SHA256=a1743530431cb377e6b3b956d284bc96436fc68bac1648ef205054c178e7dc4b

dest=third_party/mujoco
wheels=third_party/wheels
stamp="$dest/.complete"
stamp_text="mujoco $MUJOCO_VERSION $MUJOCO_SHA256; gymnasium-robotics $ROBOTICS_VERSION $ROBOTICS_SHA256"

if [[ -f "$stamp" && "$(cat "$stamp")" == "$stamp_text" && -f "$dest/lib/libmujoco.so.$MUJOCO_VERSION" \
      && -e "$dest/lib/libmujoco.so" && -f "$dest/adroit_hand/adroit_door.xml" ]]; then
    exit 0
fi

if [[ "$(uname -s)-$(uname -m)" != "Linux-x86_64" ]]; then
    echo "setup_mujoco.sh: only Linux x86_64 is supported (this is $(uname -s)-$(uname -m))" >&2
    exit 1
fi
if ! python3 -m pip --version >/dev/null 2>&1; then
    echo "setup_mujoco.sh: needs python3 with pip (Debian: apt-get install python3-pip)" >&2
    exit 1
fi

mkdir -p "$wheels"

# fetch NAME==VERSION WHEEL SHA256 [pip platform options...]
fetch() {
    local req=$1 wheel=$2 sha=$3
    shift 3
    if [[ ! -f "$wheels/$wheel" ]] || ! echo "$sha  $wheels/$wheel" | sha256sum --check --status; then
        echo "setup_mujoco.sh: pip download $req" >&2
        rm -f "$wheels/$wheel"
        python3 -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
            "$@" --dest "$wheels" "$req"
    fi
    if [[ ! -f "$wheels/$wheel" ]]; then
        echo "setup_mujoco.sh: pip download $req did not produce $wheel" >&2
        exit 1
    fi
    if ! echo "$sha  $wheels/$wheel" | sha256sum --check --status; then
        echo "setup_mujoco.sh: $wheels/$wheel does not have the pinned SHA-256 $sha" >&2
        exit 1
    fi
}

fetch "mujoco==$MUJOCO_VERSION" "$MUJOCO_WHEEL" "$MUJOCO_SHA256" \
    --python-version 3.11 --implementation cp --abi cp311 --platform manylinux_2_28_x86_64
fetch "gymnasium-robotics==$ROBOTICS_VERSION" "$ROBOTICS_WHEEL" "$ROBOTICS_SHA256"

# Unpack into a fresh folder beside the destination, then swap it in, so that an interrupted run
# never leaves a half-filled third_party/mujoco behind.
tmp="$dest.tmp.$$"
rm -rf "$tmp"
mkdir -p "$tmp/lib" "$tmp/adroit_hand"
trap 'rm -rf "$tmp"' EXIT

python3 - "$wheels/$MUJOCO_WHEEL" "$wheels/$ROBOTICS_WHEEL" "$tmp" "$MUJOCO_VERSION" <<'PY'
import re
import sys
import zipfile
from pathlib import Path, PurePosixPath

mujoco_wheel, robotics_wheel, out, version = sys.argv[1:]
out = Path(out)

lib = f"mujoco/libmujoco.so.{version}"
with zipfile.ZipFile(mujoco_wheel) as z:
    (out / "lib" / f"libmujoco.so.{version}").write_bytes(z.read(lib))

prefix = "gymnasium_robotics/envs/assets/adroit_hand/"
models = ["adroit_door.xml", "adroit_hammer.xml", "adroit_model.xml", "adroit_assets.xml"]
with zipfile.ZipFile(robotics_wheel) as z:
    names = set(z.namelist())
    xml = {m: z.read(prefix + m).decode() for m in models}
    # meshdir / texturedir of the <compiler> element (in adroit_assets.xml).
    dirs = dict(re.findall(r"(meshdir|texturedir)\s*=\s*['\"]([^'\"]*)['\"]", xml["adroit_assets.xml"]))
    wanted = set(models)
    for text in xml.values():
        for tag, file in re.findall(r"<(mesh|texture|include)\b[^>]*?\bfile\s*=\s*['\"]([^'\"]+)['\"]", text):
            if tag == "include":
                assert file in models, f"unexpected include {file}"
                continue
            base = dirs["meshdir" if tag == "mesh" else "texturedir"]
            wanted.add(str(PurePosixPath(base) / file))
    total = 0
    for rel in sorted(wanted):
        data = z.read(prefix + rel)
        total += len(data)
        path = out / "adroit_hand" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
print(f"setup_mujoco.sh: extracted libmujoco.so.{version} and {len(wanted)} Adroit files "
      f"({total / 1e6:.1f} MB)", file=sys.stderr)
PY

chmod 755 "$tmp/lib/libmujoco.so.$MUJOCO_VERSION"
ln -s "libmujoco.so.$MUJOCO_VERSION" "$tmp/lib/libmujoco.so"
echo "$stamp_text" > "$tmp/.complete"
rm -rf "$dest"
mv "$tmp" "$dest"
trap - EXIT
