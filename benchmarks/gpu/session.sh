# The machine session of one GPU call, sourced by gpu_paper.sh (its table of phases): the wheels installed,
# the state a cold machine was carried unpacked, one deadline for the phases, then the state packed for
# the next call. Run in the repo root with the project's wheels in .whl/.
#   OUT      the folder that comes back (default /tmp/out): log.txt, state.tgz.part*, seq, jaxcache.tgz
#   BUDGET   seconds from the start (default 550); a phase gets what is left minus RESERVE (default 40),
#            which packing keeps
#   SITE     the folder the wheels of .whl/ are installed into (default /tmp/site; one holding .installed is
#            used as it is: an empty one with that marker runs on this machine's own packages)
# The wheels the package imports: mujoco, mujoco-mjx, brax, jaxopt, trimesh, glfw (`reproduce --quick` ran
# whole with flask, flask-cors, blinker, itsdangerous, websockets, pyopengl, tensorboardx and ml-collections
# made unimportable): the others may stay behind; benchmarks/gpu/slim_wheels.py drops them and what of
# MuJoCo the package does not use (39.1 -> 10.4 MB), leaving room for more packed state.
# State between calls: results/ stays on a warm machine; for a cold one, the call packs it into
# $OUT/state.tgz.part* (15 MiB pieces; `seq` numbers them): copy those and $OUT/seq into .gpustate/ here and
# carry .gpustate; the next call unpacks them when they are newer than the machine's own. What phase
# `paper` finished outlives both: unpack the parts and `lapsrl-mjx record <them>/results/paper
# docs/results/paper` keeps it (sweeps, variants and seed slices, no checkpoints).
# JAX's persistent compilation cache (/tmp/jaxcache) travels the same way, as $OUT/jaxcache.tgz (copy it
# into .gpustate/ too): a cold machine of the same card and image then loads the programs of the last
# call instead of compiling them. It is packed whole when that takes at most JAXCACHE_MIB (default 8) MiB,
# else only the programs this call compiled; neither when it would not fit beside the state.

session_begin() {  # install, unpack, and start the log and the deadline
  T0=$(date +%s)
  OUT=${OUT:-/tmp/out}; mkdir -p "$OUT" results/gpu
  exec > >(tee -a "$OUT/log.txt") 2>&1
  budget=${BUDGET:-550}; reserve=${RESERVE:-40}
  SITE=${SITE:-/tmp/site}
  if [ ! -f "$SITE/.installed" ]; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" \
      .whl/*.whl && touch "$SITE/.installed" || exit 1
  fi
  export PYTHONPATH=$SITE:$PWD MPLBACKEND=Agg PYTHONUNBUFFERED=1 JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
  touch /tmp/.call_start  # the cache's entries newer than this were compiled in this call
  if [ ! -d /tmp/jaxcache ] && [ -f .gpustate/jaxcache.tgz ]; then
    tar xzf .gpustate/jaxcache.tgz -C /tmp && echo "compilation cache unpacked: $(du -sh /tmp/jaxcache | cut -f1)"
  fi
  seq_here=$(cat results/gpu/seq 2>/dev/null || echo 0)
  seq_carried=$(cat .gpustate/seq 2>/dev/null || echo 0)
  if [ "$seq_carried" -gt "$seq_here" ]; then
    cat .gpustate/state.tgz.part* | tar xz && echo "state $seq_carried unpacked (machine had $seq_here)"
  else
    echo "state $seq_here on the machine (carried: $seq_carried)"
  fi
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
}

left() { echo $(( budget - ($(date +%s) - T0) - reserve )); }  # seconds a phase may still take
cap() { echo $(( $1 < $(left) + reserve ? $1 : $(left) + reserve )); }  # a fixed timeout, cut to the deadline
done_() { touch "results/gpu/done_$1"; echo "phase $1 done at $(( $(date +%s) - T0 )) s"; }
lap() { python3 -m lapsrl_mjx "$@"; }

session_phases() {  # run phase_NAME for each NAME given, in order: those with a marker are done, those
                    # that find 60 s or less left are not started; after_phase runs after each, if defined
  for phase in "$@"; do
    [ -f "results/gpu/done_$phase" ] && { echo "phase $phase: done earlier"; continue; }
    l=$(left); [ "$l" -gt 60 ] || { echo "phase $phase: not started ($l s left)"; continue; }
    declare -F "phase_$phase" > /dev/null || { echo "phase $phase: no such phase"; continue; }
    echo "phase $phase: start at $(( $(date +%s) - T0 )) s, $l s left"
    "phase_$phase"
    declare -F after_phase > /dev/null && after_phase
  done
}

session_end() {  # keep the newest checkpoint of each variant only, then pack results/ for a cold machine
  for d in results/paper/checkpoints/*/*/ results/cuda_ckpt/*/*/; do
    ls -d "$d"[0-9]* 2>/dev/null | sort -V | head -n -1 | xargs -r rm -rf
  done
  echo $(( seq_here > seq_carried ? seq_here + 1 : seq_carried + 1 )) > results/gpu/seq
  # TD3's checkpoint holds its replay buffer: too large to carry (such a run ends on a warm machine). A Reacher
  # LaPSRL checkpoint is 0.31 MB a chain (its data buffer 0.24, zeros where not yet filled) and travels
  tar cz --exclude=results/paper/checkpoints/reacher_td3 results | split -b 15M - "$OUT/state.tgz.part"
  cp results/gpu/seq "$OUT/seq"
  # the next call carries this beside the repo and its wheels (about 21 MB with slim_wheels.py's wheels, 49
  # with the full set) under a 64 MiB limit: room is what they leave, less 1 MiB
  local packed rest room cached what
  packed=$(cat "$OUT"/state.tgz.part* | wc -c)
  rest=$(du -sb --exclude=./results --exclude=./.gpustate --exclude=./.git . | cut -f1)
  room=$(( (63 << 20) - rest ))
  echo "state packed: $(( packed >> 10 )) KiB; room beside the repo and wheels ($(( rest >> 20 )) MiB): $(( room >> 20 )) MiB"
  [ "$packed" -gt "$room" ] && echo "WARNING: state packed to $(( packed >> 20 )) MiB: with the repo and wheels it does not fit the next call's carry"
  if [ -d /tmp/jaxcache ]; then  # the compilation cache, only where state and cache fit that room
    tar czf /tmp/jaxcache.tgz -C /tmp jaxcache; cached=$(wc -c < /tmp/jaxcache.tgz); what=whole
    if [ "$cached" -gt $(( ${JAXCACHE_MIB:-8} << 20 )) ]; then
      (cd /tmp && find jaxcache -type f -newer /tmp/.call_start | tar czf /tmp/jaxcache.tgz -T -)
      cached=$(wc -c < /tmp/jaxcache.tgz); what="this call's programs"
    fi
    if [ $(( packed + cached )) -le "$room" ]; then cp /tmp/jaxcache.tgz "$OUT/"
      echo "compilation cache packed ($what): $(( cached >> 10 )) KiB of $(du -sk /tmp/jaxcache | cut -f1) KiB"
    else echo "compilation cache not packed: $(( cached >> 10 )) KiB beside $(( packed >> 20 )) MiB of state"; fi
  fi
  ls -la "$OUT"; du -sh results; echo "total: $(( $(date +%s) - T0 )) s"
}
