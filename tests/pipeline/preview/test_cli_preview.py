"""`secondary preview` and `secondary compare --plot` from the command line."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.cli import main  # noqa: E402
from tests.pipeline.preview.helpers import sphere, write_cache, write_layer  # noqa: E402


def _caches(tmp_path):
    X, F = sphere(2)
    frames = np.arange(1, 5, dtype=float)
    base = write_cache(tmp_path / "anim.usdc", X, F, frames)
    Q = np.repeat(X[None], 4, axis=0)
    Q[:, X[:, 1] > 0.5] += np.array([0.0, 0.2, 0.0])
    layer = write_layer(tmp_path / "secondary.usdc", base, "/Test/Mesh", Q, frames)
    return base, layer


def test_preview_writes_a_gif_side_by_side_with_heat(tmp_path, capsys):
    base, layer = _caches(tmp_path)
    out = tmp_path / "p.gif"
    rc = main(["preview", str(layer), "--against", str(base), "--heat", "--out", str(out),
               "--size", "128x64", "--frames", "2:3", "-q"])
    assert rc == 0
    assert f"wrote {out}: 2 frames, 128x64" in capsys.readouterr().out
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (128, 64) and im.n_frames == 2


def test_preview_default_output_is_an_mp4_beside_the_cache(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    _, layer = _caches(tmp_path)
    assert main(["preview", str(layer), "--size", "64x64", "--turntable", "-q"]) == 0
    assert (tmp_path / "secondary.preview.mp4").stat().st_size > 0


@pytest.mark.parametrize("args, message", [
    (["missing.usd"], "missing.usd: file not found"),
    (["{base}", "--heat"], "anim.usdc: is not an augmented layer"),
    (["{layer}", "--against", "nope.usdc"], "nope.usdc: file not found"),
    (["{layer}", "--out", "p.avi"], "p.avi: unsupported preview format"),
    (["{layer}", "--frames", "10:20"], "no frames in 10:20"),
])
def test_bad_input_exits_2_naming_the_file(tmp_path, capsys, args, message):
    base, layer = _caches(tmp_path)
    argv = ["preview"] + [a.format(base=base, layer=layer) for a in args]
    argv = [str(tmp_path / a) if a.endswith((".usd", ".usdc", ".avi")) and "/" not in a
            else a for a in argv]
    assert main(argv + ["-q"]) == 2
    assert message in capsys.readouterr().err


def test_bad_options_are_usage_errors(tmp_path):
    _, layer = _caches(tmp_path)
    for bad in (["--turntable", "--follow"], ["--size", "10x10"], ["--size", "big"]):
        with pytest.raises(SystemExit) as e:
            main(["preview", str(layer), *bad])
        assert e.value.code == 2


def test_missing_extra_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    import pipeline.preview.deps as deps

    real = deps.importlib.import_module

    def no_numba(name, *a):
        if name == "numba":
            raise ImportError("No module named 'numba'")
        return real(name, *a)

    monkeypatch.setattr(deps.importlib, "import_module", no_numba)
    _, layer = _caches(tmp_path)
    assert main(["preview", str(layer), "--out", str(tmp_path / "p.gif"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "numba" in err and "pip install 'secondary[preview]'" in err


def test_compare_plot(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    base, layer = _caches(tmp_path)
    png = tmp_path / "dev.png"
    assert main(["compare", str(layer), str(base), "--plot", str(png), "--tol", "0.5"]) == 0
    assert f"wrote {png}" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    # above the tolerance: the plot is still written, the exit code says it failed
    assert main(["compare", str(layer), str(base), "--plot", str(png), "--tol", "0.01"]) == 1
    assert main(["compare", str(layer), str(base), "--plot", str(tmp_path / "x.jpg")]) == 2
