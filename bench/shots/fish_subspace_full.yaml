# The reference fish in the README's starting subspace, 16 modes and 100 clusters, with
# the full mesh's 8 lowest constrained modes added to the basis (full_modes), all 180
# frames: issue 17's fast path with the basis that holds the low modes' energy
# (bench/fast_path.py; needs ../shared/assets).
name: fish_subspace_full
input: ../../../shared/assets/complementary-dynamics-cpp/fish/fish.json
output: ../../out/bench/fish_subspace_full.usdc
characters:
  - subspace: {type: skinning_eigenmodes, modes: 16, clusters: 100, full_modes: 8}
