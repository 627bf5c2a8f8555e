"""Running a shot: the dispatcher, the two runners, and the simulation step they share.

``run.py`` (``run_shot``: provenance, checkpoint and output pair around a runner),
``usd_shot.py`` (USD caches), ``reference_shot.py`` (reference scenes), ``simulate.py``
(``SimCharacter`` and the frame loop), ``initial_state.py`` (how the motion starts),
``context.py`` (``ShotRun``: what a run carries besides the config), ``check.py``
(``secondary check``: everything up to the solve).
"""
