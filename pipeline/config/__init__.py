"""Shot and batch configs: YAML read as bounded data into validated, frozen dataclasses.

``shot.py`` (the shot config: ``load_shot``, ``ShotConfig`` and its parts), ``reader.py`` (one
mapping read with typed values and unknown keys answered with the nearest valid one),
``material.py`` (the ``material`` and ``regions`` keys), ``yamlload.py`` (the one guarded YAML
loader). The shot config's public names are re-exported here.
"""

from .shot import (DEFAULT_MATERIAL, LINEAR_SOLVERS, MODELS, TET_MODELS, CharacterConfig,
                   HandleConfig, MaterialConfig, RegionConfig, ShotConfig, SimMeshConfig,
                   SolverConfig, SubspaceConfig, load_shot, shot_from_dict)

__all__ = ["ShotConfig", "CharacterConfig", "MaterialConfig", "SimMeshConfig", "SolverConfig",
           "SubspaceConfig", "HandleConfig", "RegionConfig", "load_shot", "shot_from_dict",
           "MODELS", "TET_MODELS", "LINEAR_SOLVERS", "DEFAULT_MATERIAL"]
