"""The gait study (docs/gait.md): walking on level and rough ground with the 22-muscle legs.
`presets` (one-command training recipes), `evaluate` (long seeded rollouts and their gait
analysis), `report` (the per-policy and the study reports). The walking task's terms are
`tasks/recipes/gait.py`; generic gait maths is `analysis/gait.py`."""
