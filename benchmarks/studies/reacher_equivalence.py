"""A short Reacher LaPSRL run (3 seeds x 4 episodes of 12 steps, a 2x16 network, 200 SARAH-LD steps), its
metrics saved: run it on two trees and compare the files to check that a refactor keeps the chain.

    PYTHONPATH=<tree> python3 benchmarks/studies/reacher_equivalence.py OUT.npz [FIXED_STEPS]
"""

import sys

import numpy as np

from lapsrl_mjx import runner
from lapsrl_mjx.experiments import reacher
from lapsrl_mjx.settings import build

out = sys.argv[1]
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 200
over = dict(episodes=4, episode_length=12, horizon=6, iterations=3, population=16, elites=4, hidden=16)
cfg = build(reacher.Config, **over, fixed_steps=steps, max_steps=200, step_size=1e-3)
res = runner.run_variant(reacher.EXPERIMENT, cfg, seeds=3, base_seed=5, episodes=4, chunk=4, ckpt_dir=None)
np.savez(out, **res.metrics)
print({k: float(np.asarray(res.metrics[k]).mean()) for k in ("return", "train_nll", "model_error")})
