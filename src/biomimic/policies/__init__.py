"""Trained policies shipped with the package, each a minimal run folder (config.json and
checkpoints/latest.pt without optimizer state), so every run command takes one by name.
Package data only: `biomimic.runs` finds, resolves and exports them."""
