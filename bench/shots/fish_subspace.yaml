# The reference fish (6,142 vertices, 21,708 tets, 3,200 render vertices, ARAP) in the
# README's starting subspace, 16 modes and 100 clusters, all 180 frames: the fast path's
# benchmark of issue 17 (bench/fast_path.py; needs ../shared/assets).
name: fish_subspace
input: ../../../shared/assets/complementary-dynamics-cpp/fish/fish.json
output: ../../out/bench/fish_subspace.usdc
characters:
  - subspace: {type: skinning_eigenmodes, modes: 16, clusters: 100}
