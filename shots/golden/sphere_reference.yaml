# Golden shot: the reference implementation's sphere scene (needs ../shared/assets), with
# its conventions (normalised units, ARAP k = lambda, momentum leaking).
# Expected points: sphere_reference.npz (python shots/golden/make_golden.py).
name: sphere_reference
input: ../../../shared/assets/complementary-dynamics-cpp/sphere/sphere.json
output: out/sphere_reference.usdc
frames: [0, 12]
