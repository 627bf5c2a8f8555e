# The reference fish four times softer (E = 1.75e5, the stiffness of the published Fast
# CD runs), 180 frames: the hard frames of issue 18.
name: fish_soft
input: ../../../shared/assets/complementary-dynamics-cpp/fish/fish.json
output: ../../out/bench/fish_soft.usdc
frames: [0, 179]
defaults:
  material: {youngs_modulus: 1.75e5}
