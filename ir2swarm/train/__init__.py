"""Training the IR2 policy: environment, reward, rollouts (Ray), learners (BC, discrete SAC), checkpoints."""
