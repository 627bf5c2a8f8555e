# A UsdSkel character from a glTF sample: CesiumMan's 48-frame walk with soft flesh.
# `secondary run shots/cesium_walk.yaml` (needs ../shared/assets); writes an `over`
# layer that sublayers the input.
name: cesium_walk
input: ../../shared/assets/usd-wg/CesiumMan/CesiumMan.usdz
output: ../out/cesium_walk/cesium_walk_secondary.usdc
defaults:                      # every skinned mesh of the stage
  material: {model: neohookean, youngs_modulus: 2.0e4, poisson_ratio: 0.45, density: 1000}
  sim_mesh: {type: voxel, resolution: 18}
  damping: {mass: 1.0}
