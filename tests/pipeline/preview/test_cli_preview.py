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


@pytest.mark.parametrize("prim", ["/Test/Mesh",
                                  "/assets/characters/hero_fox_v012/geo/render/body_hi_skinGeoShape"])
@pytest.mark.parametrize("peak_at", [2, 14, 23])
def test_compare_plot_labels_stay_clear_of_the_legend_and_inside_the_axes(tmp_path, prim,
                                                                          peak_at):
    """Issue 16, defect 18: the peak's label is inside the axes and never under the
    legend, wherever the peak is and however long the prim path."""
    pytest.importorskip("matplotlib")
    from pipeline.compare.caches import CacheComparison
    from pipeline.compare.plot import deviation_figure

    frames = np.arange(1.0, 25.0)
    d = np.abs(np.sin(frames / 4.0)) * 0.01
    d[peak_at - 1] = 0.02
    res = CacheComparison("a.usdc", "b.usdc", frames, {prim: d}, {prim: 1.0}, {prim: 10})
    for tol in (None, 0.015):
        fig = deviation_figure(res, 1.0, tol)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        ax = fig.axes[0]
        axes_box = ax.get_window_extent(renderer)
        legend_box = fig.legend_box.get_window_extent(renderer)
        fig_box = fig.bbox
        (label,) = fig.peak_labels
        box = label.get_window_extent(renderer)
        assert axes_box.x0 <= box.x0 and box.x1 <= axes_box.x1, (box, axes_box)
        assert axes_box.y0 <= box.y0 and box.y1 <= axes_box.y1, (box, axes_box)
        assert not box.overlaps(legend_box)
        assert not legend_box.overlaps(axes_box)     # the legend covers no data
        assert fig_box.x0 <= legend_box.x0 and legend_box.x1 <= fig_box.x1
        assert legend_box.y0 >= fig_box.y0
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_preview_exaggerate_on_the_command_line(tmp_path, capsys):
    from tests.conftest import assert_refused, sha256

    base, layer = _caches(tmp_path)
    before = sha256(layer)
    out = tmp_path / "x5.png"
    assert main(["preview", str(layer), "--against", str(base), "--exaggerate", "5",
                 "--frames", "2:2", "--out", str(out), "-q"]) == 0
    assert out.is_file() and sha256(layer) == before
    assert_refused(capsys, ["preview", layer, "--exaggerate", "0", "--out", tmp_path / "y.png"],
                   names=["--exaggerate"], absent=[tmp_path / "y.png"], inputs=[layer])
