"""The soft snake environment: physics + CPG plumbing (snake_env), task rules (task), APF reward (reward)."""
