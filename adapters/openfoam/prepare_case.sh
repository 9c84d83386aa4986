#!/usr/bin/env bash
# Prepare an OpenFOAM case for a coupled run from a foam_cases template.
#
# Usage: adapters/openfoam/prepare_case.sh <template> <dest> <dt> <end_time> \
#            <eps> <rho> <cp> <mu> <k> [NAME=VALUE ...]
#   template  a folder under foam_cases/ (couette, two_blocks, flow_regimes,
#             asperities, rock_face, hot_block) or a path to a template folder
#   dest      the case folder to create (refused if it exists and was not
#             prepared by this script; a prepared one is replaced)
#   dt        time step, s (the case's deltaT; each advance of the
#             coordinator sets its own)
#   end_time  s (informative: the coordinator ends the run with finish)
#   eps       penalty relaxation time, s
#   rho, cp, mu, k   fluid density (kg/m3), heat capacity (J/(kg K)),
#             dynamic viscosity (Pa s), conductivity (W/(m K))
#   NAME=VALUE  overrides of the template's placeholders (its `defaults`
#             file lists them: NX, NY, WRITE_INTERVAL, T_INLET, ...)
#
# The case gets: nu = mu/rho and Pr = mu cp/k (transportProperties), the
# penalty fvOption with eps, the tfsiCoupling functionObject with rho.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
die() { echo "prepare_case: error: $*" >&2; exit 1; }

[ $# -ge 9 ] || die "usage: prepare_case.sh <template> <dest> <dt> <end_time> <eps> <rho> <cp> <mu> <k> [NAME=VALUE ...] (got $# arguments)"
template="$1"; dest="$2"; shift 2
names=(dt end_time eps rho cp mu k)
declare -A num
for n in "${names[@]}"; do
    v="$1"; shift
    awk -v x="$v" 'BEGIN { exit !(x ~ /^[+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?$/ && x + 0 > 0) }' \
        || die "$n must be a positive number, got '$v'"
    num[$n]="$v"
done

if [ ! -d "$template" ]; then
    [ -d "$repo/foam_cases/$template" ] || die "no template '$template' (neither a folder nor foam_cases/$template)"
    template="$repo/foam_cases/$template"
fi
template="$(cd "$template" && pwd)"
common="$repo/foam_cases/common"
[ -d "$common" ] || die "missing $common (shared case files)"
[ -f "$template/system/blockMeshDict" ] || [ -d "$template/constant/polyMesh" ] \
    || die "template $template has neither system/blockMeshDict nor constant/polyMesh"
[ -d "$template/0" ] || die "template $template has no 0/ folder (initial fields)"

if [ -e "$dest" ]; then
    if [ -f "$dest/.tfsi-prepared" ]; then
        rm -rf "$dest"
    elif [ -d "$dest" ] && [ -z "$(ls -A "$dest")" ]; then
        rmdir "$dest"
    else
        die "$dest exists and was not prepared by prepare_case.sh; remove it or choose another destination"
    fi
fi
mkdir -p "$dest"
cp -r "$common/." "$dest/"
cp -r "$template/." "$dest/"
rm -f "$dest/defaults"

# Placeholder values: shared defaults < template defaults < derived < command line.
declare -A value
load_defaults() {
    [ -f "$1" ] || return 0
    while IFS= read -r line || [ -n "$line" ]; do
        case "$line" in ''|'#'*) continue ;; esac
        [[ "$line" == *=* ]] || die "$1: '$line' is not NAME=VALUE"
        value["${line%%=*}"]="${line#*=}"
    done < "$1"
}
load_defaults "$common/defaults"
load_defaults "$template/defaults"
value[DT]="${num[dt]}"
value[END_TIME]="${num[end_time]}"
value[EPS]="${num[eps]}"
value[RHO]="${num[rho]}"
value[CP]="${num[cp]}"
value[MU]="${num[mu]}"
value[K]="${num[k]}"
value[NU]="$(awk -v m="${num[mu]}" -v r="${num[rho]}" 'BEGIN { printf "%.17g", m / r }')"
value[PR]="$(awk -v m="${num[mu]}" -v c="${num[cp]}" -v k="${num[k]}" 'BEGIN { printf "%.17g", m * c / k }')"
for kv in "$@"; do
    [[ "$kv" == *=* ]] || die "extra argument '$kv' is not NAME=VALUE"
    k="${kv%%=*}"
    [[ "$k" =~ ^[A-Z][A-Z0-9_]*$ ]] || die "placeholder name '$k' must be upper case (A-Z, 0-9, _)"
    [ "$k" != APPLICATION ] || die "APPLICATION follows SOLID_DILATATION; set that instead"
    value["$k"]="${kv#*=}"
done
# The overlap's continuity: div U = 0 is Debian's solver, div U = chi div u_s
# our build of it (adapters/openfoam/build.sh, step 5).
case "${value[SOLID_DILATATION]:-no}" in
    yes) value[APPLICATION]=tfsiBuoyantBoussinesqPimpleFoam ;;
    no) value[APPLICATION]=buoyantBoussinesqPimpleFoam ;;
    *) die "SOLID_DILATATION must be yes or no, got '${value[SOLID_DILATATION]}'" ;;
esac

files=$(grep -rl '@[A-Z][A-Z0-9_]*@' "$dest" || true)
for f in $files; do
    for k in "${!value[@]}"; do
        v="${value[$k]}"
        v="${v//\\/\\\\}"; v="${v//|/\\|}"; v="${v//&/\\&}"
        sed -i "s|@$k@|$v|g" "$f"
    done
done
left=$(grep -rno '@[A-Z][A-Z0-9_]*@' "$dest" || true)
[ -z "$left" ] || die "placeholders without a value (pass NAME=VALUE): $(echo "$left" | head -5 | tr '\n' ' ')"

{
    echo "# prepared by adapters/openfoam/prepare_case.sh on $(date -u +%Y-%m-%dT%H:%M:%SZ)"
    echo "template=$template"
    for k in $(printf '%s\n' "${!value[@]}" | sort); do echo "$k=${value[$k]}"; done
} > "$dest/.tfsi-prepared"
echo "prepare_case: $dest from $template (dt ${num[dt]} s, eps ${num[eps]} s, nu ${value[NU]} m2/s, Pr ${value[PR]})" >&2
