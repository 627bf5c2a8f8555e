"""The reference implementation's scenes (complementary-dynamics-cpp): ``scene.py`` reads a
scene's JSON and the files it names (``files.py``: ``.obj``, ``.tgf``, ``.dmat``; ``animation.py``: the handles' transforms).
"""
