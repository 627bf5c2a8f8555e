# CesiumMan's walk (UsdSkel, 19 joints, 3,273 render vertices, 48 frames) on a voxel sim
# mesh of resolution 18, arap, in the 16-mode / 100-cluster subspace with 8 full modes
# (full_modes): bench/fast_path.py beside cesium_subspace.yaml (needs ../shared/assets).
name: cesium_subspace_full
input: ../../../shared/assets/usd-wg/CesiumMan/CesiumMan.usdz
output: ../../out/bench/cesium_subspace_full.usdc
defaults:
  material: {model: arap, youngs_modulus: 2.0e4, poisson_ratio: 0.45, density: 1000}
  sim_mesh: {type: voxel, resolution: 18}
  damping: {mass: 1.0}
  subspace: {type: skinning_eigenmodes, modes: 16, clusters: 100, full_modes: 8}
