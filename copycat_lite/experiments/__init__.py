"""Experiments: world specs, the one runner, its executors, the analyses and the reports.

* :mod:`.worlds` - a :class:`~.worlds.World` per world (toy, each MuJoCo-Image task): make
  the env, its demonstrations, its expert's action, its methods and extra metrics;
* :mod:`.runner` - ONE runner: a grid of (world, method, seed), skip-recorded, checkpoints
  and resume, SIGTERM, variants, DAgger;
* :mod:`.executors` - where runs execute (local processes);
* :mod:`.analyses` - the intervention, probe and attention records of trained models;
* :mod:`.reports` - Table 3, Table 4, verdicts and variant tables, read from records.
"""
