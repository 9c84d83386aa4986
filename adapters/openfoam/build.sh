#!/usr/bin/env bash
# Build the OpenFOAM adapter: libtfsiFoam.so = C++ fvOption tfsiPenalty +
# functionObject tfsiCoupling + the Rust bridge (static library), and the
# solver tfsiBuoyantBoussinesqPimpleFoam (OpenFOAM's, with the overlap's
# volume source in its continuity equation; step 5) for
# `[fluid.overlap] solid_dilatation = true`.
#
# Works on a fresh Debian 12 machine as root: installs Debian's OpenFOAM
# (v1912) if absent, fetches its matching source for the headers (Debian
# ships none) into a cache, links the lnInclude directories, builds the Rust
# bridge (release) and compiles the C++ with plain g++. Idempotent and quick
# when everything is up to date.
#
# Usage: adapters/openfoam/build.sh          both; prints the library path last
#        adapters/openfoam/build.sh --if-stale  only when the library is
#            missing or older than its sources (what run_participant.sh and
#            `coordinator up` check); with --solver also the solver
# Env:   TFSI_CACHE        cache root (default ~/.cache/tfsi)
#        CARGO_TARGET_DIR  where cargo builds the bridge (default <repo>/target)
#        TFSI_BRIDGE_PROFILE  cargo profile of the bridge (default release)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cache="${TFSI_CACHE:-$HOME/.cache/tfsi}/openfoam"
lib_dir="$cache/lib"
obj_dir="$cache/obj"
lib="$lib_dir/libtfsiFoam.so"
say() { echo "openfoam build: $*" >&2; }
die() { echo "openfoam build: error: $*" >&2; exit 1; }

# --if-stale alone keeps the library current; the solver of solid_dilatation
# only with --solver (so a failure there cannot stop the runs that do not
# need it). A plain build.sh builds both.
if_stale=0; solver_flag=0
for arg in "$@"; do
    case "$arg" in
        --if-stale) if_stale=1 ;;
        --solver) solver_flag=1 ;;
        *) die "usage: build.sh [--if-stale [--solver]] (got '$*')" ;;
    esac
done
want_solver=1
[ "$if_stale" = 1 ] && want_solver=$solver_flag
solver_name=tfsiBuoyantBoussinesqPimpleFoam
solver_bin="$cache/bin/$solver_name"
solver_version="$cache/bin/.$solver_name.openfoam-version"

# One build at a time per cache (parallel `coordinator up` runs, tests).
mkdir -p "$cache"
exec 9>"$cache/.build.lock"
command -v flock >/dev/null 2>&1 && flock 9

solver_current() {  # built, newer than this script, for the installed OpenFOAM
    [ -x "$solver_bin" ] && [ ! "$here/build.sh" -nt "$solver_bin" ] \
        && [ "$(cat "$solver_version" 2>/dev/null)" = "$(dpkg-query -W -f='${Version}' openfoam 2>/dev/null)" ]
}
if [ "$if_stale" = 1 ]; then
    if [ -f "$lib" ] && { [ "$want_solver" = 0 ] || solver_current; } \
            && [ -z "$(find "$here/src" "$here/bridge/src" "$here/bridge/Cargo.toml" \
            "$repo/adapters/protocol/src" "$here/build.sh" -newer "$lib" -print -quit 2>/dev/null)" ]; then
        say "$lib is up to date"
        echo "$lib"
        exit 0
    fi
fi

# 1. OpenFOAM itself.
if ! command -v buoyantBoussinesqPimpleFoam >/dev/null 2>&1; then
    [ "$(id -u)" = 0 ] || die "OpenFOAM is not installed; run as root or: apt-get install openfoam"
    say "installing Debian's openfoam package"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openfoam >/dev/null
fi
foam_version="$(dpkg-query -W -f='${Version}' openfoam 2>/dev/null || true)"
[ -n "$foam_version" ] || die "buoyantBoussinesqPimpleFoam is on PATH but the Debian openfoam package is not installed; this build needs Debian's OpenFOAM (apt-get install openfoam)"
upstream="${foam_version%-*}"   # 1912.200626-1 -> 1912.200626
case "$upstream" in
    1912.*) ;;
    *) say "warning: built and tested against OpenFOAM 1912, found $foam_version" ;;
esac

# 2. Headers: the matching source from Debian's source archive. The
# libraries' headers for the adapter, and for tfsiBuoyantBoussinesqPimpleFoam
# (step 5) the solver's own sources and the headers it includes.
src_root="$cache/src"
src="$src_root/openfoam-OpenFOAM-v${upstream}"
stamp="$src/.tfsi-lnInclude-done"
solver_stamp="$src/.tfsi-solver-sources-done"
solver_dir="applications/solvers/heatTransfer"
solver_libs="sampling TurbulenceModels/turbulenceModels TurbulenceModels/incompressible
             thermophysicalModels/radiation surfMesh fileFormats"
if [ ! -f "$stamp" ] || { [ "$want_solver" = 1 ] && [ ! -f "$solver_stamp" ]; }; then
    mkdir -p "$src_root"
    tarball="$src_root/openfoam_${upstream}.orig.tar.bz2"
    if [ ! -f "$tarball" ]; then
        if ! grep -rqs '^Types:.*deb-src' /etc/apt/sources.list.d/ && \
           ! grep -qs '^deb-src' /etc/apt/sources.list 2>/dev/null; then
            [ "$(id -u)" = 0 ] || die "need deb-src entries to fetch OpenFOAM's source; run as root once"
            [ -f /etc/apt/sources.list.d/debian.sources ] \
                || die "no /etc/apt/sources.list.d/debian.sources to derive a deb-src entry from; add deb-src for bookworm by hand"
            say "enabling deb-src (/etc/apt/sources.list.d/tfsi-deb-src.sources)"
            sed 's/^Types: deb$/Types: deb-src/' /etc/apt/sources.list.d/debian.sources \
                > /etc/apt/sources.list.d/tfsi-deb-src.sources
            apt-get update -qq
        fi
        say "fetching the OpenFOAM $upstream source (45 MB) for its headers"
        (cd "$src_root" && apt-get source --download-only "openfoam=$foam_version" >/dev/null 2>&1) \
            || (cd "$src_root" && apt-get source --download-only openfoam >/dev/null) \
            || die "apt-get source openfoam failed (is deb-src enabled and the network up?)"
        [ -f "$tarball" ] || die "expected $tarball after apt-get source"
    fi
    # lnInclude = a symlink to every header and template source below each
    # library's directory (what wmakeLnInclude does, in well under a second).
    link_includes() {
        for d in "$@"; do
            local dir="$src/src/$d"
            rm -rf "$dir/lnInclude"
            mkdir -p "$dir/lnInclude"
            find "$dir" -path "$dir/lnInclude" -prune -o -type f \
                \( -name '*.H' -o -name '*.C' -o -name '*.h' -o -name '*.hxx' -o -name '*.cxx' \) \
                -exec ln -sf -t "$dir/lnInclude" {} +
        done
    }
    if [ ! -f "$stamp" ]; then
        say "extracting src/OpenFOAM, src/OSspecific/POSIX, src/finiteVolume, src/meshTools"
        tar xjf "$tarball" -C "$src_root" --wildcards \
            "openfoam-OpenFOAM-v${upstream}/src/OpenFOAM/*" \
            "openfoam-OpenFOAM-v${upstream}/src/OSspecific/POSIX/*" \
            "openfoam-OpenFOAM-v${upstream}/src/finiteVolume/*" \
            "openfoam-OpenFOAM-v${upstream}/src/meshTools/*"
        link_includes OpenFOAM OSspecific/POSIX finiteVolume meshTools
        touch "$stamp"
    fi
    if [ "$want_solver" = 1 ] && [ ! -f "$solver_stamp" ]; then
        say "extracting $solver_dir/buoyantBoussinesq{Pimple,Simple}Foam and the headers they include"
        patterns=("openfoam-OpenFOAM-v${upstream}/$solver_dir/buoyantBoussinesqPimpleFoam/*"
                  "openfoam-OpenFOAM-v${upstream}/$solver_dir/buoyantBoussinesqSimpleFoam/*"
                  "openfoam-OpenFOAM-v${upstream}/src/transportModels/*")
        for d in $solver_libs; do patterns+=("openfoam-OpenFOAM-v${upstream}/src/$d/*"); done
        tar xjf "$tarball" -C "$src_root" --wildcards "${patterns[@]}"
        # shellcheck disable=SC2086
        link_includes $solver_libs
        touch "$solver_stamp"
    fi
fi

# 3. The Rust bridge (a static library, C ABI).
target_dir="${CARGO_TARGET_DIR:-$repo/target}"
if ! command -v cargo >/dev/null 2>&1; then
    [ -x "$HOME/.cargo/bin/cargo" ] && export PATH="$HOME/.cargo/bin:$PATH"
fi
command -v cargo >/dev/null 2>&1 || die "cargo not found; scripts/setup.sh installs Rust"
# TFSI_BRIDGE_PROFILE=dev shares the artifacts of `cargo test` (whose
# dependencies are optimised too) instead of a second, release build.
profile="${TFSI_BRIDGE_PROFILE:-release}"
case "$profile" in release) profile_dir=release ;; dev) profile_dir=debug ;; *) profile_dir="$profile" ;; esac
say "building the Rust bridge (cargo build --profile $profile -p tfsi-openfoam-bridge)"
(cd "$repo" && CARGO_TARGET_DIR="$target_dir" cargo build --profile "$profile" -q -p tfsi-openfoam-bridge) \
    || die "the Rust bridge did not build (output above)"
bridge_a="$target_dir/$profile_dir/libtfsi_openfoam_bridge.a"
[ -f "$bridge_a" ] || die "cargo built no $bridge_a"

# 4. The C++ part, recompiled when a source or header is newer than its object.
mkdir -p "$lib_dir" "$obj_dir"
cxx="${CXX:-g++}"
command -v "$cxx" >/dev/null 2>&1 || {
    [ "$(id -u)" = 0 ] || die "g++ not found; apt-get install g++"
    say "installing g++"; apt-get install -y -qq g++ >/dev/null; }
flags=(-std=c++11 -O2 -fPIC -m64 -ftemplate-depth-100 -Dlinux64
       -DOPENFOAM=1912 -DWM_DP -DWM_LABEL_SIZE=32 -DNoRepository
       -Wall -Wno-unused-parameter -Wno-old-style-cast -Wno-attributes
       -I"$here/src"
       -I"$src/src/finiteVolume/lnInclude" -I"$src/src/meshTools/lnInclude"
       -I"$src/src/OpenFOAM/lnInclude" -I"$src/src/OSspecific/POSIX/lnInclude")
newest_header="$(ls -t "$here"/src/*.H "$here"/src/*.h | head -1)"
objects=()
for c in tfsiPenaltyData tfsiPenalty tfsiCoupling; do
    o="$obj_dir/$c.o"
    objects+=("$o")
    if [ ! -f "$o" ] || [ "$here/src/$c.C" -nt "$o" ] || [ "$newest_header" -nt "$o" ]; then
        say "compiling $c.C"
        "$cxx" "${flags[@]}" -c "$here/src/$c.C" -o "$o" \
            || die "compiling adapters/openfoam/src/$c.C failed (output above)"
    fi
done
relink=0
[ -f "$lib" ] || relink=1
for f in "${objects[@]}" "$bridge_a"; do [ "$f" -nt "$lib" ] && relink=1; done
if [ "$relink" = 1 ]; then
    say "linking $lib"
    "$cxx" -shared -o "$lib.tmp" "${objects[@]}" "$bridge_a" \
        -Wl,--exclude-libs,ALL -Wl,--gc-sections -Wl,--strip-debug \
        -L/usr/lib -lfiniteVolume -lmeshTools -lOpenFOAM -ldl -lm -lpthread \
        || die "linking $lib failed (output above)"
    mv "$lib.tmp" "$lib"
fi
# 5. tfsiBuoyantBoussinesqPimpleFoam: Debian's buoyantBoussinesqPimpleFoam
# built from its own source with one change, a volume source in the
# pressure equation: laplacian(rAUf, p_rgh) = div(phiHbyA) - S, with S the
# field tfsiSolidDilatation that the tfsiPenalty fvOption keeps (chi div u_s
# with `solidDilatation yes`, else zero), so that div(phi) = S. The change
# is applied here, to the fetched source; nothing of OpenFOAM's is in this
# repository. Rebuilt when missing or older than this script.
if [ "$want_solver" = 1 ] && ! solver_current; then
    work="$obj_dir/$solver_name"
    rm -rf "$work"; mkdir -p "$work" "$cache/bin"
    cp "$src/$solver_dir/buoyantBoussinesqPimpleFoam/"*.H "$work/"
    cp "$src/$solver_dir/buoyantBoussinesqPimpleFoam/buoyantBoussinesqPimpleFoam.C" "$work/$solver_name.C"
    cp "$src/$solver_dir/buoyantBoussinesqSimpleFoam/readTransportProperties.H" "$work/"
    continuity='fvm::laplacian(rAUf, p_rgh) == fvc::div(phiHbyA)'
    [ "$(grep -cF "$continuity" "$work/pEqn.H")" = 1 ] \
        || die "OpenFOAM's $solver_dir/buoyantBoussinesqPimpleFoam/pEqn.H has no single '$continuity' line to add the solid's dilatation to (not OpenFOAM 1912?)"
    sed -i "s|$continuity|$continuity - mesh.lookupObject<volScalarField>(\"tfsiSolidDilatation\")|" "$work/pEqn.H"
    say "compiling $solver_name (OpenFOAM's solver with the overlap's volume source)"
    s="$src/src"
    "$cxx" "${flags[@]}" -w -I"$work" -I"$s/sampling/lnInclude" \
        -I"$s/TurbulenceModels/turbulenceModels/lnInclude" -I"$s/TurbulenceModels/incompressible/lnInclude" \
        -I"$s/transportModels" -I"$s/transportModels/incompressible/singlePhaseTransportModel" \
        -I"$s/thermophysicalModels/radiation/lnInclude" -I"$s/surfMesh/lnInclude" -I"$s/fileFormats/lnInclude" \
        "$work/$solver_name.C" -o "$solver_bin.tmp.$$" \
        -L/usr/lib -lfiniteVolume -lfvOptions -lmeshTools -lsampling -lturbulenceModels \
        -lincompressibleTurbulenceModels -lincompressibleTransportModels -lradiationModels \
        -latmosphericModels -lOpenFOAM -lPstream -ldl -lm \
        || { rm -f "$solver_bin.tmp.$$"; die "compiling $solver_name failed (output above)"; }
    mv "$solver_bin.tmp.$$" "$solver_bin"
    echo "$foam_version" > "$solver_version"
fi

# Up to date now, also when only this script or a source without effect on
# the objects changed: the staleness rule above (and run_participant.sh's)
# compares against the library's time.
touch "$lib"
echo "$lib"
