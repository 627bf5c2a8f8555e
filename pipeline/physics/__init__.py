"""What a character's config makes for the solver: its material (maps, regions, dials),
its paint maps, the stiffness range for its size, the dropped-constraint-rows warning,
and its subspace (cache key, built or loaded, error budget).
"""
