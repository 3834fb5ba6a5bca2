"""Studies: each research question's presets, evaluation and report in one package, on top of
the general layers (tasks, learner, analysis)."""
