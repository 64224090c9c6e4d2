#!/usr/bin/env bash
# GPU work as phases run in order under one deadline, each call continuing where the last stopped: the
# measurements that docs/performance.md quotes, and the reproduction's runs (`paper`, `reacher_slice`,
# `paper_report`). The machine session (wheels, carried state, deadline, packing) is session.sh's; this
# file is the table of phases, one function phase_NAME each, whose comment says what it measures or runs.
# Run in the repo root with the project's wheels in .whl/ (CleanRL's in .peerwhl/ and peers/cleanrl for the
# `cleanrl` phase), e.g. `PHASES=paper BUDGET=560 bash benchmarks/gpu/gpu_paper.sh`.
#   PHASES   space-separated, in order (default: DEFAULT_PHASES). A phase whose marker results/gpu/done_<phase>
#            exists is skipped; `paper` and `reacher_slice` resume from their checkpoints in results/paper/.
#   BUDGET, RESERVE, SITE, OUT, JAXCACHE_MIB: session.sh (which also says how the state travels).
#   CMDBUF=auto  after phase cmdbuf, the later phases run with XLA command buffers (+WHILE,+CONDITIONAL) when
#            those made 50 SARAH-LD chains at least 10% faster with the same checksum (the log says which)
#   PAPER_ONLY: phase paper; SLICE, SLICE_SET, CHAINS, SLICE_SECONDS: phase reacher_slice (their comments).
set -uo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/session.sh"
CB_FLAGS="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL"  # command buffers that hold loops too
DEFAULT_PHASES="cartpole_shared_m cmdbuf profile cmdbuf_cartpole unroll reacher_bench td3_speed cleanrl mlp_chain
  paper paper_report"

phase_cartpole_shared_m() {  # one epoch length for every seed (m = sqrt(capacity))
  timeout $(cap 150) python3 -m benchmarks.tools.bench sweeps/cartpole.toml --variant lapsrl_100n --seeds 1,50 --chunk 2 \
    --start 10 --repeats 2 --loop-seeds 1 --loop-repeats 1 --set epoch_length=sqrt_capacity \
    --out results/gpu/bench_cartpole_shared_m.json && done_ $phase
}
phase_unroll() {  # minibatch steps per iteration of the nested loop (sampler_settings.ACCELERATOR_UNROLL), in the
  # sweep's step: the hand-written minibatch difference, one buffer per chain, a block's draws at once
  timeout $(cap 200) python3 benchmarks/studies/mlp_chain.py --chains 1 25 50 --n 5000 --steps 2000 --grad-block 500 \
    --fused 0 --unroll 1 4 8 16 --repeats 2 --grad manual_difference --per-chain --draws block \
    --out results/gpu/mlp_chain_unroll.json | grep '^|' && done_ $phase
}
phase_cmdbuf() {  # XLA:GPU command buffers (CUDA graphs) that also hold while loops and conditionals: SARAH-LD on the
  # MLP with and without (each with unroll 1 and 8); the checksum column says whether the chains are the same
  timeout $(cap 120) python3 benchmarks/studies/mlp_chain.py --chains 1 50 --n 5000 --steps 3000 --grad-block 500 \
    --fused 0 --unroll 1 8 --repeats 2 --out results/gpu/mlp_chain_cmdbuf_off.json \
  && XLA_FLAGS="$CB_FLAGS" timeout $(cap 120) python3 benchmarks/studies/mlp_chain.py --chains 1 50 --n 5000 --steps 3000 \
    --grad-block 500 --fused 0 --unroll 1 8 --repeats 2 --out results/gpu/mlp_chain_cmdbuf_on.json \
    && done_ $phase
}
phase_cmdbuf_cartpole() {  # the Cartpole bench with those command buffers (phase cartpole_shared_m is the same without)
  XLA_FLAGS="$CB_FLAGS" timeout $(cap 150) python3 -m benchmarks.tools.bench \
    sweeps/cartpole.toml --variant lapsrl_100n --seeds 1,50 --chunk 2 --start 10 --repeats 2 --loop-seeds 1 \
    --loop-repeats 1 --set epoch_length=sqrt_capacity --out results/gpu/bench_cartpole_cmdbuf.json && done_ $phase
}
phase_cmdbuf_reacher() {  # the Reacher bench with those command buffers (phase reacher_bench is the same without)
  XLA_FLAGS="$CB_FLAGS" timeout $(cap 240) python3 -m benchmarks.tools.bench \
    sweeps/reacher.toml --variant learns_sqrt_branch_4n --seeds 1,50 --chunk 1 --start 1 --repeats 1 --loop-seeds 1 \
    --loop-repeats 1 --out results/gpu/bench_reacher_cmdbuf.json && done_ $phase
}
phase_profile() {  # the kernels of a SARAH-LD step on the MLP: device-busy against wall time per step, the top kernels
  timeout $(cap 150) python3 benchmarks/studies/kernel_profile.py --chains 1 50 --n 5000 --steps 1000 --top 15 \
    --out results/gpu/kernel_profile.json > results/gpu/kernel_profile.txt 2>&1
  grep -v "^[WEI]0000" results/gpu/kernel_profile.txt | tail -45; [ -s results/gpu/kernel_profile.json ] && done_ $phase
}
phase_chains_scaling() {  # 10 to 200 chains in the sweep's step (the hand-written minibatch difference, one buffer per
  # chain, a block's draws at once): what a seed slice costs, and three or four variants as one
  # program (150 and 200 chains at 50 seeds) against one of 50. Not in the default list
  timeout $(cap 240) python3 benchmarks/studies/mlp_chain.py --chains 10 25 50 100 150 200 --n 5000 --steps 2000 \
    --grad-block 500 --fused 0 --unroll 8 --repeats 2 --grad manual_difference --per-chain --draws block \
    --out results/gpu/mlp_chain_scaling.json | grep '^|' && done_ $phase
}
phase_precision() {  # the Reacher model's matrix products, XLA's default and TF32 tensor cores ("tf32") against float32
  # ("highest"): 50 seeds x 5 episodes of the variant that learns with each (PRECISIONS: which),
  # then compare_runs (the share of equal entries) and episode_table's paired differences per
  # episode (return, training NLL, model error); then the sweep's SARAH-LD loop at 25, 50 and
  # 200 chains with the three. Not in the default list
  for p in ${PRECISIONS:-default highest tf32}; do
    timeout $(cap 240) python3 -m lapsrl_mjx run sweeps/reacher.toml --variants learns_sqrt_branch_4n \
      --set episodes=5 --set chunk=5 --set model.precision=$p --quiet --no-checkpoints \
      --out "results/gpu/precision_$p" || break
  done
  m=reacher/learns_sqrt_branch_4n/metrics.npz
  rm -f results/gpu/precision_compare.txt  # the comparisons of every run present, written afresh
  for p in default tf32; do  # each against float32
    [ -d results/gpu/precision_$p ] && python3 -m benchmarks.tools.compare_runs results/gpu/precision_$p/reacher \
      results/gpu/precision_highest/reacher | tee -a results/gpu/precision_compare.txt \
    && python3 -m lapsrl_mjx.tools.episode_table results/gpu/precision_$p/$m --minus results/gpu/precision_highest/$m \
      --metrics return train_nll model_error --episodes 1 2 3 4 5 | tee -a results/gpu/precision_compare.txt
  done
  timeout $(cap 150) python3 benchmarks/studies/mlp_chain.py --n 5000 --steps 2000 --grad-block 500 --unroll 8 \
    --repeats 2 --fused 0 --chains 25 50 200 --grad manual_difference --per-chain --draws block \
    --precision default highest tf32 --out results/gpu/mlp_chain_precision_sweep.json | grep '^|'
  [ -s results/gpu/precision_compare.txt ] && done_ $phase
}
phase_prng() {  # the sampler's Gaussian noise: 50 SARAH-LD chains with JAX's default Threefry lowering, with its CUDA
  # kernel (jax_threefry_gpu_kernel_lowering: the same bits, so equal checksums) and with the RBG
  # implementation (other bits). Not in the default list
  for e in default JAX_THREEFRY_GPU_KERNEL_LOWERING=true JAX_DEFAULT_PRNG_IMPL=rbg; do
    f=results/gpu/mlp_chain_prng_$(case $e in default) echo default ;; *KERNEL*) echo kernel ;; *) echo rbg ;; esac).json
    env $([ $e = default ] || echo $e) timeout $(cap 100) python3 benchmarks/studies/mlp_chain.py --chains 50 --n 5000 \
      --steps 3000 --grad-block 500 --fused 0 --unroll 8 --repeats 2 --out "$f" > /dev/null || break
    python3 -c "import json, sys; r = json.load(open(sys.argv[1]))['rows'][0]
print(sys.argv[1], round(r['us_per_step'], 1), 'us/step, checksum', r['checksum'])" "$f"
  done
  [ "$(ls results/gpu/mlp_chain_prng_*.json | wc -l)" -eq 3 ] && done_ $phase
}
phase_step_stages() {  # a SARAH-LD step on the Reacher model in stages (not in the default list), 50 and 150 chains,
  # in order of what they decide: jax.grad against the Pallas kernel (samplers/pallas_sarah.py;
  # both with the kernel's noise, so equal checksums are the same chains) at the sweep's
  # precision, 4 and 16 Triton warps; one Reacher episode of the two paper variants as one
  # program (a tenth of the sampler's steps) with the XLA step and with the kernel; the MJX
  # Reacher env step of 50 and 2400 envs with XLA's defaults, command buffers that hold loops,
  # and Triton GEMMs; the kernel against jax.grad in float32; models/mlp_grad.py's
  # hand-written pair gradient (thin layers as GEMMs or
  # multiply-and-reduce); jax.grad's two gradients one after the other or as a pair
  st="--chains 50 150 --n 5000 --steps 2000 --grad-block 500 --unroll 8 --repeats 2"
  kernel() {  # jax.grad against the kernel, at one matrix precision
    timeout $(cap 150) python3 benchmarks/studies/mlp_chain.py $st --fused 0 --grad autodiff pallas --noise counter \
      --precision $1 --block 64 --warps 4 16 --out results/gpu/mlp_chain_stages_pallas_$1.json
  }
  kernel default  # the sweep's precision (TF32 where the card has it); float32 after the env step
  for k in xla pallas; do
    timeout $(cap 120) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant paper_alpha_10000n --seeds 50 \
      --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --group --set fixed_steps=15000 \
      --set max_steps=15000 --set sampler.kernel=$k --out results/gpu/bench_reacher_group_$k.json
  done
  for f in none cmdbuf triton; do
    flags=$(case $f in none) echo "" ;; cmdbuf) echo "$CB_FLAGS" ;; triton) echo "--xla_gpu_triton_gemm_any=true" ;; esac)
    XLA_FLAGS="$flags" timeout $(cap 60) python3 benchmarks/studies/reacher_speed.py --batch-sizes 50 2400 --steps 200 \
      --repeats 3 --no-mujoco --out "results/gpu/reacher_speed_$f.json" | tail -3
  done
  kernel highest
  timeout $(cap 110) python3 benchmarks/studies/mlp_chain.py $st --fused 0 --grad manual --precision highest default \
    --thin 0 16 --out results/gpu/mlp_chain_stages.json
  timeout $(cap 70) python3 benchmarks/studies/mlp_chain.py $st --fused 0 1 --grad autodiff --precision default \
    --out results/gpu/mlp_chain_stages_autodiff.json
  [ -s results/gpu/mlp_chain_stages_pallas_default.json ] && done_ $phase
}
phase_step_rest() {  # what phase step_stages left unmeasured (not in the default list), in order of what it decides:
  # jax.grad at 100 and 200 chains (the group's chains in a 25-seed slice and in all 50
  # seeds); one Reacher episode (a tenth of the sampler's steps) of a paper variant alone
  # against the sweep's four variants as one program; the
  # hand-written pair gradient at the sweep's precision, thin layers as GEMMs or
  # multiply-and-reduce; jax.grad's two gradients one after the other or as a pair
  st="--n 5000 --steps 2000 --grad-block 500 --unroll 8 --repeats 2"
  timeout $(cap 80) python3 benchmarks/studies/mlp_chain.py $st --chains 100 200 --fused 0 --grad autodiff \
    --precision default --out results/gpu/mlp_chain_100.json
  timeout $(cap 300) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant paper_alpha_10000n --seeds 50 \
    --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --group --set fixed_steps=15000 \
    --set max_steps=15000 --out results/gpu/bench_reacher_group.json
  timeout $(cap 90) python3 benchmarks/studies/mlp_chain.py $st --chains 50 --fused 0 --grad manual \
    --precision default --thin 0 16 --out results/gpu/mlp_chain_manual.json
  timeout $(cap 70) python3 benchmarks/studies/mlp_chain.py $st --chains 50 150 --fused 0 1 --grad autodiff \
    --precision default --out results/gpu/mlp_chain_pair.json
  [ -s results/gpu/bench_reacher_group.json ] && done_ $phase
}
phase_step_precision() {  # the wide layers' dot algorithm (models/mlp.PRECISIONS) in the sweep's step at 50 and 200
  # chains: XLA's default (TF32 on these cards) against three or one bfloat16 passes (phase
  # precision has float32 and TF32, and their effect on the chain). Not in the default list
  timeout $(cap 200) python3 benchmarks/studies/mlp_chain.py --n 5000 --steps 2000 --grad-block 500 --unroll 8 \
    --repeats 2 --fused 0 --chains 50 200 --grad manual_difference --per-chain --draws block \
    --precision default bf16_3x bf16 --out results/gpu/mlp_chain_precision_bf16.json | grep '^|' && done_ $phase
}
phase_step_draws() {  # the SARAH-LD loop of 50 and 200 chains (each chain its own buffer, as in the group's episode)
  # with the hand-written gradient (sampler.kernel "manual") and with the minibatch difference
  # formed inside its pass ("manual_difference"), XLA's default precision and TF32, an unrolled
  # block's draws step by step and at once before its steps (sampler.draws "block": the same
  # random numbers, fewer launches); then the four-variant episode (phase step_manual's bench)
  # with the fastest of those at 200 chains (mlp_chain.py --fastest-of). Not in the default list
  timeout $(cap 320) python3 benchmarks/studies/mlp_chain.py --n 5000 --steps 2000 --grad-block 500 --unroll 8 \
    --repeats 2 --fused 0 --chains 50 200 --grad manual manual_difference --precision default tf32 --per-chain \
    --draws step block --out results/gpu/mlp_chain_draws.json | grep '^|'
  sets=$(python3 benchmarks/studies/mlp_chain.py --fastest-of results/gpu/mlp_chain_draws.json --chains 200) \
    && echo "the fastest at 200 chains: $sets" \
    && timeout $(cap 200) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant paper_alpha_10000n --seeds 50 \
      --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --group --set fixed_steps=15000 \
      --set max_steps=15000 $sets --out results/gpu/bench_reacher_group_fastest.json | tail -4
  [ -s results/gpu/mlp_chain_draws.json ] && done_ $phase
}
phase_step_hlo() {  # the kernels of the sweep's SARAH-LD step (the difference in one pass, block draws, one buffer
  # per chain), 50 and 200 chains, with what each runs (kernel_profile.py --hlo). Not in the
  # default list
  timeout $(cap 200) python3 benchmarks/studies/kernel_profile.py --chains 50 200 --n 5000 --steps 1000 \
    --unroll 8 --grad manual_difference --draws block --per-chain --precision default --top 16 --hlo \
    --out results/gpu/kernel_profile_hlo.json > results/gpu/kernel_profile_hlo.txt 2>&1
  grep -v "^[WEI]0000" results/gpu/kernel_profile_hlo.txt | tail -60
  [ -s results/gpu/kernel_profile_hlo.json ] && done_ $phase
}
phase_chains_cmdbuf() {  # the sweep's SARAH-LD step (the difference in one pass, block draws, one buffer per chain) at
  # 1, 10, 25 and 50 chains, without and with command buffers that hold the loops (CB_FLAGS):
  # what a seed slice's step costs. Not in the default list
  st="--chains 1 10 25 50 --n 5000 --steps 2000 --grad-block 500 --unroll 8 --fused 0 --grad manual_difference \
    --draws block --per-chain --repeats 2"
  timeout $(cap 120) python3 benchmarks/studies/mlp_chain.py $st --out results/gpu/mlp_chain_slices.json | grep '^|'
  XLA_FLAGS="$CB_FLAGS" timeout $(cap 120) python3 benchmarks/studies/mlp_chain.py $st \
    --out results/gpu/mlp_chain_slices_cmdbuf.json | grep '^|'
  [ -s results/gpu/mlp_chain_slices_cmdbuf.json ] && done_ $phase
}
phase_reacher_seeds() {  # one Reacher episode (episode 2, a tenth of the sampler's steps) of learns_sqrt_branch_4n at
  # 10, 25 and 50 seeds with the sweep's settings: a seed slice's us a Langevin step, whose
  # 99 x 150,000 steps (tools.sampler_time) say which slice ends inside one machine's time.
  # Not in the default list
  timeout $(cap 300) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant learns_sqrt_branch_4n \
    --seeds 10,25,50 --chunk 1 --start 1 --repeats 1 --loop-seeds 0 --set fixed_steps=15000 \
    --set max_steps=15000 --out results/gpu/bench_reacher_seeds.json | tail -6
  [ -s results/gpu/bench_reacher_seeds.json ] && python3 -m benchmarks.tools.sampler_time \
    results/gpu/bench_reacher_seeds.json:seeds=10 results/gpu/bench_reacher_seeds.json:seeds=25 \
    results/gpu/bench_reacher_seeds.json:seeds=50
  # the same at 10 and 25 seeds with command buffers that hold the loops (CB_FLAGS): whether a slice's
  # step, nearer the kernels' latency floor than 50 chains, loses part of it with them
  XLA_FLAGS="$CB_FLAGS" timeout $(cap 180) python3 -m benchmarks.tools.bench sweeps/reacher.toml \
    --variant learns_sqrt_branch_4n --seeds 10,25 --chunk 1 --start 1 --repeats 1 --loop-seeds 0 \
    --set fixed_steps=15000 --set max_steps=15000 --out results/gpu/bench_reacher_seeds_cmdbuf.json | tail -4
  [ -s results/gpu/bench_reacher_seeds_cmdbuf.json ] && done_ $phase
}
phase_oracle_batch() {  # the Reacher oracle, 50 seeds: a chunk of one episode against a chunk of ten planned at once
  # (reacher_oracle.independent_episodes: 10 x 2,400 rollouts a planning step). Not in the
  # default list
  for c in 1 10; do
    timeout $(cap 200) python3 -m benchmarks.tools.bench sweeps/reacher_oracle.toml --seeds 50 --chunk $c --start 0 \
      --repeats 1 --loop-seeds 0 --set episodes=10 --out results/gpu/bench_oracle_chunk$c.json | tail -3
  done
  [ -s results/gpu/bench_oracle_chunk10.json ] && done_ $phase
}
phase_step_manual() {  # the sweep's group program now (one flat axis of seeds x variants) on a GPU, one episode (a
  # tenth of the sampler's steps) of the Reacher's four variants as one program against one
  # alone: with the hand-written gradient the sweep takes there (sampler.kernel "auto"), then
  # with jax.grad's (phase step_rest's bench ran jax.grad in the earlier two-axis group
  # program). Not in the default list
  # then the same programs' episode with one Langevin step: the planning and the env steps alone, whose
  # time the 15,000-step rows spread over a tenth of the sweep's steps
  for k in auto auto_1 xla; do
    timeout $(cap 270) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant paper_alpha_10000n --seeds 50 \
      --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --group \
      --set fixed_steps=$([ $k = auto_1 ] && echo 1 || echo 15000) --set max_steps=15000 \
      --set sampler.kernel=${k%_1} --out results/gpu/bench_reacher_group_$k.json | tail -4
  done
  [ -s results/gpu/bench_reacher_group_auto_1.json ] && done_ $phase
}
phase_step_profile() {  # the kernels of both programs of phase step_manual (benchmarks.tools.bench_profile, an episode
  # of 2,000 steps: the profiler's event buffer holds a short call whole), then the
  # SARAH-LD loop of 200 chains with the hand-written gradient, its buffer shared and one
  # per chain (mlp_chain.py --per-chain: batched loops and gathers, as in the group's
  # episode). Not in the default list
  timeout $(cap 240) python3 -m benchmarks.tools.bench_profile sweeps/reacher.toml --variant paper_alpha_10000n \
    --seeds 50 --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --group --set fixed_steps=2000 \
    --set max_steps=2000 --profile 12 --out results/gpu/bench_reacher_group_profile.json \
    > results/gpu/bench_reacher_group_profile.txt 2>&1
  grep -v "^[WEI]0000" results/gpu/bench_reacher_group_profile.txt | tail -40
  for layout in shared per_chain; do
    timeout $(cap 120) python3 benchmarks/studies/mlp_chain.py --chains 200 --n 5000 --steps 2000 --grad-block 500 \
      --unroll 8 --repeats 2 --fused 0 --grad manual --precision default $([ $layout = per_chain ] && echo --per-chain) \
      --out results/gpu/mlp_chain_$layout.json | tail -1
  done
  [ -s results/gpu/bench_reacher_group_profile.json ] && [ -s results/gpu/mlp_chain_per_chain.json ] && done_ $phase
}
phase_step_kernels() {  # the kernels of a 50- and a 200-chain SARAH-LD step with jax.grad, the hand-written gradient
  # and the Pallas kernel (its second design), at the sweep's precision. Not in the default list
  timeout $(cap 280) python3 benchmarks/studies/kernel_profile.py --chains 50 200 --n 5000 --steps 1000 --unroll 8 \
    --grad autodiff manual pallas --precision default --top 12 --out results/gpu/kernel_profile_manual.json \
    > results/gpu/kernel_profile_manual.txt 2>&1
  grep -v "^[WEI]0000" results/gpu/kernel_profile_manual.txt | tail -50
  [ -s results/gpu/kernel_profile_manual.json ] && done_ $phase
}
phase_env_profile() {  # the kernels of an MJX Reacher env step, 50 and 2400 envs: kernels per step and device-busy
  # time against wall time (not in the default list)
  timeout $(cap 150) python3 benchmarks/studies/reacher_speed.py --batch-sizes 50 2400 --steps 50 --repeats 2 \
    --profile --top 12 --no-mujoco --out results/gpu/reacher_profile.json > results/gpu/reacher_profile.txt 2>&1
  grep -v "^[WEI]0000" results/gpu/reacher_profile.txt | tail -40
  [ -s results/gpu/reacher_profile.json ] && done_ $phase
}
phase_env_layout() {  # MJX's dense mass matrix (batched Cholesky library calls) against its sparse one (element-wise
  # LDL), the same physics: env steps of 50 and 2400 envs, the sparse step's kernels at 50 envs,
  # and iCEM planning per env step for 50 seeds, the oracle's (not in the default list)
  timeout $(cap 150) python3 benchmarks/studies/reacher_speed.py --batch-sizes 50 2400 --steps 200 --repeats 3 \
    --jacobian dense sparse --no-mujoco --out results/gpu/reacher_layout.json > results/gpu/reacher_layout.txt 2>&1
  timeout $(cap 90) python3 benchmarks/studies/reacher_speed.py --batch-sizes 50 --steps 50 --repeats 1 --profile \
    --top 8 --jacobian sparse --no-mujoco --out results/gpu/reacher_profile_sparse.json >> results/gpu/reacher_layout.txt 2>&1
  for j in dense sparse; do
    timeout $(cap 150) python3 benchmarks/studies/icem_speed.py --seeds 50 --steps 5 --repeats 2 --jacobian $j \
      --out results/gpu/icem_$j.json >> results/gpu/reacher_layout.txt 2>&1
  done
  grep -v "^[WEI]0000" results/gpu/reacher_layout.txt | grep -v warp | tail -50
  [ -s results/gpu/icem_sparse.json ] && done_ $phase
}
phase_mlp_chain() {  # us per SARAH-LD step on the Reacher model, 1 and 50 chains, n = 500 and 5000
  timeout $(cap 200) python3 benchmarks/studies/mlp_chain.py --chains 1 50 --n 500 5000 --steps 3000 --grad-block 500 \
    --fused 0 1 --repeats 2 --out results/gpu/mlp_chain.json && done_ $phase
}
phase_cuda_tests() {  # the CUDA kernel's tests (benchmarks/tests: the steps and full-gradient kernels against their
  # contracts for three model sizes, the sampler and the sweep's agent with them), none skipped. Not in
  # the default list, nor are the other cuda_ phases (docs/performance.md, "The CUDA kernel")
  timeout $(cap 540) python3 -m pytest -q -o addopts="" -p no:cacheprovider benchmarks/tests/test_cuda_sarah.py \
    benchmarks/tests/test_reacher_cuda.py > results/gpu/cuda_tests.txt 2>&1
  local rc=$?; tail -n 15 results/gpu/cuda_tests.txt
  [ $rc -eq 0 ] && ! grep -q skipped results/gpu/cuda_tests.txt && done_ $phase
}
cuda_chain() {  # cuda_chain SECONDS ARGS...: mlp_chain.py with the sweep's settings, the kernel's steps and full
  # gradient, 50 and 200 chains, with command buffers; ARGS add the grad block, launch and build options
  local t=$1; shift
  XLA_FLAGS="$CB_FLAGS" timeout $(cap "$t") python3 benchmarks/studies/mlp_chain.py --n 5000 --steps 2000 \
    --unroll 8 --repeats 3 --fused 0 --draws block --per-chain --grad cuda --full-grad cuda --chains 50 200 "$@" \
    | grep '^|'
}
phase_cuda_ab() {  # a build of the steps kernel with the macro DEFINES (default SARAH_TILE2) against the build with
  # BASE (default SARAH_ONE_BLOCK: one block a chain at any count; BASE= the default build): the kernel alone (cuda_sarah_check.py --time 50 132 200 --profile 50: its errors against the contract,
  # us a step, the phases' cycles), the two builds alternated AB_ROUNDS times (default 2), a table of
  # them in results/gpu/cuda_ab.txt; then the chain with the sweep's settings and the kernel's full
  # gradient, each build (mlp_chain_ab_{base,var}.json), its launches AB_CHAIN (default the sampler's:
  # "--grad-block 500 --block 8"; "--grad-block 5000 --full-splits 5 --block 72": the fastest measured)
  local d=${DEFINES:-SARAH_TILE2} base=${BASE-SARAH_ONE_BLOCK} r b
  macros() { if [ $1 = var ]; then echo --define $d; elif [ -n "$base" ]; then echo --define $base; fi; }
  for r in $(seq 1 "${AB_ROUNDS:-2}"); do
    for b in base var; do
      timeout $(cap 150) python3 benchmarks/studies/cuda_sarah_check.py --time 50 132 200 --profile 50 \
        $(macros $b) --out results/gpu/cuda_ab_${b}_$r.json \
        > results/gpu/cuda_ab_${b}_$r.txt 2>&1 || { tail -n 5 results/gpu/cuda_ab_${b}_$r.txt; return; }
    done
  done
  python3 - "$d" <<'PY' | tee results/gpu/cuda_ab.txt
import glob, json, sys
print(f"| build, round | v rel. err (1, 8 steps) | move rel. err (1, 8) | us a step at 50, 132, 200 chains | cycles a step (50) |")
print("| --- | --- | --- | --- | --- |")
for f in sorted(glob.glob("results/gpu/cuda_ab_*_*.json")):
    j = json.load(open(f)); err = {r["steps"]: r for r in j["rows"]}
    name = "-D" + " -D".join(j["defines"]) if j["defines"] else "default"
    us = ", ".join(f"{t['us_per_step']:.1f}" for t in j["timing"])
    cyc = sum(j["profiles"][0]["cycles"].values())
    print(f"| {name}, {f.rsplit('_', 1)[1][:-5]} | {err[1]['v']:.1e}, {err[8]['v']:.1e} | "
          f"{err[1]['move']:.1e}, {err[8]['move']:.1e} | {us} | {cyc:.0f} |")
PY
  for b in base var; do
    cuda_chain 240 ${AB_CHAIN:---grad-block 500 --block 8} $(macros $b) \
      --out results/gpu/mlp_chain_ab_$b.json || return
  done
  done_ $phase
}
phase_cuda_full_splits() {  # the chain with the kernel's full gradient of the n = 5,000 rows as one block (--grad-block
  # 5000), a chain's rows in S parts, a thread block each, S each of FULL_SPLITS (default 1 5 10; S = 1 also
  # with the sampler's ten 500-row blocks, a launch each). At 200 chains a 500-row launch is 200 thread
  # blocks, two waves of the card's 132 for 1.5 of work (ten launches: 20 waves of 500 rows); 5 parts are
  # 1,000 blocks (8 waves of 1,000 rows), 10 parts 2,000 (16 of 500); at 50 chains 2 and 4 waves against
  # ten. Each part gets a copy of its chain's point (cuda_sarah.full_gradient's vmap over the parts)
  local s
  for s in ${FULL_SPLITS:-1 5 10}; do
    cuda_chain 200 --grad-block $([ "$s" = 1 ] && echo 500) 5000 --block 8 --full-splits "$s" \
      --out results/gpu/mlp_chain_splits_$s.json || return
  done
  done_ $phase
}
phase_cuda_block() {  # the chain with the steps kernel's launches of BLOCKS steps (default 8 24 72; the sampler's
  # epochs are 71 steps, so 72 is one launch an epoch), the kernel's full gradient, 50 and 200 chains
  cuda_chain 240 --grad-block 500 --block ${BLOCKS:-8 24 72} --out results/gpu/mlp_chain_block.json && done_ $phase
}
phase_cuda_diag() {  # DIAG_RANGE=A:B: seeds A..B-1 of DIAG_VARIANTS (default beyond_paper_fitted_std), DIAG_EPISODES
  # episodes (default 10), once for each of DIAGS (default "exact_tanh noise"): noise, the XLA steps with the
  # kernel's noise (reacher_cuda run --noise-only); exact_tanh, the kernel built with CUDA's tanhf for
  # tanh.approx.f32 (the sweep's launches otherwise); approx_tanh, the same build without it. Into
  # results/diag_D/reacher/*.seeds_A_B, resumed from results/diag_D_ckpt. A seed draws the same noise in
  # each and in the kernel's ranges: paired with them, they tell the noise's, tanh's and the rest of the
  # kernel's arithmetic's shares of a difference
  local r=${DIAG_RANGE:-} d a
  [ -n "$r" ] || { echo "phase $phase: DIAG_RANGE is not set"; return; }
  for d in ${DIAGS:-exact_tanh noise}; do
    case $d in
      noise) a="--noise-only" ;;
      exact_tanh) a="--full-gradient --full-splits 5 --block 72 --define SARAH_EXACT_TANH" ;;
      approx_tanh) a="--full-gradient --full-splits 5 --block 72" ;;
      *) echo "phase $phase: no diagnosis $d"; return ;;
    esac
    XLA_FLAGS=${XLA_FLAGS:-$CB_FLAGS} timeout $(cap 600) python3 -m benchmarks.studies.reacher_cuda run \
      sweeps/reacher.toml --seed-range "$r" --variants ${DIAG_VARIANTS:-beyond_paper_fitted_std} $a \
      --set episodes=${DIAG_EPISODES:-10} --out results/diag_$d --checkpoints results/diag_${d}_ckpt --resume \
      --time-limit "$(left)" --no-report --quiet > "results/gpu/cuda_diag_${d}_${r/:/_}.log" 2>&1
    echo "phase $phase, $d: exit $? at $(( $(date +%s) - T0 )) s"; tail -n 3 "results/gpu/cuda_diag_${d}_${r/:/_}.log"
  done
}
phase_cuda_range() {  # RANGE=A:B: seeds A..B-1 of the Reacher sweep's four variants with the minibatch steps and the
  # full gradients in the kernel (benchmarks.studies.reacher_cuda run --full-gradient), command buffers
  # as the record's runs, into results/cuda/reacher/*.seeds_A_B, resumed call after call from its
  # checkpoints (results/cuda_ckpt; packed with results/, the newest of each variant: 0.31 MB a chain at
  # most, so about 20 seeds' 80 chains fit one carry beside slim wheels). No marker: the next RANGE is
  # another range. CUDA_ARGS: more of reacher_cuda run's options (e.g. "--full-splits 5 --block 72"; seeds
  # 0-9 ran without: ten 500-row full-gradient launches, 8 steps a launch)
  [ -n "${RANGE:-}" ] || { echo "phase $phase: RANGE is not set"; return; }
  XLA_FLAGS=${XLA_FLAGS:-$CB_FLAGS} python3 -m benchmarks.studies.reacher_cuda run sweeps/reacher.toml \
    --seed-range "$RANGE" --out results/cuda --checkpoints results/cuda_ckpt --resume --time-limit "$l" \
    --no-report --quiet --full-gradient ${CUDA_ARGS:-} > "results/gpu/cuda_range_${RANGE/:/_}.log" 2>&1
  echo "phase $phase: exit $?"; tail -n 5 "results/gpu/cuda_range_${RANGE/:/_}.log"
  python3 -c "import sys; from pathlib import Path; from lapsrl_mjx import store
d = [f for f in sorted(Path('results/cuda/reacher').glob('*.seeds_' + sys.argv[1].replace(':', '_'))) if store.has_result(f)]
for f in d: s = store.read_summary(f); print(f.name, s['episodes_done'], 'episodes', round(s['wall_time_s']), 's')
sys.exit(not (len(d) == 4 and all(store.ran_all(store.read_summary(f)) for f in d)))" "$RANGE" \
    && echo "phase $phase: seeds $RANGE complete at $(( $(date +%s) - T0 )) s"
}
phase_reacher_bench() {  # one episode at n = 50: 1 vs 50 seeds
  timeout $(cap 240) python3 -m benchmarks.tools.bench sweeps/reacher.toml --variant learns_sqrt_branch_4n --seeds 1,50 \
    --chunk 1 --start 1 --repeats 1 --loop-seeds 1 --loop-repeats 1 --out results/gpu/bench_reacher.json \
    && done_ $phase
}
phase_reacher_slice() {  # SLICE="[SWEEP/]VARIANTS:A:B ..." (SWEEP default reacher): seeds A..B-1 of those variants,
  # into results/paper (a run of all 50 seeds outlasts a machine; `lapsrl-mjx record` keeps the finished
  # slices, and merges them once they cover the 50 seeds), for a variant longer than one machine's time
  # (README, "Reproduce Fig. 1"). VARIANTS may be several, comma-separated: one process runs them, as one program
  # where the sweep groups them (reacher: all four). SLICE_SET: --set overrides, the plan's `full` ones
  # (reacher_oracle: "episodes=100"), for every slice named. XLA_FLAGS set before the script reach its runs
  # (the record's first Reacher LaPSRL slice ran with XLA_FLAGS=--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL).
  # Several slices, separated by spaces, run side by side on the card, one process each with an equal share
  # of its memory; whether that beats one after another shows in the episode times of their logs
  # (results/gpu/slice_*.log) against a slice alone. SLICE=next: the first of the slices that
  # `python3 -m benchmarks.tools.slice_plan --next` plans for the Reacher sweep from the record
  # docs/results/paper, of at most CHAINS (default 25) chains; with SLICE_SECONDS=S also each within S
  # seconds of GPU time (`slice_plan --seconds S`, the H100 rows with command buffers): the value of a
  # session's first call, for every call of it. With results/paper/reacher on the machine (a carried state)
  # the plan reads it too (`slice_plan --state`): a slice a time limit stopped there is resumed first, then
  # the next. No marker: the next SLICE names other slices (a finished one returns at once). Not in the
  # default list
  [ -n "${SLICE:-}" ] || { echo "phase $phase: SLICE is not set"; return; }
  if [ "$SLICE" = next ]; then
    plan_args=()  # not `budget`: that is the call's deadline (left)
    [ -n "${SLICE_SECONDS:-}" ] && plan_args=(--rows docs/results/gpu/mlp_chain_slices_cmdbuf_h100.json \
      --seconds "$SLICE_SECONDS")
    [ -d results/paper/reacher ] && plan_args+=(--state results/paper)  # a slice stopped early: it first
    SLICE=$(python3 -m benchmarks.tools.slice_plan sweeps/reacher.toml docs/results/paper \
      --chains "${CHAINS:-25}" "${plan_args[@]}" --next) \
      || { echo "phase $phase: no slice planned (slice_plan failed)"; return; }
    [ -n "$SLICE" ] || { echo "phase $phase: every seed of the Reacher sweep is in the record"; return; }
    echo "phase $phase: SLICE=next is $SLICE"
  fi
  k=$(wc -w <<< "$SLICE"); pids=(); names=(); each=()
  for one in $SLICE; do
    spec=${one%%:*}; r=${one#*:}; sw=reacher; v=$spec
    case $spec in */*) sw=${spec%%/*}; v=${spec#*/} ;; esac
    for one_v in ${v//,/ }; do each+=("$sw:$one_v:$r"); done
    XLA_PYTHON_CLIENT_MEM_FRACTION=$(python3 -c "print(round(0.9 / $k, 3))") \
    lap run "sweeps/$sw.toml" --variants "$v" --seed-range "$r" --quiet --resume --no-report \
      $(for o in ${SLICE_SET:-}; do echo --set "$o"; done) --time-limit "$l" --out results/paper \
      --checkpoints results/paper/checkpoints > "results/gpu/slice_${sw}_${v//,/+}_${r/:/_}.log" 2>&1 &
    pids+=($!); names+=("$sw/$v:$r")
  done
  for i in "${!pids[@]}"; do wait "${pids[$i]}"; echo "slice ${names[$i]}: exit $?"; done
  tail -n 3 results/gpu/slice_*.log
  # each variant's slice folder holds all its episodes (lapsrl_mjx.store: the folder, and what that means)
  python3 -c "import sys; from pathlib import Path; from lapsrl_mjx import store
d = [Path('results/paper', sw, store.folder_name(v, (int(a), int(b)))) for sw, v, a, b in (s.split(':') for s in sys.argv[1:])]
sys.exit(not all(store.has_result(f) and store.ran_all(store.read_summary(f)) for f in d))" "${each[@]}" \
    && echo "phase $phase: every slice of SLICE complete at $(( $(date +%s) - T0 )) s"
}
phase_td3_speed() {
  timeout $(cap 200) python3 benchmarks/studies/rl_speed.py sweeps/reacher_td3.toml --seeds 1 50 --chunk 20 \
    --set learning_starts=0 --set buffer_size=100000 --out results/gpu/td3_speed.json && done_ $phase
}
phase_cleanrl() {
  python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/peersite .peerwhl/*.whl || return
  (cd peers/cleanrl && PYTHONPATH=/tmp/peersite:$SITE timeout $(cap 110) python3 td3_continuous_action.py \
    --env-id Reacher-v4 --seed 1 --total-timesteps 32000 > "$OLDPWD/results/gpu/cleanrl_td3.txt" 2>&1)
  tail -5 results/gpu/cleanrl_td3.txt; grep -q SPS results/gpu/cleanrl_td3.txt && done_ $phase
}
phase_paper() {  # the whole reproduction by its own command (README, "Reproduce Fig. 1"), resumed call after call:
  # results/paper/ and its checkpoints (results/paper/checkpoints/) continue where the last call stopped,
  # and the sweeps finished on earlier machines come from the committed record (`lapsrl-mjx record`).
  # PAPER_ONLY: the sweeps of `lapsrl-mjx reproduce --only` (default: all of sweeps/paper.toml)
  lap reproduce --resume --prune --time-limit "$l" --out results/paper --set cartpole:chunk=10 --no-report \
    ${PAPER_ONLY:+--only "$PAPER_ONLY"} $([ -f docs/results/paper/reproduce.json ] && echo --from docs/results/paper)
  [ $? -eq 0 ] && [ -z "${PAPER_ONLY:-}" ] && done_ $phase  # a subset done is not the phase done
}
phase_paper_report() {  # Fig. 1 and REPORT.md of results/paper, copied into $OUT
  lap report results/paper && cp results/paper/REPORT.md results/paper/paper_fig1.png "$OUT/" && done_ $phase
}

after_phase() {  # CMDBUF=auto: once phase cmdbuf is done, command buffers from here where they paid
  if [ "${CMDBUF:-}" = auto ] && [ -z "${XLA_FLAGS:-}" ] && [ -f results/gpu/done_cmdbuf ]; then
    python3 - <<'PY' && export XLA_FLAGS="$CB_FLAGS"
import json, sys
rows = [json.load(open(f"results/gpu/mlp_chain_cmdbuf_{s}.json"))["rows"] for s in ("off", "on")]
pick = lambda rs: next(r for r in rs if r["chains"] == 50 and r["unroll"] == 1)
off, on = pick(rows[0]), pick(rows[1])
ok = on["us_per_step"] < 0.9 * off["us_per_step"] and on["checksum"] == off["checksum"]
print(f"command buffers: {off['us_per_step']:.1f} -> {on['us_per_step']:.1f} us/step at 50 chains, "
      f"checksums {'equal' if on['checksum'] == off['checksum'] else 'differ'}: {'on' if ok else 'off'} from here")
sys.exit(0 if ok else 1)
PY
    CMDBUF=checked
  fi
}

session_begin
session_phases ${PHASES:-$DEFAULT_PHASES}
session_end
