"""Preview jobs: a contact sheet (first, middle and last frames) after each shot, as a
job that depends on its shot; a shot that fails gets none, and a skipped shot gets one
only when its sheet is missing."""

from __future__ import annotations

import pytest

pytest.importorskip("numba")
pytest.importorskip("PIL")

from pipeline.batch import run_batch  # noqa: E402
from pipeline.batch.plan import contact_sheet_path  # noqa: E402

from .helpers import demo_cache, shot_data, write_yaml  # noqa: E402


@pytest.mark.parametrize("backend", ["local", pytest.param("dask", marks=pytest.mark.slow)])
def test_a_contact_sheet_after_each_shot(tmp_path, backend):
    from PIL import Image

    cache = demo_cache(tmp_path)
    write_yaml(tmp_path / "a.yaml", shot_data(cache, "out/a.usdc", frames=(1, 3)))
    write_yaml(tmp_path / "bad.yaml", shot_data(cache, "out/bad.usdc") | {"frames": [9, 1]})
    batch = write_yaml(tmp_path / "b.yaml", {"shots": ["a.yaml", "bad.yaml"], "preview": True})
    o = run_batch(batch, backend=backend, quiet=True)
    a, bad = o.summary["shots"]
    assert a["status"] == "ok" and a["preview_status"] == "ok", a
    sheet = contact_sheet_path(tmp_path / "out" / "a.usdc")
    assert a["preview"] == str(sheet)
    w, h = Image.open(sheet).size
    assert h == 384 and w == 3 * 384 + 2 * 4          # first, middle, last
    assert bad["status"] == "failed" and not bad.get("preview")
    assert bad["preview_status"] == "skipped" and "did not run" in bad["preview_message"]

    again = run_batch(batch, backend=backend, quiet=True)
    skipped = again.summary["shots"][0]
    assert skipped["status"] == "skipped"
    # its sheet is current: not made again, and the row says so with the keys of the others
    assert skipped["preview_status"] == "skipped" and skipped["preview"] == str(sheet)
    assert "up to date" in skipped["preview_message"]
    assert set(skipped) == set(a) == set(again.summary["shots"][1])
    sheet.unlink()
    third = run_batch(batch, backend=backend, quiet=True)
    assert third.summary["shots"][0]["preview_status"] == "ok" and sheet.is_file()
