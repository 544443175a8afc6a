"""The pipe-physics probe: what a pipe's echo tells a radar, by frequency, soil and fill.

Canonical 2-D scenes (:mod:`.scene`), their apex echoes and the measures taken on them
(:mod:`.echo`), physical features and the separability ceiling (:mod:`.separability`).
``benchmarks/pipe_physics.py`` runs it; docs/design.md section 4 and docs/experiments.md
hold what it decided.
"""
