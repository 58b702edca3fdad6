#!/usr/bin/env bash
# Every GPU check and benchmark in one call on the GPU machine (device tool),
# building nothing: run scripts/prepare-device.sh here first, then call the
# device with carry [".device", ".gl"] and the command `bash scripts/gpu-run.sh`.
# Results go to $OUT (log.txt, results.tar.gz); sizes can be narrowed with
# SIZES=32,64 for a dry run on lavapipe. PARTS names the parts to run, in
# the order given (a short call when device time is short runs the first
# ones; a call cut off at its limit still returns what the finished parts wrote).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-/tmp/clothbench-out}
mkdir -p "$OUT" results
log="$OUT/log.txt"
: > "$log"
# Pack what exists after every step: a call cut off at its limit still returns it.
step() { [ -d results ] && tar czf "$OUT/results.tar.gz" results 2>/dev/null; echo "=== $* ($(date -u +%H:%M:%S))" | tee -a "$log"; }
quiet() { grep -v -e XDG_RUNTIME_DIR "$@" | tee -a "$log"; }

. scripts/device-env.sh
# Every GPU test must run here: a skip (technique unavailable) fails instead.
export CLOTHBENCH_REQUIRE_GPU=1
# NVRTC for t2 and t3 (cudarc loads it by name): the CUDA toolkit's lib64 first.
for d in /usr/local/cuda*/lib64 /usr/local/cuda*/targets/x86_64-linux/lib; do
  ls "$d"/libnvrtc.so* >/dev/null 2>&1 && export LD_LIBRARY_PATH="$d${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" && break
done
B=.device/clothbench
SIZES=${SIZES:-32,64,128,256,512,1024,2048}
PARTS=${PARTS:-tests,t3runs,fig2,human,handoff,small,accuracy,stability,truth}

# One cargo test binary, its whole output in results/tests-NAME.log, then
# its counts: passed, failed, skipped (tests that said SKIPPED; with
# CLOTHBENCH_REQUIRE_GPU=1 a skip is a failure, so 0 is expected).
run_test_binary() {
  local name=$1 limit=$2; shift 2
  CLOTHBENCH_BIN=$B timeout "$limit" ".device/$name-tests" --test-threads 1 --nocapture --include-ignored "$@" > "results/tests-$name.log" 2>&1
  echo "rc=$?" >> "results/tests-$name.log"
}
test_counts() {
  local f="results/tests-$1.log"
  local passed failed skipped rc
  passed=$(grep -o '[0-9]* passed' "$f" | tail -1 | cut -d' ' -f1)
  failed=$(grep -o '[0-9]* failed' "$f" | tail -1 | cut -d' ' -f1)
  skipped=$(grep -c '^SKIPPED' "$f")
  rc=$(grep -o '^rc=[0-9]*' "$f" | tail -1)
  echo "tests $1: ${passed:-?} passed, ${failed:-?} failed, $skipped skipped ($rc${passed:+}; no result line = cut off or crashed)"
  grep -E '^test .* (FAILED|ok)$|^SKIPPED|panicked|^---- ' "$f" | head -60
}

# The four agreement-test binaries at once (separate processes on the one
# GPU: they check results, not times), then each one's counts.
part_tests() {
  step "t1, t2, t3 and external-memory tests (cargo test binaries, in parallel)"
  local limit=${TESTS_TIMEOUT:-450}
  for b in t1 t2 t3 external_memory; do
    [ -x ".device/$b-tests" ] && run_test_binary $b "$limit" &
  done
  wait
  for b in t1 t2 t3 external_memory; do test_counts $b | tee -a "$log"; done
}

part_t2() {
  step "t2 agreement tests (cargo test binary)"
  ls -l ${LD_LIBRARY_PATH%%:*}/libnvrtc.so* 2>&1 | head -3 | tee -a "$log"
  run_test_binary t2 ${T2_TIMEOUT:-200}; test_counts t2 | tee -a "$log"
  step "t2 run moving-body (map hand-off every step)"
  timeout 60 $B run moving-body --technique t2 --json 2>&1 | quiet
}

part_t3() {
  step "t3 agreement tests (cargo test binary)"
  run_test_binary t3 ${T3_TIMEOUT:-300}; test_counts t3 | tee -a "$log"
  part_t3runs
}

# t3 on moving bodies and the walking human (issue 46 item 4): its lockstep
# test (human-walk among the scenes), its whole-run trajectories and the
# whole runs of moving bodies.
part_moving() {
  step "t3 on moving bodies: whole runs and lockstep (issue 46 item 4)"
  run_test_binary t3 ${T3_TIMEOUT:-300} moving_bodies takes_each_step trajectories; test_counts t3 | tee -a "$log"
  grep -E '^lockstep|steps: lockstep' results/tests-t3.log | tee -a "$log"
}

# t3's proximity contact (issue 46 items 1, 2): its test (self-fold with no
# crossing at any checked step, the T-shirt at most 20 at rest), then the
# T-shirt and self-fold run on t3 with and without it (crossings, stage
# times: the cost against the rest of the step).
part_proximity() {
  step "t3 proximity test"
  run_test_binary t3 ${T3_TIMEOUT:-300} proximity; test_counts t3 | tee -a "$log"
  grep -E 'with proximity|poked through' results/tests-t3.log | tee -a "$log"
  for s in self-fold tshirt; do
    for sc in none proximity; do
      step "t3 run $s, self_contact=$sc"
      timeout ${PROXIMITY_RUN_TIMEOUT:-150} $B run $s --technique t3 --collision rays --set collision.self_contact=$sc --until-rest --json > results/t3-$s-$sc.json 2> results/t3-$s-$sc.err
      python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print({k: d.get(k) for k in ['steps','self_intersections','first_self_intersection','worst_self_intersection','self_contact','final_strain','penetrating','stage_ms','ms_per_iteration']})" results/t3-$s-$sc.json 2>&1 | tee -a "$log" || tail -3 results/t3-$s-$sc.err | tee -a "$log"
    done
  done
}

# Jacobi velocity modification on the GPU techniques (issue 45): the t2
# tests (its test against the reference among them) and t1's Jacobi test,
# then drop-sphere benched with Gauss-Seidel (GS_PASSES) and with Jacobi
# (JACOBI_PASSES) passes.
part_jacobi() {
  step "t2 tests (Jacobi against the reference among them; JACOBI_TEST_FILTER=jacobi for that one alone)"
  run_test_binary t2 ${T2_TIMEOUT:-200} ${JACOBI_TEST_FILTER:-}; test_counts t2 | tee -a "$log"
  step "t1's Jacobi test"
  run_test_binary t1 ${T1_TIMEOUT:-120} jacobi; test_counts t1 | tee -a "$log"
  sed 's/^\[simulation\]$/[simulation]\nvelocity_modification = "jacobi"/' scenes/drop-sphere.toml > scenes/.drop-sphere-jacobi.toml
  grep -q '^velocity_modification = "jacobi"' scenes/.drop-sphere-jacobi.toml || echo "no [simulation] line to add jacobi under" | tee -a "$log"
  for vm in gauss-seidel jacobi; do
    local scene=drop-sphere passes=${GS_PASSES:-4}
    [ $vm = jacobi ] && scene=scenes/.drop-sphere-jacobi.toml passes=${JACOBI_PASSES:-8}
    step "bench drop-sphere, $vm, $passes passes"
    timeout ${JACOBI_BENCH_TIMEOUT:-120} $B bench --scene $scene --techniques ${JACOBI_TECHNIQUES:-t1,t2,t3} --sizes ${JACOBI_SIZES:-64,256,1024} --iters 50 --warmup 20 --error-max-side 128 --velocity-passes $passes --out results/bench-$vm 2>&1 | quiet
  done
}

# Issue 45 item 1: Jacobi passes inside t2-tile's one launch a step, against
# the per-pass launches and the paper's Gauss-Seidel passes, drop-sphere
# (TILEJ_SIZES, TILEJ_GS_PASSES, TILEJ_JACOBI_PASSES="8 16"); then the
# tile tests (the Jacobi ones among them) on the card.
part_tilejacobi() {
  step "t2's Jacobi test (t2, t2-block, t2-tile against the reference)"
  run_test_binary t2 ${T2_TIMEOUT:-120} jacobi; test_counts t2 | tee -a "$log"
  sed 's/^\[simulation\]$/[simulation]\nvelocity_modification = "jacobi"/' scenes/drop-sphere.toml > scenes/.drop-sphere-jacobi.toml
  grep -q '^velocity_modification = "jacobi"' scenes/.drop-sphere-jacobi.toml || echo "no [simulation] line to add jacobi under" | tee -a "$log"
  for p in ${TILEJ_GS_PASSES:-4} 0; do
    step "bench drop-sphere, gauss-seidel, $p passes"
    timeout ${TILEJ_TIMEOUT:-150} $B bench --scene drop-sphere --techniques ${TILEJ_TECHNIQUES:-t2,t2-tile,t2-tile-32,t2-block} --sizes ${TILEJ_SIZES:-64,256,1024} --iters 50 --warmup 20 --error-max-side 128 --velocity-passes $p --out results/tilej-gs$p 2>&1 | quiet
  done
  for p in ${TILEJ_JACOBI_PASSES:-8 16}; do
    step "bench drop-sphere, jacobi, $p passes"
    timeout ${TILEJ_TIMEOUT:-150} $B bench --scene scenes/.drop-sphere-jacobi.toml --techniques ${TILEJ_TECHNIQUES:-t2,t2-tile,t2-tile-32,t2-block} --sizes ${TILEJ_SIZES:-64,256,1024} --iters 50 --warmup 20 --error-max-side 128 --velocity-passes $p --out results/tilej-jacobi$p 2>&1 | quiet
  done
}

# t3 on the scenes it exists for: cloth-cloth on self-fold, occlusion.
part_t3runs() {
  step "t3 run self-fold and occlusion"
  for s in self-fold occlusion; do timeout 60 $B run $s --technique t3 --json 2>&1 | quiet; done
}

# Fig. 2 in one bench per pass count: t1, t2, t3, t2-copy and the tile and
# block shapes side by side on drop-sphere (issue 25), FIG2_PASSES="6 4 0".
part_fig2() {
  for p in ${FIG2_PASSES:-6 4 0}; do
    step "bench fig2, $p velocity-modification passes"
    timeout ${FIG2_TIMEOUT:-200} $B bench --scene drop-sphere --techniques ${FIG2_TECHNIQUES:-t1,t2,t3,t2-copy,t1-tile,t1-tile-8,t1-tile-8x2,t1-block,t2-tile,t2-tile-1,t2-block} --sizes ${FIG2_SIZES:-32,128,1024,2048} --iters 50 --warmup 20 --error-max-side 128 --velocity-passes $p --out results/fig2-vm$p 2>&1 | quiet
  done
}

part_run() {
  step "t1 run drop-sphere"
  timeout 40 $B run drop-sphere --technique t1 --collision image --json 2>&1 | quiet
}

part_bench() {
  step "bench"
  timeout 240 $B bench --techniques ${BENCH_TECHNIQUES:-cpu,t1,t1-unfused,t2} --sizes "$SIZES" --iters 50 --warmup 20 --out results/bench 2>&1 | quiet
}

# t1, t2 and t3 side by side on drop-sphere and on self-fold (cloth-cloth on
# for t3), BVH refit and ray tracing as their own stages.
# BENCH3_SCENES and BENCH3_TECHNIQUES narrow or widen it (a short call: one
# scene, the tile shapes beside them).
part_bench3() {
  for s in ${BENCH3_SCENES:-drop-sphere self-fold}; do
    step "bench ${BENCH3_TECHNIQUES:-t1,t2,t3} on $s"
    timeout ${BENCH3_TIMEOUT:-240} $B bench --scene $s --techniques ${BENCH3_TECHNIQUES:-t1,t2,t3} --sizes "$SIZES" --iters 50 --warmup 20 --error-max-side 128 --out results/bench3-$s 2>&1 | quiet
  done
}

# Small cloths: t1 and t2 against their whole-piece-in-one-workgroup ablations (t1-block: a 64-step batch in one dispatch; t2-block: in one launch), t2 also against its CUDA graphs;
# launch per batch (t2-block), on a body and without.
part_small() {
  for s in drop-sphere hang; do
    step "bench t1,t2,t2-block small on $s"
    timeout ${SMALL_TIMEOUT:-120} $B bench --scene $s --techniques t1,t1-block,t2,t2-block --sizes ${SMALL_SIZES:-32,48,64,128} --iters 200 --warmup 20 --out results/small-$s 2>&1 | quiet
  done
}

# The tile-resident step (issue 17): t1 and t2 against their tile shapes on
# drop-sphere with 4 velocity-modification passes and with none (the work
# Taichi's mass_spring_3d does per substep), the t1 tests first (they hold
# the tile step's agreement tests).
part_tiletests() {
  step "t1 and t2 tile-step agreement tests"
  run_test_binary t1 100 tile fused; test_counts t1 | tee -a "$log"
  run_test_binary t2 100 tile; test_counts t2 | tee -a "$log"
}

part_tile() {
  part_tiletests
  part_tilebench
}

# TILE_PASSES="4 0" by default.
part_tilebench() {
  for p in ${TILE_PASSES:-4 0}; do
    step "bench tile step, $p velocity-modification passes"
    timeout ${TILE_TIMEOUT:-150} $B bench --scene drop-sphere --techniques t1,t1-tile,t1-tile-8,t1-tile-8x2,t1-block,t2,t2-tile,t2-tile-1,t2-block --sizes "$SIZES" --iters 50 --warmup 20 --error-max-side 128 --velocity-passes $p --out results/tile-vm$p 2>&1 | quiet
  done
}

# The maps' hand-off on a moving body (maps every step), per map resolution:
# t2's map_handoff stage, copy (through the host) and shared (on the device; ordered by
# semaphores, and by host waits), beside t1, which has none.
part_handoff() {
  for r in ${HANDOFF_RES:-256 1024 2048}; do
    step "hand-off at ${r}x${r} maps (moving-body)"
    # --error-max-side 64: no 200-step comparison with the reference (at
    # 1024-pixel maps and up a copied step takes tens of ms).
    timeout ${HANDOFF_TIMEOUT:-120} $B bench --scene moving-body --techniques t1,t2,t2-copy,t2-shared-wait --sizes 128 --iters 20 --warmup 5 --error-max-side 64 --map-resolution $r --out results/handoff-$r 2>&1 | quiet
  done
}

# An earlier commit's binary (BASE=<commit> ./scripts/prepare-device.sh), when
# carried, benched on the same card in the same call: a before/after (the
# commit is named in docs/results/README.md with the run).
part_base() {
  [ -x .device/clothbench-base ] || return 0
  step "bench t1 of the base commit"
  # The same arguments as the bench above (a base from before commit dbd467a
  # timed batches of iters/10 steps: give it --iters 640 for 64-step batches).
  base_scene=drop-sphere
  [ -f .device/base-scenes/drop-sphere.toml ] && base_scene=.device/base-scenes/drop-sphere.toml
  timeout 60 .device/clothbench-base bench --scene "$base_scene" --techniques t1 --sizes "$SIZES" --iters 50 --warmup 20 --out results/bench-base 2>&1 | quiet
}

part_accuracy() {
  step "accuracy"
  timeout 200 $B accuracy --techniques ${ACCURACY_TECHNIQUES:-cpu,t1,t2,t3} --duration 0.3 --out results/accuracy 2>&1 | quiet -e '^accuracy '
}

# Issue 26's figures: the walking human (skinned on the device: shaders/gpu/skin.wgsl
# for t1/t2's maps, skin_body for t3's BVH) beside the same body standing, per
# step and per stage (maps = skinning + render; body_bvh = skinning + refit),
# at 64x64 and 256x256 cloths; the occlusion case on the real body per technique.
part_human() {
  step "human: walking against standing body, t1 t2 t3"
  sed '/^\[body.motion\]/,$d' scenes/human-walk.toml > results/human-stand.toml
  for s in human-walk results/human-stand.toml; do
    timeout ${HUMAN_TIMEOUT:-120} $B bench --scene $s --techniques ${HUMAN_TECHNIQUES:-t1,t2,t3} --sizes ${HUMAN_SIZES:-64,256} --iters 200 --warmup 20 --out results/$(basename $s .toml)-bench 2>&1 | quiet
  done
  step "human-occlusion and human-walk runs"
  for t in t1 t2 t3; do timeout 60 $B run human-occlusion --technique $t --json 2>&1 | quiet; done
  timeout 90 $B run human-walk --technique t3 --json 2>&1 | quiet
  timeout 90 $B truth-bench --scene human-walk --out results/truth-human 2>&1 | tee -a "$log"
}

# Issue 27's figures: the garments sewn from patterns on the real body, per
# technique: one run checked every 20 steps for the measures (seams closed,
# strain, penetration, misses; the judge runs on the host; run to rest and
# judged as GarmentCode judges a drape, the scene's steps the limit), one checked only
# at the end for the time per step; t1 and t2 are image space by definition
# (on dress-occlusion their maps hide the dress: expected to fail, reported).
part_garments() {
  for s in ${GARMENT_SCENES:-tshirt skirt-real dress-occlusion gc-skirt gc-shirt gc-dress}; do
    for t in ${GARMENT_TECHNIQUES:-t1 t2 t3}; do
      step "garment $s on $t: measures (checked every 20 steps)"
      timeout ${GARMENT_TIMEOUT:-90} $B run $s --technique $t --check-every 20 --until-rest --json > results/garment-$s-$t-measures.json 2> results/garment-$s-$t-measures.err
      tail -c 1500 results/garment-$s-$t-measures.json | tee -a "$log"; echo | tee -a "$log"; tail -3 results/garment-$s-$t-measures.err | tee -a "$log"
      step "garment $s on $t: time per step (checked at the end)"
      timeout ${GARMENT_TIMEOUT:-90} $B run $s --technique $t --check-every 100000 --json > results/garment-$s-$t-time.json 2> results/garment-$s-$t-time.err
      [ -s results/dress-$n-$t.json ] || { echo "$n $t: no summary ($(tail -1 results/dress-$n-$t.err); rc=124 is DRESS_TIMEOUT=${DRESS_TIMEOUT:-200} s)" | tee -a "$log"; continue; }
      python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); print(s["technique"], s["device"][:60], "ms/step median", s["ms_per_iteration"]["median"], "seams open", s["seams_open"], "strain", s["final_strain"])' results/garment-$s-$t-time.json 2>&1 | tee -a "$log"
    done
  done
}

# Issue 44: every shipped GarmentCode pattern dressed on GarmentCode's
# mean_all (`clothbench dress`, no per-garment key) on t3 (rays on the
# device), each to rest (up to 40 s simulated) or DRESS_TIMEOUT; its verdict
# line and the summary JSON in results/dress-PATTERN-TECH.json.
dress_one() {
  local f=$1 t=$2 n
  n=$(basename "$f" .json)
  # The sample's trousers (garmentcode-sample/apart/) go on the body with its legs apart.
  local body=${DRESS_BODY:-mean_all}
  case "$f" in */apart/*) body=${DRESS_BODY:-mean_all_apart} ;; esac
  timeout ${DRESS_TIMEOUT:-200} $B dress "$f" --technique $t --body $body --max-time ${DRESS_MAX_TIME:-8} ${DRESS_ARGS:-} --json --obj results/dress-$n-$t.obj > results/dress-$n-$t.json 2> results/dress-$n-$t.err
  echo "rc=$?" >> results/dress-$n-$t.err
  # Each job's summary goes out as it ends (appended under a lock, two jobs
  # may end at once): a call cut off by an outer timeout keeps the jobs that
  # finished, where step() tars results/ only when the next step begins.
  [ -n "${OUT:-}" ] && flock /tmp/clothbench-dress.lock tar rf "$OUT/dress-summaries.tar" -C results "dress-$n-$t.json" "dress-$n-$t.err"
  return 0
}
part_dress() {
  # DRESS_WITH_SAMPLE=1: the generated sample's 50 designs after the shipped
  # patterns (shipped first: a call cut off by its limit still has them).
  local patterns=${DRESS_PATTERNS:-scenes/garmentcode/*.json}
  [ "${DRESS_WITH_SAMPLE:-0}" = 1 ] && patterns="$patterns docs/results/garmentcode-sample/straight/*.json docs/results/garmentcode-sample/apart/*.json"
  for t in ${DRESS_TECHNIQUES:-t3}; do
    step "dress $(echo $patterns | wc -w) patterns on $t, ${DRESS_PARALLEL:-2} at once on the one GPU"
    # A pool, not waves: a job starts as soon as one ends. One or two at
    # once on one card: CUDA contexts time-share it (twelve t3 processes on
    # an H100 took 6-9 ms a step, two on an H200 0.84-1.0 ms).
    export -f dress_one; export B
    printf '%s\n' $patterns | xargs -P ${DRESS_PARALLEL:-2} -I{} bash -c 'dress_one "$1" "$2"' _ {} $t
    for f in $patterns; do
      n=$(basename "$f" .json)
      [ -s results/dress-$n-$t.json ] || { echo "$n $t: no summary ($(tail -1 results/dress-$n-$t.err); rc=124 is DRESS_TIMEOUT=${DRESS_TIMEOUT:-200} s)" | tee -a "$log"; continue; }
      python3 -c 'import json,sys; s=json.load(open(sys.argv[1])); d=s.get("drape") or {}; print(sys.argv[2], s["technique"], "rest", d.get("converged"), d.get("time_s"), "seams closed at", s.get("seams_closed_s"), "open", s["seams_open"], "strain", s["final_strain"], "inside", d.get("body_collisions"), "self-x", d.get("self_intersections"), "worst", s.get("worst_self_intersection"), "self-contact", s.get("self_contact"), "ms/step", s["ms_per_iteration"]["median"], "verdict", "dressed" if d.get("failed") is False else d.get("reasons"))' results/dress-$n-$t.json $n 2>&1 | tee -a "$log"
      tail -2 results/dress-$n-$t.err | tee -a "$log"
    done
  done
}

# Issue 49: which card each technique opens (--gpu 0, and --gpu past the
# last card exits 2 naming the cards); one job per card on the host is a
# sweep part of a multi-GPU kind.
part_cards() {
  step "cards: nvidia-smi, and the card each technique runs on"
  nvidia-smi --query-gpu=index,name,pci.bus_id,uuid --format=csv 2>&1 | tee -a "$log"
  for t in t1 t2 t3; do
    $B run drop-sphere --technique $t --steps 20 --gpu 0 --json 2>/dev/null | python3 -c 'import json,sys; s=json.load(sys.stdin); print(s["technique"], "card", s.get("card"), "|", s["device"])' 2>&1 | tee -a "$log"
  done
  $B run drop-sphere --technique t1 --steps 5 --gpu 99 2>&1 | tail -1 | tee -a "$log"; echo "exit ${PIPESTATUS[0]}" | tee -a "$log"
}

# Issue 49, item 2 (a kind with several GPUs): the shipped patterns dressed
# on t3 by the local executor, one job per card at a time, on one card and
# then on every card (CUDA_VISIBLE_DEVICES), nvidia-smi sampled every 0.5 s
# beside it; from each results.csv: jobs per hour, each card's jobs, and
# whether two jobs ever overlapped on one card.
part_multigpu() {
  local all cards vis smi
  all=$(nvidia-smi -L | grep -c '^GPU ')
  for cards in $(printf '%s\n' 1 "$all" | sort -un); do
    vis=$(seq -s, 0 $((cards - 1)))
    step "dress sweep on t3 on $cards card(s) (CUDA_VISIBLE_DEVICES=$vis), ${MULTI_TIMEOUT:-240}s"
    nvidia-smi --query-gpu=timestamp,index,utilization.gpu,memory.used --format=csv -lms 500 > results/smi-$cards.csv 2>&1 &
    smi=$!
    CUDA_VISIBLE_DEVICES=$vis timeout ${MULTI_TIMEOUT:-240} $B sweep sweeps/garmentcode-dress-t3.toml --out results/multi-$cards 2>&1 | tail -2 | tee -a "$log"
    kill $smi 2>/dev/null
    python3 -c '
import csv, sys, collections
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r.get("started_unix_s")]
if not rows: print("no rows"); sys.exit()
spans = [(r.get("card.pci_bus_id", "?"), float(r["started_unix_s"]), float(r["started_unix_s"]) + float(r["wall_s"])) for r in rows]
t0, t1 = min(s[1] for s in spans), max(s[2] for s in spans)
per = collections.Counter(s[0] for s in spans)
overlap = any(a[0] == b[0] and max(a[1], b[1]) < min(a[2], b[2]) - 1e-3 for i, a in enumerate(spans) for b in spans[i + 1:])
print(f"{sys.argv[2]} card(s): {len(rows)} jobs in {t1 - t0:.0f} s = {3600 * len(rows) / (t1 - t0):.0f} jobs/h; jobs per card {dict(per)}; two at once on a card: {overlap}")
' results/multi-$cards/results.csv $cards 2>&1 | tee -a "$log"
  done
}

# Issue 44's generated sample: 50 designs from GarmentCode's own generator
# (docs/results/garmentcode-sample) dressed on the host's cores (cpu, exact),
# SAMPLE_JOBS at once; each job's row is in results.csv as soon as it ends.
cpu_sweep() {
  local f=$1 limit=$2
  step "cpu sweep $f (${SAMPLE_JOBS:-16} jobs at once, ${limit}s)"
  timeout "$limit" $B sweep sweeps/$f.toml --out results/$f --jobs ${SAMPLE_JOBS:-16} 2>&1 | tail -3 | tee -a "$log"
  python3 -c 'import csv,sys; r=list(csv.DictReader(open(sys.argv[1]))); [print(x["pattern"], x.get("body",""), x.get("collision",""), "exit", x["exit_code"], "rest", x.get("drape.converged"), x.get("drape.time_s"), "closed", x.get("seams_closed_s"), "open", x.get("seams_open"), "strain", x.get("final_strain"), "inside", x.get("drape.body_collisions"), "self-x", x.get("drape.self_intersections"), x["error"][:90]) for x in r]; print(sum(1 for x in r if x.get("drape.failed") == "false"), "of", len(r), "dressed")' results/$f/results.csv 2>&1 | tee -a "$log"
}
# SAMPLE_SEWING=forces (or collapse) sews one way only; the trousers and the
# rest run at once, SAMPLE_JOBS_TROUSERS and SAMPLE_JOBS of the cores each.
sample_sweep() {
  local f=$1
  cp sweeps/$f.toml sweeps/.gpu-$f.toml
  [ -n "${SAMPLE_SEWING:-}" ] && sed -i "s/^values = \\[\"forces\", \"collapse\"\\]$/values = [\"$SAMPLE_SEWING\"]/" sweeps/.gpu-$f.toml
  # SAMPLE_PLACEMENT='"as-given", "clear-seam-lines"': forces only, a placement axis of those values.
  [ -n "${SAMPLE_PLACEMENT:-}" ] && sed -i "s/^values = \\[\"forces\", \"collapse\"\\]$/values = [\"forces\"]\\n\\n[[axis]]\\nfield = \"placement\"\\nvalues = [$SAMPLE_PLACEMENT]/" sweeps/.gpu-$f.toml
  # SAMPLE_MAX_TIME=S: each design waits S simulated seconds for rest instead of the file's.
  [ -n "${SAMPLE_MAX_TIME:-}" ] && sed -i "s/^max_time = .*$/max_time = $SAMPLE_MAX_TIME/" sweeps/.gpu-$f.toml
  # SAMPLE_JOB_TIMEOUT=S: a job past S seconds is cut off (its row says so).
  [ -n "${SAMPLE_JOB_TIMEOUT:-}" ] && sed -i "s/^command = \"dress\"$/command = \"dress\"\\ntimeout_s = $SAMPLE_JOB_TIMEOUT/" sweeps/.gpu-$f.toml
  echo .gpu-$f
}
part_sample() {
  local trousers rest
  trousers=$(sample_sweep garmentcode-sample-trousers) rest=$(sample_sweep garmentcode-sample)
  SAMPLE_JOBS=${SAMPLE_JOBS_TROUSERS:-3} cpu_sweep $trousers ${SAMPLE_TIMEOUT:-400} > results/sample-trousers.txt &
  SAMPLE_JOBS=${SAMPLE_JOBS:-13} cpu_sweep $rest ${SAMPLE_TIMEOUT:-400}
  wait
  cat results/sample-trousers.txt
}

# The shipped patterns rolled onto the body before sewing, junctions at
# 6 mm (issue 44): on mean_all (12 jobs) and four on the MakeHuman body, at once.
part_wrap() {
  sed 's/^values = \[0.006, 0.004\]$/values = [0.006]/' sweeps/garmentcode-wrap.toml > sweeps/.gpu-wrap.toml
  SAMPLE_JOBS=12 cpu_sweep .gpu-wrap ${WRAP_TIMEOUT:-540} > results/wrap.txt &
  SAMPLE_JOBS=4 cpu_sweep garmentcode-wrap-makehuman ${WRAP_TIMEOUT:-540}
  wait
  cat results/wrap.txt | tee -a "$log"
}

# The shipped patterns on mean_all and on the MakeHuman body (a_pose) by
# exact and rays, on the host's cores (issue 44's aims).
part_shipped() {
  sed 's/^field = "collision"$/field = "body"\nvalues = ["mean_all", "makehuman"]\n\n[[axis]]\nfield = "collision"/' sweeps/garmentcode-dress.toml | sed 's/^command = "dress"$/command = "dress"\nmax_time = 8.0/' > sweeps/.gpu-shipped.toml
  cpu_sweep .gpu-shipped ${SHIPPED_TIMEOUT:-500}
}

# The f64 reference at 2048x2048 alone outlasts the limit: the big case at 1024.
part_stability() {
  step "stability"
  timeout 200 $B stability --techniques ${STABILITY_TECHNIQUES:-t1,t2,t3} --big-side 1024 --big-steps 10 --out results/stability 2>&1 | quiet -e '^stability '
}

# A sweep on the card (issue 35): every technique on the occlusion case at
# three map resolutions, the local executor (CPU jobs beside one job a GPU).
part_sweep() {
  step "sweep: techniques x map resolutions on occlusion (local executor)"
  cat > results/gpu-sweep.toml <<'SWEEP'
scenes = ["occlusion"]
command = "run"
steps = 200

[[axis]]
field = "technique"
values = ["cpu", "t1", "t2", "t3"]

[[axis]]
field = "collision.map_resolution"
values = [128, 256, 512]
SWEEP
  timeout ${SWEEP_TIMEOUT:-240} $B sweep results/gpu-sweep.toml --out results/sweep 2>&1 | tail -3 | tee -a "$log"
  python3 -c 'import csv,sys; r=list(csv.DictReader(open(sys.argv[1]))); [print(x["technique"], x["collision.map_resolution"], "exit", x["exit_code"], "ms", x.get("ms_per_iteration.median",""), "misses/s", x.get("misses_per_s",""), x["error"][:80]) for x in r]' results/sweep/results.csv 2>&1 | tee -a "$log"
}

# The ground truth's scaling over the machine's cores (rayon), against one thread.
part_truth() {
  step "truth-bench"
  timeout 60 $B truth-bench --out results/truth 2>&1 | tee -a "$log"
}

step "machine"
(nvidia-smi --query-gpu=name,driver_version,memory.total,clocks.max.sm --format=csv 2>&1 || echo "no nvidia-smi"; nproc; uname -r; echo "VK_DRIVER_FILES=${VK_DRIVER_FILES:-unset}"; $B --version; [ -x .device/clothbench-base ] && echo "base: $(.device/clothbench-base --version)") | tee -a "$log"
# T0 and DEADLINE_S (seconds from the start): a part is skipped, said so,
# once less than MIN_PART_S is left, so the call ends inside its limit with
# what finished packed.
T0=$(date +%s)
for p in ${PARTS//,/ }; do
  left=$(( ${DEADLINE_S:-100000} - ($(date +%s) - T0) ))
  if [ "$left" -lt "${MIN_PART_S:-60}" ]; then echo "=== part $p NOT RUN: ${left}s left of DEADLINE_S=${DEADLINE_S:-}" | tee -a "$log"; continue; fi
  if declare -F "part_$p" >/dev/null; then "part_$p"; else echo "unknown part $p (parts: tests moving proximity cards multigpu sweep t2 jacobi tilejacobi t3 t3runs fig2 human tile tiletests tilebench run bench bench3 small handoff base accuracy stability truth garments dress sample shipped wrap)" | tee -a "$log"; fi
done
step "done"
tar czf "$OUT/results.tar.gz" results
ls -la "$OUT" | tee -a "$log"
