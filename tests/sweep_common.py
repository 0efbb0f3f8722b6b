"""What the sweep and Slurm tests share: a small sweep and an environment without a batch system."""

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: the environment for launching sweeps: the project importable, no Slurm or PMI variables
#: (a test run inside a batch job must not trip the sweep's mis-launch check)
ENV = {k: v for k, v in os.environ.items() if not k.startswith(("SLURM_", "SBATCH_", "SRUN_", "PMI_"))}
ENV["PYTHONPATH"] = str(ROOT)

#: 12 points of a 40-particle droplet, milliseconds each; the impulse model (the sweep
#: machinery is what these tests check, and its points stay fast)
SMALL = """
[sweep]
name = "small"
base = "cluster-impact"
replicas = 2

[overrides]
"particles.count" = 40
"particles.sphere_radius" = 0.4
duration = 0.04
"contact.model" = "impulse"
"integrator.method" = "adaptive-phi"

[grid]
E = [0, 1000, 10000]
restitution = [0.8, {e0 = 0.5, e_min = 0.2, v_star = 10}]
"""
