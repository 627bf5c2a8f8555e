# The bundled demo: a soft blob with floppy ears hops and stops hard; its ears and
# belly follow through and overshoot. `secondary demo` builds demo_anim.usdc from code
# (pipeline/demo.py) the first time and runs this shot.
name: demo
input: demo_anim.usdc                 # generated, not committed
output: ../out/demo/demo_secondary.usdc
characters:
  - prim: /Demo/blob
    material: {model: arap, youngs_modulus: 2.0e4, poisson_ratio: 0.45, density: 1000}
    sim_mesh: {type: voxel, resolution: 14}
