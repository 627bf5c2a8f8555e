# A reference scene of the Complementary Dynamics release, through the same code path as
# a USD shot: `secondary run shots/elephant_reference.yaml` (needs ../shared/assets).
# The scene's own tets, bones, weights, animation and material (ARAP, E = 3e5, nu = 0.4)
# with the reference implementation's conventions (normalised units, leaking on).
name: elephant_reference
input: ../../shared/assets/complementary-dynamics-cpp/elephant/elephant.json
output: ../out/elephant/elephant_secondary.usdc
frames: [0, 59]
