#!/usr/bin/env bash
# End-to-end test of the Cloth Retarget extension in a real Blender (5.2 LTS, see NOTES.md):
#
#   1. validate + build the extension (make extension: a zip per platform and Blender Python); each
#      zip holds exactly what users need; the one of this Blender's Python is installed
#   2. install it in an isolated HOME; it is enabled and registered (prefs and --factory-startup --addons)
#   3. headless: the `-c cloth_retarget` command on a generated scene (PC2, report, saved .blend),
#      a bad input, and the saved .blend playing the PC2 through its Mesh Cache modifier; --alembic
#      and --usd read back by Blender's importers (or, where Blender lacks one, refused in one line)
#   3b. headless on a scene made elsewhere (MakeHuman bodies and cloth as point caches): the
#      paper's quality (<= 0.05 % of vertex-frames more than 1 mm inside), rest frame exact
#   4. GUI under Xvfb: the sidebar tab, a real click on Retarget, the result; screenshots; Live
#      Preview clicked on, three frames clicked in the timeline (the cloth moves, in the distance
#      measure's colours), Stretch and Push clicked (their colours on it), a worst frame's button
#      clicked (the frame changes), off by a click and by ctrl+z (the session as before); ctrl+s
#      during a long run saves the user's scene (checked headless) and the run goes on; ctrl+z
#      during a run cancels it, leaving nothing
#   4b. GUI: three characters selected by real clicks (two bodies, an armature), Retarget to
#      Selected clicked: two fitted, one reusing its own cloth, each playing its PC2 (in the GUI
#      and headless from the saved copy); ctrl+z takes the run away
#
#   PYTHON=/abs/python-with-bpy-5.0.1 tests/e2e/run.sh        (make e2e sets PYTHON)
#
# Outputs in out/e2e/ (cleaned first): logs/, build/*.zip, home/ (the isolated HOME), scene.blend,
# skirt.pc2, report.json, result.blend, gui.blend, gui.pc2, panel.png, panel_click.png, after.png,
# progress.png (best effort), preview_frame{3,7,11}.png, preview_{scale,stretch,push,worst_frame}.png,
# preview_readme.png (the README's picture), gui_result.json, exports/ (the Alembic and USD run);
# selected.blend, selected/*.pc2, selected_result.blend, selected_{panel,after,progress}.png,
# gui_selected_result.json.
# Exit 0 only if every check passed; otherwise "e2e: FAIL: ..." and exit 1.
#
# Environment:
#   BLENDER          a Blender to use instead of provisioning one (tests/e2e/provision_blender.sh)
#   CHROOT_RUN       how to run the GUI tools (default: chroot-run beside $BLENDER, else the host)
#   E2E_KEEP_GOING=1 record failures of step 1 and go on (if the repo's manifest is refused, build
#                    from a copy in out/e2e/staged/ whose too-long manifest strings are cut to 64
#                    characters), to see every problem in one run; still exits 1.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd -P)"
E2E="$REPO/tests/e2e"
OUT="$REPO/out/e2e"
LOGS="$OUT/logs"
E2E_HOME="$OUT/home"
MODULE=bl_ext.user_default.cloth_retarget
KEEP_GOING="${E2E_KEEP_GOING:-0}"
PYTHON="${PYTHON:-$REPO/.venv/bpy-5.0.1/bin/python}"

FAILURES=()
WARNINGS=()
STEP_NAMES=()
STEP_SECONDS=()
CURRENT=""
STARTED=$(date +%s.%N)
STEP_STARTED=$STARTED

say() { printf 'e2e: %s\n' "$*"; }
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

end_step() {
    if [[ -n "$CURRENT" ]]; then
        STEP_NAMES+=("$CURRENT")
        STEP_SECONDS+=("$(elapsed "$STEP_STARTED" "$(now)")")
    fi
    CURRENT=""
}
step() {
    end_step
    CURRENT="$1"
    STEP_STARTED=$(now)
    printf '\n=== %s\n' "$1"
}

summary() {
    local rc=$?
    end_step
    printf '\n=== timing summary\n'
    local i
    for i in "${!STEP_NAMES[@]}"; do
        printf '  %6s s  %s\n' "${STEP_SECONDS[$i]}" "${STEP_NAMES[$i]}"
    done
    printf '  %6s s  total\n' "$(elapsed "$STARTED" "$(now)")"
    for i in "${WARNINGS[@]}"; do printf 'e2e: warning: %s\n' "$i"; done
    if [[ ${#FAILURES[@]} -gt 0 ]]; then
        printf '\n'
        for i in "${FAILURES[@]}"; do printf 'e2e: FAIL: %s\n' "$i" >&2; done
        rc=1
    fi
    if [[ $rc -eq 0 ]]; then
        say "PASSED: all checks (outputs in $OUT)"
    else
        say "FAILED (exit $rc); logs in $LOGS" >&2
    fi
    exit "$rc"
}
trap summary EXIT

die() {  # fatal: stop here
    FAILURES+=("[$CURRENT] $*")
    exit 1
}
check_failed() {  # fatal unless E2E_KEEP_GOING=1
    if [[ "$KEEP_GOING" == 1 ]]; then
        FAILURES+=("[$CURRENT] $*")
        say "FAIL (going on, E2E_KEEP_GOING=1): $*" >&2
    else
        die "$@"
    fi
}
ok() { say "ok: $*"; }
warn() { WARNINGS+=("$*"); say "warning: $*"; }

# Files the add-on writes should get the usual mode (0666 minus the umask), like Blender's own.
check_mode() {
    local file=$1 mode want
    mode=$(stat -c %a "$file")
    want=$(printf '%o' $(( 0666 & ~$(umask) )))
    [[ "$mode" == "$want" ]] || warn "$(basename "$file") was written with mode $mode, not $want (umask $(umask))"
}

# Blender's (or a script's) output must show no error. Case-sensitive on purpose: "Error" and
# "error:" (Python exceptions, argparse, Blender's "Error: ..." reports), "ERROR"/"FATAL"/
# "CRITICAL" (Blender's log levels), "Traceback".
assert_clean() {  # assert_clean NAME: $LOGS/NAME.log
    local log="$LOGS/$1.log" hits
    hits=$(grep -nE 'Traceback|Error|error:|ERROR|FATAL|CRITICAL|Segmentation fault' "$log" || true)
    if [[ -n "$hits" ]]; then
        printf '%s\n' "--- $log" "$hits" >&2
        check_failed "errors in the output of '$1' (see $log)"
    fi
}

# run_logged NAME CMD...: stdout+stderr to $LOGS/NAME.log (also stdout/stderr apart), echo rc.
run_logged() {
    local name=$1 rc=0
    shift
    "$@" >"$LOGS/$name.out" 2>"$LOGS/$name.err" || rc=$?
    cat "$LOGS/$name.out" "$LOGS/$name.err" >"$LOGS/$name.log"
    return "$rc"
}
show_log() { sed 's/^/    | /' "$LOGS/$1.log" >&2; }

# gui_run DRIVER BLEND OUT_NAME LOG_NAME WHAT: tests/e2e/DRIVER.py driving Blender on $OUT/BLEND in
# its GUI under Xvfb (it writes $OUT/OUT_NAME.log, Blender's output); the driver's lines in
# $LOGS/LOG_NAME-driver.log, Blender's in $LOGS/LOG_NAME.log, both clean, or dies saying WHAT failed.
gui_run() {
    local driver=$1 blend=$2 out_name=$3 log_name=$4 what=$5 rc=0
    HOME="$E2E_HOME" "$CHROOT_RUN" env LIBGL_ALWAYS_SOFTWARE=1 \
        xvfb-run -a -s '-screen 0 1280x1200x24 -nolisten tcp' \
        python3 "$E2E/$driver.py" "$OUT/$blend" "$OUT" 2>&1 | tee "$LOGS/$log_name-driver.log" || rc=$?
    [[ -f "$OUT/$out_name.log" ]] && cp "$OUT/$out_name.log" "$LOGS/$log_name.log"
    [[ $rc -eq 0 ]] || { [[ -f "$LOGS/$log_name.log" ]] && show_log "$log_name"
        die "$what failed (exit $rc; $OUT/failure.png shows the screen)"; }
    assert_clean "$log_name"
    assert_clean "$log_name-driver"
}

# Headless Blender runs in the isolated HOME, each stopped after E2E_TIMEOUT seconds (default 300).
blender_home() { HOME="$E2E_HOME" timeout -k 10 "${E2E_TIMEOUT:-300}" "$BLENDER" "$@"; }

# --------------------------------------------------------------------------------------------
rm -rf --one-file-system "$OUT"
mkdir -p "$OUT" "$LOGS" "$OUT/build" "$E2E_HOME"
cd "$REPO"
[[ -x "$PYTHON" ]] || { say "FAIL: PYTHON=$PYTHON is not an executable Python with bpy (run make e2e)" >&2; exit 1; }

step "0. provision Blender"
BLENDER=$("$E2E/provision_blender.sh" | tail -n1)
[[ -x "$BLENDER" ]] || die "provision_blender.sh gave '$BLENDER', not an executable"
CHROOT_RUN="${CHROOT_RUN:-$(dirname "$BLENDER")/chroot-run}"
if [[ ! -x "$CHROOT_RUN" ]]; then
    CHROOT_RUN=env  # a host Blender: the GUI tools must be on the host
fi
VERSION=$("$BLENDER" -b --factory-startup --version 2>/dev/null | head -n1)
[[ "$VERSION" == Blender* ]] || die "$BLENDER does not start: '$VERSION'"
ok "$VERSION at $BLENDER; GUI tools via $CHROOT_RUN; bpy module: $PYTHON"

# --------------------------------------------------------------------------------------------
step "1. validate and build the extension"
SOURCE="$REPO"
if run_logged validate blender_home -b --factory-startup -c extension validate "$REPO" \
        && grep -q 'Success parsing TOML' "$LOGS/validate.log"; then
    ok "extension validate $REPO"
else
    show_log validate
    check_failed "'extension validate $REPO' refused the manifest (see above)"
    # E2E_KEEP_GOING: a copy of the working tree with the refused strings cut to 64 characters.
    SOURCE="$OUT/staged/src"
    mkdir -p "$SOURCE"
    tar -C "$REPO" --exclude=./.git --exclude=./.venv --exclude=./out -cf - . | tar -C "$SOURCE" -xf -
    "$PYTHON" - "$SOURCE/blender_manifest.toml" <<'EOF'
import re, sys
path = sys.argv[1]
text = open(path).read()
def cut(match):
    key, value = match.group(1), match.group(2)
    return f'{key}"{value[:64].rstrip()}"' if len(value) > 64 else match.group(0)
open(path, "w").write(re.sub(r'^(\w+ = )"([^"\n]*)"', cut, text, flags=re.M))
EOF
    run_logged validate-staged blender_home -b --factory-startup -c extension validate "$SOURCE" \
        || { show_log validate-staged; die "even the staged manifest is refused"; }
    say "building from the staged copy $SOURCE instead (manifest strings cut to 64 characters)"
fi
# make extension: a zip per platform and Blender Python, each built and validated by this Blender.
run_logged build env BLENDER="$BLENDER" make -s -C "$REPO" extension DIST="$OUT/build" EXTENSION_SOURCE="$SOURCE" \
    || { show_log build; die "'make extension' failed (see above)"; }
assert_clean build
shopt -s nullglob
zips=("$OUT"/build/*.zip)
shopt -u nullglob
[[ ${#zips[@]} -eq 9 ]] || { show_log build; die "expected a zip per platform and Python (9) in $OUT/build, found ${#zips[@]}"; }
for zip in "${zips[@]}"; do
    if "$PYTHON" "$E2E/host_checks.py" zip "$zip" >"$LOGS/zip.log"; then
        say "$(cat "$LOGS/zip.log")"
    else
        zip_problem=$(cat "$LOGS/zip.log")
        check_failed "the zip's contents are wrong (allow-list in tests/e2e/host_checks.py): ${zip_problem#FAIL: }"
    fi
done
# The zip of this Blender's Python (Debian's Blender 5.2 runs its system Python, 3.14).
BLENDER_PY=$("$BLENDER" -b --factory-startup --python-expr \
    'import sys; print("E2E-PYTHON py%d%d" % sys.version_info[:2])' 2>/dev/null | sed -n 's/^E2E-PYTHON //p')
ZIP=$(ls "$OUT"/build/*-linux_x64_"$BLENDER_PY".zip 2>/dev/null) \
    || die "no linux_x64 zip for this Blender's Python ($BLENDER_PY) in $OUT/build"
ok "built $(for zip in "${zips[@]}"; do printf '%s (%s MiB) ' "$(basename "$zip")" $(( $(stat -c %s "$zip") / 1048576 )); done); installing $(basename "$ZIP")"

# --------------------------------------------------------------------------------------------
step "2. install in an isolated HOME; enabled and registered"
run_logged install blender_home -b -c extension install-file -r user_default -e "$ZIP" \
    || { show_log install; die "extension install-file failed"; }
grep -q 'Installed "cloth_retarget"' "$LOGS/install.log" || { show_log install; die "install-file did not say Installed"; }
assert_clean install
installed=$(find "$E2E_HOME/.config/blender" -path '*/extensions/user_default/cloth_retarget/blender_manifest.toml' \
    2>/dev/null | head -n1)
[[ -n "$installed" ]] || die "install-file said Installed but nothing is in $E2E_HOME/.config/blender/*/extensions/user_default/"
ok "installed into $(dirname "$installed")"

run_logged registered blender_home -b --python-exit-code 1 --python "$E2E/check_registered.py" \
    -- "$MODULE" --in-prefs --toggle || { show_log registered; die "not enabled/registered in a fresh 'blender -b'"; }
assert_clean registered
say "$(grep -h 'E2E-REGISTERED' "$LOGS/registered.log")"

run_logged commands blender_home -b -c help || { show_log commands; die "'blender -b -c help' failed"; }
grep -qx $'\tcloth_retarget' "$LOGS/commands.log" || { show_log commands; die "'-c help' does not list the cloth_retarget command"; }
assert_clean commands
ok "'blender -b -c help' lists the cloth_retarget command"

run_logged registered-factory blender_home -b --factory-startup --addons "$MODULE" --python-exit-code 1 \
    --python "$E2E/check_registered.py" -- "$MODULE" \
    || { show_log registered-factory; die "not registered with --factory-startup --addons $MODULE"; }
assert_clean registered-factory
run_logged cli-help-factory blender_home -b --factory-startup --addons "$MODULE" -c cloth_retarget --help \
    || { show_log cli-help-factory; die "'-c cloth_retarget --help' failed with --factory-startup --addons"; }
grep -q 'usage: cloth_retarget' "$LOGS/cli-help-factory.log" || { show_log cli-help-factory; die "no usage from -c cloth_retarget --help"; }
assert_clean cli-help-factory
ok "--factory-startup --addons $MODULE: registered, and '-c cloth_retarget --help' prints its usage"

# --------------------------------------------------------------------------------------------
step "3. headless: -c cloth_retarget on a generated scene"
run_logged make-scenes "$PYTHON" "$E2E/make_scenes.py" "$OUT" || { show_log make-scenes; die "make_scenes.py failed"; }
assert_clean make-scenes
ok "$(grep -h 'make_scenes:' "$LOGS/make-scenes.log")"

SCENE="$OUT/scene.blend"
CLI=(--source-body Woman --source-cloth Skirt --target-body Child --target-cloth Skirt.child
     --frames 1 12 --rest-frame 1)
run_logged cli blender_home -b "$SCENE" -c cloth_retarget "${CLI[@]}" --output "$OUT/skirt.pc2" \
    --report "$OUT/report.json" --save "$OUT/result.blend" \
    || { show_log cli; die "blender -b SCENE -c cloth_retarget ... exited non-zero"; }
assert_clean cli
for f in skirt.pc2 report.json result.blend; do
    [[ -s "$OUT/$f" ]] || { show_log cli; die "the command exited 0 but did not write $OUT/$f"; }
done
grep -h 'cloth_retarget: wrote' "$LOGS/cli.log" | sed 's/^/e2e:   /'
# report.scene is bpy.data.filepath when the command ran: SCENE if Blender loaded it before -c.
"$PYTHON" "$E2E/host_checks.py" report "$OUT/report.json" "$SCENE" "$OUT/skirt.pc2" >"$LOGS/report-check.log" \
    || { cat "$LOGS/report-check.log" >&2; die "report.json: $(cat "$LOGS/report-check.log")"; }
say "$(cat "$LOGS/report-check.log")"
ok "Blender loaded $SCENE before running the -c command (the report's scene is that file)"
"$PYTHON" "$E2E/host_checks.py" pc2 "$OUT/skirt.pc2" 192 12 1 >"$LOGS/pc2-check.log" \
    || die "skirt.pc2: $(cat "$LOGS/pc2-check.log")"
say "$(cat "$LOGS/pc2-check.log")"
check_mode "$OUT/skirt.pc2"
check_mode "$OUT/report.json"

# The bundled numba's kernels ran (no "Slower path" line) and give the numpy path's PC2 in this
# Blender; with bpy from PyPI (its venv's numba) too, and what Blender 5.2 and bpy 5.0.1 give apart
# (their evaluations differ) is no more with the kernels than on the numpy path.
"$PYTHON" -c 'import json, sys
slower = [w for w in json.load(open(sys.argv[1]))["warnings"] if w.startswith("Slower path")]
sys.exit(f"the run took the slower path: {slower}" if slower else 0)' "$OUT/report.json" || die "no compiled kernels in the command"
blender_numpy() { CLOTH_RETARGET_KERNELS=numpy blender_home "$@"; }
pypi() { "$PYTHON" -m cloth_retarget "$@"; }
pypi_numpy() { CLOTH_RETARGET_KERNELS=numpy "$PYTHON" -m cloth_retarget "$@"; }
run_logged cli-numpy blender_numpy -b "$SCENE" -c cloth_retarget "${CLI[@]}" --output "$OUT/skirt_numpy.pc2" \
    --report "$OUT/report_numpy.json" || { show_log cli-numpy; die "the command on the numpy path failed"; }
grep -q 'Slower path (no compiled kernels): switched off' "$LOGS/cli-numpy.log" \
    || { show_log cli-numpy; die "the numpy path's run did not say it ran the slower path"; }
for run in pypi pypi_numpy; do
    run_logged "cli-$run" "$run" "$SCENE" "${CLI[@]}" --output "$OUT/skirt_$run.pc2" --report "$OUT/report_$run.json" \
        || { show_log "cli-$run"; die "the command with bpy from PyPI failed ($run)"; }
done
"$PYTHON" "$E2E/host_checks.py" kernels "$OUT/skirt.pc2" "$OUT/skirt_numpy.pc2" "$OUT/skirt_pypi.pc2" \
    "$OUT/skirt_pypi_numpy.pc2" >"$LOGS/kernels-check.log" || die "the compiled kernels: $(cat "$LOGS/kernels-check.log")"
say "$(cat "$LOGS/kernels-check.log")"

# A bad input: non-zero exit, one line naming the problem, nothing written.
mkdir -p "$OUT/bad"
rc=0
run_logged cli-bad blender_home -b "$SCENE" -c cloth_retarget --source-body Woman --source-cloth Skirt \
    --target-body Nobody --target-cloth Skirt.child --frames 1 12 --rest-frame 1 \
    --output "$OUT/bad/skirt.pc2" --report "$OUT/bad/report.json" --save "$OUT/bad/result.blend" || rc=$?
[[ $rc -ne 0 ]] || { show_log cli-bad; die "--target-body Nobody exited 0"; }
mapfile -t err_lines < <(grep -v '^[[:space:]]*$' "$LOGS/cli-bad.err" || true)
mapfile -t out_lines < <(grep -v -e '^[[:space:]]*$' -e '^Blender [0-9]' "$LOGS/cli-bad.out" || true)
if [[ ${#err_lines[@]} -ne 1 || ${#out_lines[@]} -ne 0 || "${err_lines[0]:-}" != *"'Nobody'"* ]]; then
    show_log cli-bad
    die "--target-body Nobody: expected exactly one line naming 'Nobody' (exit $rc)"
fi
written=$(find "$OUT/bad" -mindepth 1 | head -n 5)
[[ -z "$written" ]] || die "--target-body Nobody still wrote: $written"
ok "--target-body Nobody: exit $rc, one line: ${err_lines[0]}"

# Stopped by SIGTERM in the middle: exit 143, one line, the earlier results byte for byte, no temporary file.
STOPPED="$OUT/stopped"
mkdir -p "$STOPPED"
LONG=(--source-body Woman --source-cloth Skirt --target-body Child --target-cloth Skirt.child --rest-frame 1
      --output "$STOPPED/skirt.pc2" --report "$STOPPED/report.json" --save "$STOPPED/result.blend")
run_logged cli-before-stop blender_home -b "$OUT/long.blend" -c cloth_retarget "${LONG[@]}" --frames 1 12 \
    || { show_log cli-before-stop; die "the run before the stopped one failed"; }
before=$(cd "$STOPPED" && ls -A | sort | xargs sha256sum)
HOME="$E2E_HOME" "$BLENDER" -b "$OUT/long.blend" -c cloth_retarget "${LONG[@]}" --frames 1 400 \
    >"$LOGS/cli-stopped.out" 2>"$LOGS/cli-stopped.err" &
stopped_pid=$!  # Blender's own: the wrappers exec
past_80() {  # a progress line of 80 to 299 frames done (of 400)
    grep -qE 'retarget ([89][0-9]|[12][0-9][0-9])/400' "$LOGS/cli-stopped.out"
}
for _ in $(seq 600); do past_80 && break; sleep 0.1; done
past_80 || { kill "$stopped_pid" 2>/dev/null; die "the long run was not seen between frames 80 and 299"; }
kill -TERM "$stopped_pid"
rc=0
wait "$stopped_pid" || rc=$?
after=$(cd "$STOPPED" && ls -A | sort | xargs sha256sum)
mapfile -t err_lines < <(grep 'cloth_retarget' "$LOGS/cli-stopped.err" || true)
[[ $rc -eq 143 && ${#err_lines[@]} -eq 1 && "${err_lines[0]}" == *"stopped by SIGTERM"* ]] \
    || { cat "$LOGS/cli-stopped.err" >&2; die "SIGTERM in the middle: exit $rc (want 143), stderr above"; }
[[ "$before" == "$after" ]] || die "SIGTERM in the middle changed $STOPPED: $after"
ok "SIGTERM past frame 80 of 400: exit 143, '${err_lines[0]}', the earlier PC2, report and .blend unchanged, no temporary file"

# --jobs 2: two Blender processes share the frames; the same PC2, byte for byte, as one.
SHARED="$OUT/shared"
mkdir -p "$SHARED"
for jobs in 1 2; do
    run_logged "cli-jobs$jobs" blender_home -b "$OUT/long.blend" -c cloth_retarget --source-body Woman \
        --source-cloth Skirt --target-body Child --target-cloth Skirt.child --rest-frame 1 --frames 1 120 \
        --output "$SHARED/jobs$jobs.pc2" --report "$SHARED/jobs$jobs.json" --jobs "$jobs" \
        || { show_log "cli-jobs$jobs"; die "--jobs $jobs failed"; }
    assert_clean "cli-jobs$jobs"
done
cmp -s "$SHARED/jobs1.pc2" "$SHARED/jobs2.pc2" || die "--jobs 2 wrote another PC2 than --jobs 1"
processes=$("$PYTHON" -c 'import json, sys; print(json.load(open(sys.argv[1]))["processes"])' "$SHARED/jobs2.json")
[[ "$processes" == 2 ]] || die "--jobs 2 ran in $processes processes"
ok "--jobs 2 in real Blender: 2 processes, the same PC2 as --jobs 1, byte for byte ($(stat -c %s "$SHARED/jobs2.pc2") bytes)"

# --fit --drape: the target cloth made by Fit Target Cloth, both cloths settled by Blender's own
# cloth solver at the rest pose, then the retarget; the fitted object saved with the result.
FITTED="$OUT/fitted"
mkdir -p "$FITTED"
run_logged cli-fit blender_home -b "$SCENE" -c cloth_retarget --source-body Woman --source-cloth Skirt \
    --target-body Child --target-cloth "Fitted Skirt" --fit --drape --drape-frames 5 --pin-group pin \
    --frames 1 12 --rest-frame 1 --output "$FITTED/skirt.pc2" --report "$FITTED/report.json" \
    --save "$FITTED/result.blend" || { show_log cli-fit; die "--fit --drape failed"; }
assert_clean cli-fit
fit_facts=$("$PYTHON" - "$FITTED/report.json" <<'PY'
import json, sys
whole = json.load(open(sys.argv[1]))
report = whole["rows"][0]
fit, drape = whole["fit"][0], report["drape"]
assert fit["object"] == "Fitted Skirt" and report["objects"]["target_cloth"] == "Fitted Skirt", fit
assert fit["min_distance"] > 0 and drape["frames"] == 5 and drape["target_moved_mean"] > 0, drape
assert report["quality"]["penetration_rate"] == 0.0, report["quality"]
print(f"fitted {fit['vertices']} vertices ({fit['correspondence']}) {1000 * fit['min_distance']:.1f} mm off the body "
      f"in {fit['seconds']:.2f} s; draped 5 frames (the target moved {1000 * drape['target_moved_mean']:.2f} mm "
      f"on average) in {drape['seconds']:.2f} s; penetration 0")
PY
) || die "--fit --drape report: $fit_facts"
run_logged fit-saved blender_home -b "$FITTED/result.blend" --python-exit-code 1 \
    --python-expr 'import bpy, sys; sys.exit(0 if "Fitted Skirt" in bpy.data.objects else 1)' \
    || { show_log fit-saved; die "the saved .blend has no 'Fitted Skirt'"; }
ok "--fit --drape in real Blender: $fit_facts; the saved .blend has the fitted object"

run_logged playback blender_home -b "$OUT/result.blend" --python-exit-code 1 \
    --python "$E2E/check_playback.py" -- Skirt.child "$OUT/skirt.pc2" 1 2 6 12 \
    || { show_log playback; die "result.blend does not play skirt.pc2 (see above)"; }
assert_clean playback
say "$(grep -h 'E2E-PLAYBACK' "$LOGS/playback.log")"

# An outfit: the overskirt over the skirt in one run, a PC2 and a Mesh Cache per target cloth,
# the overskirt kept outside the skirt.
OUTFIT="$OUT/outfit"
mkdir -p "$OUTFIT"
run_logged cli-outfit blender_home -b "$OUT/outfit.blend" -c cloth_retarget --source-body Ada --target-body Bo \
    --garment "Ada Skirt" "Bo Skirt" pin --garment "Ada Overskirt" "Bo Overskirt" pin --frames 1 16 \
    --rest-frame 1 --output "$OUTFIT" --report "$OUTFIT/report.json" --save "$OUTFIT/result.blend" \
    || { show_log cli-outfit; die "the outfit's run failed"; }
assert_clean cli-outfit
outfit_facts=$("$PYTHON" - "$OUTFIT/report.json" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1]))["rows"]
assert [r["objects"]["target_cloth"] for r in rows] == ["Bo Skirt", "Bo Overskirt"], rows
assert all(r["quality"]["penetration_rate"] == 0.0 for r in rows), [r["quality"] for r in rows]
layered = rows[1]["quality"]
assert "layer_penetration_rate" not in rows[0]["quality"] and layered["layer_penetration_rate"] == 0.0, layered
print(f"2 rows, the overskirt inside the skirt in {layered['layer_penetration_rate']} of its vertex-frames "
      f"(deepest {1000 * layered['layer_worst_depth']:.2f} mm), both outside the body")
PY
) || die "the outfit's report: $outfit_facts"
for cloth in "Bo Skirt" "Bo Overskirt"; do
    run_logged "outfit-playback" blender_home -b "$OUTFIT/result.blend" --python-exit-code 1 \
        --python "$E2E/check_playback.py" -- "$cloth" "$OUTFIT/$cloth.pc2" 1 8 16 \
        || { show_log outfit-playback; die "the outfit's result.blend does not play $cloth.pc2"; }
done
ok "an outfit in real Blender: $outfit_facts; each target cloth plays its PC2"

# Alembic and USD out: the formats this Blender was built with are written and read back by its
# own importers (the PC2 placed as the target cloth stands); one it lacks is refused in one line,
# with nothing written (Debian's 5.2 has neither).
EXPORTS="$OUT/exports"
mkdir -p "$EXPORTS/refused"
read -r has_abc has_usd < <(blender_home -b --factory-startup --python-expr \
    'import bpy; print("E2E-FORMATS", int(bpy.app.build_options.alembic), int(bpy.app.build_options.usd))' \
    2>/dev/null | sed -n 's/^E2E-FORMATS //p') || die "could not ask Blender which exporters it was built with"
built=() missing=()
[[ "$has_abc" == 1 ]] && built+=(--alembic "$EXPORTS/skirt.abc") || missing+=(--alembic "$EXPORTS/refused/skirt.abc")
[[ "$has_usd" == 1 ]] && built+=(--usd "$EXPORTS/skirt.usd") || missing+=(--usd "$EXPORTS/refused/skirt.usd")
if [[ ${#missing[@]} -gt 0 ]]; then
    rc=0
    run_logged cli-export-refused blender_home -b "$SCENE" -c cloth_retarget "${CLI[@]}" \
        --output "$EXPORTS/refused/skirt.pc2" --report "$EXPORTS/refused/report.json" "${missing[@]}" || rc=$?
    mapfile -t err_lines < <(grep 'cloth_retarget' "$LOGS/cli-export-refused.err" || true)
    [[ $rc -eq 2 && ${#err_lines[@]} -eq 1 && "${err_lines[0]}" == *"this Blender was built without"* ]] \
        || { show_log cli-export-refused; die "${missing[0]} in a Blender without it: exit $rc, not one line saying so"; }
    [[ -z "$(find "$EXPORTS/refused" -mindepth 1 | head -n 1)" ]] || die "${missing[0]} refused but wrote files"
    ok "${missing[0]} ${missing[2]:-} refused: exit 2, '${err_lines[0]}', nothing written"
    warn "this Blender ($VERSION) has no ${missing[0]#--} ${missing[2]:+and no ${missing[2]#--}} exporter: their round trip is checked with bpy from PyPI (tests/blender/test_export.py)"
fi
if [[ ${#built[@]} -gt 0 ]]; then
    run_logged cli-export blender_home -b "$SCENE" -c cloth_retarget "${CLI[@]}" --output "$EXPORTS/skirt.pc2" \
        --report "$EXPORTS/report.json" --save "$EXPORTS/result.blend" "${built[@]}" \
        || { show_log cli-export; die "the command with ${built[*]} failed"; }
    assert_clean cli-export
    run_logged exports blender_home -b --python-exit-code 1 --python "$E2E/check_exports.py" -- \
        "$EXPORTS/result.blend" Skirt.child "$EXPORTS/skirt.pc2" "${built[1]}" ${built[3]:+"${built[3]}"} \
        || { show_log exports; die "the exported files do not give the PC2 back (see above)"; }
    say "$(grep -h 'E2E-EXPORTS' "$LOGS/exports.log")"
fi

# --------------------------------------------------------------------------------------------
step "3b. headless on a scene made elsewhere: MakeHuman characters as point caches"
FOREIGN="$OUT/foreign"
run_logged make-foreign "$PYTHON" "$E2E/make_foreign_scene.py" "$FOREIGN" \
    || { show_log make-foreign; die "make_foreign_scene.py failed"; }
run_logged cli-foreign blender_home -b "$FOREIGN/foreign.blend" -c cloth_retarget --source-body Dancer \
    --source-cloth "Dancer Dress" --target-body Kid --target-cloth "Kid Dress" --frames 1 25 --rest-frame 1 \
    --output "$FOREIGN/kid.pc2" --report "$FOREIGN/report.json" \
    || { show_log cli-foreign; die "the command failed on the scene made elsewhere"; }
assert_clean cli-foreign
"$PYTHON" "$E2E/host_checks.py" foreign "$FOREIGN/report.json" "$FOREIGN/kid.pc2" "$FOREIGN/foreign.blend" \
    "Kid Dress" >"$LOGS/foreign-check.log" 2>&1 \
    || { cat "$LOGS/foreign-check.log" >&2; die "scene made elsewhere: $(grep -h 'FAIL' "$LOGS/foreign-check.log")"; }
say "$(grep -h '^ok:' "$LOGS/foreign-check.log")"

step "4. GUI under Xvfb: sidebar tab, a real click on Retarget, screenshots"
gui_run gui_driver gui.blend gui gui "the GUI run"
"$PYTHON" "$E2E/host_checks.py" pc2 "$OUT/gui.pc2" 192 12 1 >"$LOGS/gui-pc2-check.log" \
    || die "gui.pc2: $(cat "$LOGS/gui-pc2-check.log")"
say "$(cat "$LOGS/gui-pc2-check.log")"
check_mode "$OUT/gui.pc2"
run_logged saved-mid-run blender_home -b "$OUT/mid_run.blend" --python-exit-code 1 --python "$E2E/check_saved.py" \
    || { show_log saved-mid-run; die "the .blend saved with ctrl+s during a run is not the user's scene (see above)"; }
assert_clean saved-mid-run
say "$(grep -h 'E2E-SAVED' "$LOGS/saved-mid-run.log")"
for png in panel.png panel_click.png after.png preview_frame3.png preview_frame7.png preview_frame11.png \
        preview_scale.png preview_stretch.png preview_push.png preview_worst_frame.png preview_readme.png; do
    [[ "$(head -c 8 "$OUT/$png" | od -An -tx1 | tr -d ' \n')" == 89504e470d0a1a0a ]] \
        || die "$OUT/$png is not a PNG"
done
"$PYTHON" - "$OUT/gui_result.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
v = r["verify"]
print(f"e2e: ok: ctrl+s during a run: it went on to {r['save_during_run']['samples']} frames; "
      f"ctrl+z during a run cancelled it, scenes left {r['undo_during_run']['scenes']}")
print(f"e2e: ok: clicked Retarget at {r['click']} (tabs via ctrl+Tab: {' > '.join(r['tabs_seen'])}); "
      f"modal seen running: {r['seen_running']}, progress.png: {r['progress_shot']}; "
      f"'{v['target']}' plays {v['modifier_filepath']} "
      f"(matches within {max(v['playback_error'].values()):.1e}); "
      f"GUI timings {', '.join(f'{k} {s:.1f} s' for k, s in r['timings'].items())}; {v['kernels']}")
p = r["preview"]
print(f"e2e: ok: Live Preview clicked on; timeline clicks to frames {', '.join(map(str, p['frames']))}: the cloth moved "
      f"{100 * p['moved_m']:.1f} cm ({p['pixels_changed']} pixels), the distance colours on it "
      f"({', '.join(str(f['counts']['distance']) for f in p['frames'].values())} pixels), the preview in "
      f"{', '.join('{:.0f}'.format(f['ms']) for f in p['frames'].values())} ms; the scale typed from 3 to 6 cm "
      f"moved their median hue from {p['scale_hue'][0]:.0f} to {p['scale_hue'][1]:.0f} degrees; Stretch and Push clicked: "
      f"{p['stretch']['stretch']} and {p['push']['push']} pixels of their colours, "
      f"{p['stretch']['distance']} and {p['push']['distance']} of the distance's left; the worst frame's button "
      f"went to frame {p['worst_frame_clicked']}; off by a click and by ctrl+z: {p['off']}")
EOF
ok "screenshots: $OUT/panel.png, $OUT/panel_click.png (the button found), $OUT/after.png, $OUT/preview_*.png$(
    [[ -f "$OUT/progress.png" ]] && printf ', %s (status bar while running)' "$OUT/progress.png")"

# --------------------------------------------------------------------------------------------
step "4b. GUI: three characters selected by clicks, Retarget to Selected clicked, each cloth plays"
gui_run gui_selected selected.blend gui_selected gui-selected "the Retarget to Selected GUI run"
for cloth in "Ada Skirt on Bo" "Ada Skirt on Cy" "Di Skirt"; do
    log_name="selected-playback-${cloth// /-}"
    run_logged "$log_name" blender_home -b "$OUT/selected_result.blend" --python-exit-code 1 \
        --python "$E2E/check_playback.py" -- "$cloth" "$OUT/selected/$cloth.pc2" 1 2 8 16 \
        || { show_log "$log_name"; die "selected_result.blend: '$cloth' does not play its PC2 (see above)"; }
    assert_clean "$log_name"
    say "$(grep -h 'E2E-PLAYBACK' "$LOGS/$log_name.log")"
done
for png in selected_panel.png selected_after.png; do
    [[ "$(head -c 8 "$OUT/$png" | od -An -tx1 | tr -d ' \n')" == 89504e470d0a1a0a ]] || die "$OUT/$png is not a PNG"
done
"$PYTHON" - "$OUT/gui_selected_result.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
run, cloths = r["run"], r["verify"]["cloths"]
print(f"e2e: ok: Bo's body, Cy's armature and Di's body selected by clicks at {r['points']}; Retarget to Selected "
      f"clicked at {r['click']}, done in {run['seconds']} s (seen running: {run['seen_running']}); "
      + "; ".join(f"'{name}' ({'fitted' if c['fitted'] else 'its own'}) plays its PC2 within "
                  f"{max(c['playback_error'].values()):.1e}, moving {100 * c['moved']:.1f} cm" for name, c in cloths.items())
      + f"; ctrl+z left {r['undone']}")
PY
ok "screenshots: $OUT/selected_panel.png, $OUT/selected_after.png$(
    [[ -f "$OUT/selected_progress.png" ]] && printf ', %s (status bar while running)' "$OUT/selected_progress.png")"
