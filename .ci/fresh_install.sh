#!/usr/bin/env bash
# The user install, checked from a fresh virtual environment (called by .ci/run after `make test`).
#
# torch first (the CPU build), then each package alone in the documented order -- icosphere, sphparam, icoconv,
# imdnet, the CLI -- with `pip install ./DIR` (no -e, no --no-deps: only what each declares), a one-line smoke test
# of each, its wheel's LICENSE; then the extras' one-line refusals without them, imdnet[synth] for the example
# generator, and `imd denoise` of the bundled example twice: the first run on an empty numba cache must print
# the compile notice, the second must not. Exit 0 when all of it passed; the failing step is named otherwise.
#
# Environment: PYTHON (default python3), TORCH (default torch==2.13.0, the CPU build that this machine's pip
# index gives), KEEP=1 to keep the temporary folder.
set -Eeuo pipefail
cd "$(dirname "$0")/.."
repo="$(pwd)"
PYTHON="${PYTHON:-python3}"
TORCH="${TORCH:-torch==2.13.0}"
work="$(mktemp -d "${TMPDIR:-/tmp}/imd-fresh-install.XXXXXX")"
if [ "${KEEP:-0}" = 1 ]; then echo "fresh install: keeping $work"; else trap 'rm -rf "$work"' EXIT; fi
export NUMBA_CACHE_DIR="$work/numba-cache"  # empty: the first denoise compiles, whatever the machine has cached
export PIP_DISABLE_PIP_VERSION_CHECK=1
start=$SECONDS
step_start=$SECONDS
current="setup"

step() {
    printf 'fresh install: %-58s (%3d s)\n' "$current" $((SECONDS - step_start))
    current="$*"
    step_start=$SECONDS
}
trap 'echo "fresh install: FAILED at: $current" >&2' ERR
fail() { echo "fresh install: FAILED at: $current: $*" >&2; exit 1; }

py="$work/venv/bin/python"
imd="$work/venv/bin/imd"
pip_install() { "$py" -m pip install --quiet "$@"; }
# a one-line smoke test, run outside the checkout so that nothing is imported from the sources
smoke() { (cd "$work" && "$py" -c "$1"); }
# the installed wheel of distribution $1 carries the LICENSE (PEP 639: .dist-info/licenses/LICENSE)
has_license() {
    smoke "import importlib.metadata as m; files = [str(f) for f in m.files('$1') or []]; \
assert any(f.endswith('licenses/LICENSE') for f in files), '$1: the wheel carries no LICENSE'"
}
# run "$@" in $work with stderr to $work/err; its exit status in $rc
run_capture() {
    if (cd "$work" && "$@") 2>"$work/err"; then rc=0; else rc=$?; fi
    cat "$work/err" >&2
}

"$PYTHON" -m venv "$work/venv"
pip_install --upgrade pip
step "pip install $TORCH"
pip_install "$TORCH"
smoke "import warnings; warnings.simplefilter('ignore'); import torch; print('  torch', torch.__version__)"

step "pip install ./packages/icosphere"
pip_install ./packages/icosphere
smoke "import icosphere; V, F = icosphere.icosphere(2); assert V.shape == (162, 3); print('  icosphere', icosphere.__version__)"
has_license imd-icosphere

step "pip install ./packages/sphparam"
pip_install ./packages/sphparam
smoke "import icosphere, sphparam; sphparam.check_mesh(*icosphere.icosphere(2)); print('  sphparam', sphparam.__version__)"
has_license imd-sphparam

step "pip install ./packages/icoconv"
pip_install ./packages/icoconv
smoke "import icoconv; print('  icoconv', icoconv.__version__)"
has_license imd-icoconv

step "pip install ./packages/imdnet"
pip_install ./packages/imdnet
smoke "import imdnet; from imdnet.pipeline import load_default_model; net, _ = load_default_model(); \
print('  imdnet', imdnet.__version__, 'default model r =', net.r)"
has_license imdnet

step "pip install . (imd-cli)"
pip_install .
"$imd" --version
"$imd" --help >/dev/null
has_license imd-cli

step "without the extras: one line naming them"
run_capture "$imd" dataset synth 1 -o "$work/shapes" --kinds cad
[ "$rc" -eq 2 ] || fail "imd dataset synth without manifold3d: exit $rc, expected 2"
grep -q "imdnet\[synth\]" "$work/err" || fail "imd dataset synth without manifold3d does not name imdnet[synth]"
run_capture "$imd" denoise "$work/missing.ply" -o "$work/out.ply" --render "$work/out.png"
[ "$rc" -eq 2 ] || fail "imd denoise --render without pyvista / matplotlib: exit $rc, expected 2"
grep -q "imd-cli\[render\]" "$work/err" || fail "imd denoise --render without them does not name imd-cli[render]"
run_capture "$imd" dataset build "$work" -o "$work/ds" --executor dask
[ "$rc" -eq 2 ] || fail "imd dataset build --executor dask without dask: exit $rc, expected 2"
grep -q "imdnet\[cluster\]" "$work/err" || fail "imd dataset build --executor dask without dask does not name imdnet[cluster]"

step "pip install ./packages/imdnet[synth]; the example"
pip_install "./packages/imdnet[synth]"
(cd "$work" && "$py" "$repo/examples/201_noisy_example.py" "$work/example")

step "imd denoise -r 4, cold numba cache: the compile notice"
run_capture "$imd" denoise example/example_noisy.ply -o example/denoised.ply -r 4
[ "$rc" -eq 0 ] || fail "imd denoise: exit $rc"
[ -s "$work/example/denoised.ply" ] || fail "imd denoise wrote no mesh"
grep -q "compiling geometry kernels" "$work/err" || fail "the first imd denoise printed no compile notice"

step "imd denoise -r 4, warm: no notice"
run_capture "$imd" denoise example/example_noisy.ply -o example/denoised.ply -r 4
[ "$rc" -eq 0 ] || fail "imd denoise (warm): exit $rc"
if grep -q "compiling geometry kernels" "$work/err"; then fail "the second imd denoise printed the compile notice"; fi

step "the README's install line, with the extras"
line="$(grep -m1 '^pip install ./packages/icosphere' README.md)" || fail "README.md has no install line"
(eval "${line/pip install/\"$py\" -m pip install --quiet}")
smoke "import pyvista, matplotlib, manifold3d"
"$imd" --version

shared="$repo/../shared/data/meshes/armadillo.ply"
if [ -f "$shared" ]; then
    step "imd denoise of a shared mesh (armadillo), default level"
    run_capture "$imd" noise "$shared" -o noisy_armadillo.ply --noise 0.2
    [ "$rc" -eq 0 ] || fail "imd noise: exit $rc"
    run_capture "$imd" denoise noisy_armadillo.ply -o denoised_armadillo.ply --gt "$shared"
    [ "$rc" -eq 0 ] && [ -s "$work/denoised_armadillo.ply" ] || fail "imd denoise of the shared armadillo: exit $rc"
else
    echo "fresh install: ../shared/data/meshes absent: the shared-mesh run is skipped"
fi

step "done"
echo "fresh install: passed in $((SECONDS - start)) s"
