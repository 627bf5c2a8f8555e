"""A material so stiff for its body's size that the secondary motion is below 1e-6 of it
(a millimetre character with a flesh modulus meant for metres): the report warns, with
the size and a modulus that would show motion."""

import json
import re

import numpy as np

from pipeline.cli import main
from pipeline.demo.character import build_demo_character
from pipeline.output.report import report_path
from pipeline.physics.stiffness import stiffness_warning
from pipeline.demo.shot import demo_asset
from pipeline.usd.author import JointAnimation, write_skel_asset
from tests.conftest import write_shot


def test_the_warning_names_the_size_and_a_modulus_that_would_move():
    """Pass: a 1.3 mm body of E = 5 kPa at 24 fps that moved by 1e-9 of its size gets a
    warning naming 0.0013 m, 5e+03 Pa and a modulus 1e6 times smaller (the motion scales
    as 1/E there); the same body at 1 mm/frame of motion (1e-3) or a 1.3 m body gets
    none."""
    material = {"youngs_modulus": 5e3, "density": 1000.0}
    w = stiffness_warning([0.0, 1e-9, 5e-10], material, 1.3e-3, 1 / 24)
    assert w and "0.0013 m" in w and "5e+03 Pa" in w and "near 0.005 Pa" in w
    assert stiffness_warning([1e-3], material, 1.3e-3, 1 / 24) is None
    assert stiffness_warning([1e-9], material, 1.3, 1 / 24) is None
    assert stiffness_warning([1e-9], {"stretch_stiffness": 100.0}, 1.3e-3, 1 / 24) is None


def _tiny_demo(path, frames=8):
    """The demo character at metersPerUnit 0.002 of its own: about 1.3 mm across."""
    c = build_demo_character()
    return write_skel_asset(path, demo_asset(
        animation=JointAnimation(local_transforms=c.local_transforms[:frames],
                                 frames=list(range(1, frames + 1))),
        meters_per_unit=0.002 * c.meters_per_unit))


def test_a_millimetre_character_with_a_metre_material_is_warned_about(tmp_path):
    """Pass: ``secondary run`` of the demo character scaled to about 1.3 mm with E = 5 kPa
    exits 0 and its report warns that the material is too stiff for the body's size,
    naming its size (1.3 mm) and a modulus below 10 Pa; its largest secondary
    displacement is indeed below 1e-6."""
    prim = _tiny_demo(tmp_path / "anim.usdc")
    shot = write_shot(tmp_path / "shot.yaml", input="anim.usdc", output="out.usdc",
                      characters=[{"prim": prim, "material": {"youngs_modulus": 5.0e3},
                                   "sim_mesh": {"type": "voxel", "resolution": 4}}])
    assert main(["run", str(shot)]) == 0
    (ch,) = json.loads(report_path(tmp_path / "out.usdc").read_text())["characters"]
    assert max(ch["secondary_displacement"]) < 1e-6
    (w,) = [w for w in ch["warnings"] if "so stiff" in w]
    size = float(re.search(r"\(([0-9.e+-]+) m,", w).group(1))
    suggested = float(re.search(r"near ([0-9.e+-]+) Pa", w).group(1))
    assert 1e-3 < size < 2e-3 and suggested < 10.0
    assert np.isfinite(suggested)
