"""Learning and evaluating: TD3 / DDPG / AHP-TD3, similarity-based replay, the one episode
loop with hooks (``rollout``), training runs, their folders and checkpoints, evaluation."""
