# The reference fish (complementary-dynamics-cpp: 6,142 vertices, 21,708 tets, ARAP,
# E = 7e5) through the shot path, frames 1-12: the full-solve benchmark of issue 18
# (bench/side_by_side.py, bench/full_solve_profile.py; needs ../shared/assets).
name: fish
input: ../../../shared/assets/complementary-dynamics-cpp/fish/fish.json
output: ../../out/bench/fish.usdc
frames: [1, 12]
