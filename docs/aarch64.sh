#!/bin/sh
# Build delphin-autopilot for an aarch64 vehicle computer (Raspberry Pi, Jetson) on an x86-64
# Debian or Ubuntu machine, under qemu-user emulation, and try the result in an emulated
# aarch64 Debian without a C compiler. The procedure around it: docs/deploy.md, "aarch64".
#
#   sudo sh docs/aarch64.sh wheels OUT   OUT/wheels/: the package's wheel, its kernels compiled,
#                                        and the aarch64 wheels of the locked runtime set
#                                        (requirements/demo.txt, copied beside them)
#   sudo sh docs/aarch64.sh try OUT      installs OUT/wheels/ into a fresh venv of a
#                                        compiler-less aarch64 Debian, offline and hash-checked,
#                                        and flies the tank test; each step timed
#
# Run it from a checkout: it builds the committed tree (git archive HEAD). Each command makes
# its Debian root once, in OUT/build-root and OUT/target-root (about 400 MB each; rm -rf them
# when done). SUITE (default bookworm, the base of Raspberry Pi OS) and MIRROR (default:
# debootstrap's own) choose the Debian release; build on the oldest C library you deploy to.
# CA_BUNDLE: a certificate bundle for pip inside the roots, where TLS goes through a proxy of
# your own.
set -eu

SUITE=${SUITE:-bookworm}
MIRROR=${MIRROR:-}
CA_BUNDLE=${CA_BUNDLE:-}
checkout=$(cd "$(dirname "$0")/.." && pwd)

usage() {
    echo "usage: sudo sh docs/aarch64.sh wheels|try OUT" >&2
    exit 2
}

[ $# -eq 2 ] || usage
command=$1
out=$(mkdir -p "$2" && cd "$2" && pwd)

emulation() {
    if [ ! -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ]; then
        apt-get install -y qemu-user-static binfmt-support debootstrap
        [ -e /proc/sys/fs/binfmt_misc/status ] ||
            mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc
        update-binfmts --enable qemu-aarch64
    fi
    [ -e /proc/sys/fs/binfmt_misc/qemu-aarch64 ] || {
        echo "aarch64.sh: no binfmt handler for aarch64: this kernel cannot run the roots" >&2
        exit 1
    }
}

make_root() {  # DIR PACKAGES: a minimal aarch64 Debian with PACKAGES, made once
    [ -x "$1/usr/bin/python3" ] && return
    # shellcheck disable=SC2086 # MIRROR is empty or one word
    debootstrap --arch=arm64 --variant=minbase --include="$2" "$SUITE" "$1" $MIRROR
}

in_root() {  # DIR SCRIPT: run SCRIPT with bash in the root, /proc and /dev bound, DNS copied
    root=$1
    cp /etc/resolv.conf "$root/etc/resolv.conf"
    cert=
    if [ -n "$CA_BUNDLE" ]; then
        cp "$CA_BUNDLE" "$root/root/ca-bundle.crt"
        cert=PIP_CERT=/root/ca-bundle.crt
    fi
    mount --bind /proc "$root/proc"
    mount --bind /dev "$root/dev"
    status=0
    # shellcheck disable=SC2086 # cert is empty or one word
    env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 $cert \
        chroot "$root" /bin/bash -euo pipefail -c "$2" || status=$?
    umount "$root/dev" "$root/proc"
    return $status
}

case $command in
wheels)
    emulation
    build=$out/build-root
    make_root "$build" python3,python3-venv,python3-dev,gcc,libc6-dev,ca-certificates
    rm -rf "$build/src" "$build/wheels" "$build/venv"
    mkdir "$build/src"
    git -C "$checkout" archive HEAD | tar -x -C "$build/src"
    # The build runs on the lock's setuptools, wheel and pymavlink (no build isolation), as
    # `make` does; pip download then collects the lock's aarch64 wheels, every hash checked.
    in_root "$build" '
        python3 -m venv /venv
        pip="/venv/bin/python -m pip --disable-pip-version-check"
        $pip install --quiet --require-hashes --no-deps -r /src/requirements/demo.txt
        $pip wheel --no-deps --no-build-isolation --wheel-dir /wheels /src
        $pip download --quiet --require-hashes --no-deps -r /src/requirements/demo.txt -d /wheels
        cp /src/requirements/demo.txt /wheels/
    '
    rm -rf "$out/wheels"
    cp -r "$build/wheels" "$out/wheels"
    ls "$out/wheels"/delphin_autopilot-*.whl
    ;;
try)
    emulation
    [ -n "$(ls "$out"/wheels/delphin_autopilot-*.whl 2>/dev/null)" ] || {
        echo "aarch64.sh: no wheels in $out/wheels: run 'aarch64.sh wheels $2' first" >&2
        exit 1
    }
    target=$out/target-root
    make_root "$target" python3,python3-venv,ca-certificates
    rm -rf "$target/wheels" "$target/opt/delphin-autopilot" "$target/root/run"
    cp -r "$out/wheels" "$target/wheels"
    in_root "$target" '
        mkdir /root/run && cd /root/run
        venv=/opt/delphin-autopilot/.venv
        pip="$venv/bin/python -m pip --disable-pip-version-check"
        ! command -v cc gcc >/dev/null || { echo "this root has a C compiler" >&2; exit 1; }
        echo "== venv"; time python3 -m venv "$venv"
        echo "== the locked runtime set, hash-checked, offline"
        time $pip install --quiet --no-index --find-links /wheels --require-hashes --no-deps \
            -r /wheels/demo.txt
        echo "== the package"
        time $pip install --quiet --no-index --no-deps /wheels/delphin_autopilot-*.whl
        $pip check
        "$venv/bin/python" -c "from autopilot.core.control.drag_aware import kernels as k
print(\"drag-aware kernels:\", k.IMPLEMENTATION)"
        echo "== the tank test, offline closed loop"
        time "$venv/bin/autopilot-sitl" simulate --mission tank_test --out tank_test.csv
        echo "rows: $(($(wc -l < tank_test.csv) - 1))"
    '
    ;;
*)
    usage
    ;;
esac
