# Shared set-up for scripts/run.sh and scripts/test.sh: installs what is
# missing on a fresh Debian machine (run as root). Sourced, not executed.

setup_rust() {
    if ! command -v cargo >/dev/null 2>&1; then
        if [ -x "$HOME/.cargo/bin/cargo" ]; then
            export PATH="$HOME/.cargo/bin:$PATH"
        else
            echo "setup: installing Rust with Debian's packages" >&2
            apt-get update -qq && apt-get install -y -qq cargo rustc >/dev/null
        fi
    fi
}

# A full test build (dev profile: every test binary links zenoh) takes about
# 10 GB under target/; say so up front instead of failing in the linker with
# "No space left on device" half an hour later.
check_disk() {
    local need_gb=$1 dir=${CARGO_TARGET_DIR:-target} free_kb
    mkdir -p "$dir"
    free_kb=$(df -Pk "$dir" | awk 'NR == 2 { print $4 }')
    if [ -n "$free_kb" ] && [ "$free_kb" -lt $((need_gb * 1024 * 1024)) ]; then
        echo "setup: warning: only $((free_kb / 1024 / 1024)) GB free under $dir;" \
            "the build needs about $need_gb GB (set CARGO_TARGET_DIR elsewhere or free space)" >&2
    fi
}

# Python meshio reads our VTU files back in the I/O tests.
setup_meshio() {
    if ! python3 -c "import meshio" >/dev/null 2>&1; then
        echo "setup: installing Python meshio" >&2
        if ! command -v pip3 >/dev/null 2>&1 && ! python3 -m pip --version >/dev/null 2>&1; then
            apt-get update -qq && apt-get install -y -qq python3-pip >/dev/null
        fi
        python3 -m pip install -q meshio 2>/dev/null \
            || python3 -m pip install -q --break-system-packages meshio
    fi
}

# OpenFOAM (Debian's v1912), its headers and the TFSI adapter library, for
# the OpenFOAM fluid backend and its tests (adapters/openfoam/build.sh does
# all of it and is quick when up to date).
setup_openfoam() {
    "$(dirname "${BASH_SOURCE[0]}")/../adapters/openfoam/build.sh" >/dev/null
}

# matplotlib (and meshio) for scripts/benchmark.sh's figures (scripts/figures/*.py).
setup_plotting() {
    setup_meshio
    if ! python3 -c "import matplotlib, numpy" >/dev/null 2>&1; then
        echo "setup: installing Python matplotlib" >&2
        python3 -m pip install -q matplotlib numpy 2>/dev/null \
            || python3 -m pip install -q --break-system-packages matplotlib numpy
    fi
}
