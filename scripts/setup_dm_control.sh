#!/usr/bin/env bash
# Fetches the model files of the dm_control suite environments, into the git-ignored third_party/
# folder (scripts/setup_mujoco.sh calls this; it can also run on its own):
#   scripts/setup_dm_control.sh
#
# * third_party/dm_control/suite/{pendulum,cartpole,acrobot}.xml and suite/common/{materials,
#   skybox,visual}.xml (the files those three include), taken unchanged from the PyPI wheel
#   dm-control==1.0.50 (folder dm_control/suite/; nothing of Python is used). The layout is the
#   wheel's, so the `./common/…` includes resolve as they do for dm_control.
#
# The wheel is fetched with `pip download` (PyPI only, no dependencies) into third_party/wheels/
# and checked against the SHA-256 pinned below; every extracted file is checked against its own
# pinned SHA-256 too. Nothing is fetched from anywhere else.
#
# Idempotent: when the files are in place (its own stamp file, third_party/dm_control/.complete,
# records the pinned version and hash) it returns at once without touching the network.
# Needs python3 with pip (for `pip download` and to unpack the wheel).
set -euo pipefail
cd "$(dirname "$0")/.."

DMC_VERSION=1.0.50
DMC_WHEEL=dm_control-1.0.50-py3-none-any.whl
DMC_SHA256=5434e1e51ff69016867426da7df6064b18d140e4d0a628f879bbcf0e7d0a586d
# path inside dm_control/suite/ → SHA-256
FILES=(
    "pendulum.xml 6ce0aceacde5bd30bf9965d08a7f4e31e61319d85b59b03c1bda523e5710a115"
    "cartpole.xml b1d184ffa2f74260a6ad3113cbf6f539a048055fcf735b7ca2dbe426dd66fc22"
    "acrobot.xml e203285c5779113bace0d9e1c6a1b1c7246dc019df6ded9790a99b8185ec5ed8"
    "common/materials.xml 83ee4f7d3f0c9b3003ad121c2c35169a32a922c437321278f27db60d577ccfac"
    "common/skybox.xml 71db77c7c88dd4e1b54eb394deecfba673bbf539d110de68aa229dee00abf107"
    "common/visual.xml 1e338ca511de35b902c4ca944d857c23fe4e7a5aea46a475cdc317dd454245b0"
)

dest=third_party/dm_control
wheels=third_party/wheels
stamp="$dest/.complete"
stamp_text="dm-control $DMC_VERSION $DMC_SHA256"

if [[ -f "$stamp" && "$(cat "$stamp")" == "$stamp_text" ]]; then
    ok=1
    for entry in "${FILES[@]}"; do
        [[ -f "$dest/suite/${entry%% *}" ]] || ok=0
    done
    ((ok)) && exit 0
fi

if ! python3 -m pip --version >/dev/null 2>&1; then
    echo "setup_dm_control.sh: needs python3 with pip (Debian: apt-get install python3-pip)" >&2
    exit 1
fi

mkdir -p "$wheels"
if [[ ! -f "$wheels/$DMC_WHEEL" ]] || ! echo "$DMC_SHA256  $wheels/$DMC_WHEEL" | sha256sum --check --status; then
    echo "setup_dm_control.sh: pip download dm-control==$DMC_VERSION" >&2
    rm -f "$wheels/$DMC_WHEEL"
    python3 -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
        --dest "$wheels" "dm-control==$DMC_VERSION"
fi
if [[ ! -f "$wheels/$DMC_WHEEL" ]]; then
    echo "setup_dm_control.sh: pip download dm-control==$DMC_VERSION did not produce $DMC_WHEEL" >&2
    exit 1
fi
if ! echo "$DMC_SHA256  $wheels/$DMC_WHEEL" | sha256sum --check --status; then
    echo "setup_dm_control.sh: $wheels/$DMC_WHEEL does not have the pinned SHA-256 $DMC_SHA256" >&2
    exit 1
fi

# Unpack into a fresh folder beside the destination, check, then swap it in, so that an
# interrupted run never leaves a half-filled third_party/dm_control behind.
tmp="$dest.tmp.$$"
rm -rf "$tmp"
mkdir -p "$tmp/suite/common"
trap 'rm -rf "$tmp"' EXIT

names=()
for entry in "${FILES[@]}"; do
    names+=("${entry%% *}")
done
python3 - "$wheels/$DMC_WHEEL" "$tmp/suite" "${names[@]}" <<'PY'
import sys
import zipfile
from pathlib import Path

wheel, out, *names = sys.argv[1:]
with zipfile.ZipFile(wheel) as z:
    for name in names:
        (Path(out) / name).write_bytes(z.read("dm_control/suite/" + name))
PY

for entry in "${FILES[@]}"; do
    name=${entry%% *} sha=${entry##* }
    if ! echo "$sha  $tmp/suite/$name" | sha256sum --check --status; then
        echo "setup_dm_control.sh: suite/$name from $DMC_WHEEL does not have the pinned SHA-256 $sha" >&2
        exit 1
    fi
done
echo "setup_dm_control.sh: extracted ${#FILES[@]} dm_control suite model files" >&2
echo "$stamp_text" > "$tmp/.complete"
rm -rf "$dest"
mv "$tmp" "$dest"
trap - EXIT
