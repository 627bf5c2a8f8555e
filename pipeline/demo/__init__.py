"""``secondary demo``: the demo character built from code (``character.py``) and the shot
that writes and runs it (``shot.py``).
"""
