#!/usr/bin/env bash
# Time one Stable-Baselines3 SAC gradient step with pegrl's shapes (observation 24, action 9,
# actor 64-64, twin critics 300-400, batch 256, Adam, automatic entropy coefficient) on one
# thread, for the side-by-side figure of docs/performance.md. Run `pegrl bench` in the same
# sitting. SB3 and PyTorch go into a throwaway venv (several GB), never into pegrl's build.
#
#   scripts/bench-sb3.sh [STEPS]         # default 300 timed steps
#   SB3_VENV=/path/to/venv scripts/bench-sb3.sh   # reuse a venv
set -euo pipefail
steps="${1:-300}"
venv="${SB3_VENV:-${TMPDIR:-/tmp}/pegrl-sb3-venv}"
if [[ ! -x "$venv/bin/python" ]] || ! "$venv/bin/python" -c "import stable_baselines3, torch" 2>/dev/null; then
  echo "bench-sb3: installing stable-baselines3 2.x and torch into $venv" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "stable-baselines3==2.*" torch
fi
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$venv/bin/python" - "$steps" <<'EOF'
import statistics, sys, time
import numpy as np, torch, gymnasium as gym
import stable_baselines3
from stable_baselines3 import SAC

torch.set_num_threads(1)
steps = int(sys.argv[1])

class Shapes(gym.Env):
    """Only the shapes matter: the timed part is `SAC.train`, not the environment."""
    observation_space = gym.spaces.Box(-1.0, 1.0, (24,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (9,), np.float32)
    def reset(self, seed=None, options=None):
        return self.observation_space.sample(), {}
    def step(self, action):
        return self.observation_space.sample(), -1.0, False, False, {}

model = SAC("MlpPolicy", Shapes(), batch_size=256, buffer_size=20_000, learning_starts=0,
            policy_kwargs=dict(net_arch=dict(pi=[64, 64], qf=[300, 400])), device="cpu", seed=0)
rng = np.random.default_rng(0)
for _ in range(10_000):  # random transitions, as `pegrl bench` samples
    o, o2 = rng.uniform(-1, 1, (1, 24)), rng.uniform(-1, 1, (1, 24))
    a = rng.uniform(-1, 1, (1, 9))
    model.replay_buffer.add(o, o2, a, np.array([-0.5]), np.array([False]), [{}])
model._setup_learn(total_timesteps=1)
for _ in range(20):
    model.train(gradient_steps=1, batch_size=256)
times = []
for _ in range(steps):
    t = time.perf_counter()
    model.train(gradient_steps=1, batch_size=256)
    times.append(time.perf_counter() - t)
print(f"SB3 {stable_baselines3.__version__} / torch {torch.__version__}, 1 thread: SAC gradient step "
      f"(batch 256, actor 64-64, critics 300-400, obs 24, act 9) median "
      f"{1e3 * statistics.median(times):.2f} ms over {steps} steps")
EOF
