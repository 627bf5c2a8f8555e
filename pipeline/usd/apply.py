"""Applying an augmented layer to a stage so that its opinions win over the stage's own.

An `augmented_layer` holds ``over`` specs and no sublayer; on its own it shows nothing.
Two ways to put it over a stage (``docs/api.md``):

- `apply_in_session`: the strongest sublayer of the stage's session layer. The stage
  itself changes (its session layer gains a sublayer path); its root layer stack does
  not. The session layer is stronger than the root layer, and so is every sublayer of
  it, so the layer's points win over whatever the root layer stack authors.
- `stage_over`: a new stage whose new, anonymous root layer sublayers the augmented
  layer first (strongest) and the original root layer after it. The original stage is
  not touched.
- `apply_to_edit_target`: the layer's opinions authored through the stage's edit
  target (a Houdini LOP's active layer, a Maya layer chosen in the Layer Editor), where
  they replace the target layer's own opinions on the same properties. They win when
  the edit target is the strongest layer that speaks about those meshes.

Time: a sublayer whose ``timeCodesPerSecond`` differs from the layer that sublayers it
is rescaled by USD. The augmented layer carries the stage's rate, and `stage_over` gives
its new root layer the original's rate (and range, units, up axis and default prim): a
bare new root layer would be at 24 time codes per second and shift a 60 fps input's
samples.
"""

from __future__ import annotations

from pxr import Sdf, Usd, UsdGeom

__all__ = ["apply_in_session", "apply_to_edit_target", "stage_over"]


def apply_in_session(stage: Usd.Stage, layer: Sdf.Layer) -> Sdf.Layer:
    """Insert `layer` as the strongest sublayer of `stage`'s session layer.

    Keep a Python reference to `layer` for as long as the stage shows it: an anonymous
    layer lives only while something holds it, and the session layer names it by its
    identifier alone. Undo with ``stage.GetSessionLayer().subLayerPaths.remove(
    layer.identifier)``. Returns `layer`.

    The session layer's own opinions (if it authors points on the same meshes) stay
    stronger than the layer's.
    """
    paths = stage.GetSessionLayer().subLayerPaths
    if layer.identifier in paths:
        paths.remove(layer.identifier)
    paths.insert(0, layer.identifier)
    return layer


def stage_over(stage: Usd.Stage, layer: Sdf.Layer) -> Usd.Stage:
    """A new stage: `layer` over `stage`'s root layer, under a new anonymous root layer.

    The new root layer sublayers ``[layer, stage's root layer]`` and copies the root
    layer's time range, ``timeCodesPerSecond``, ``framesPerSecond``, ``metersPerUnit``,
    ``upAxis`` and ``defaultPrim``. `stage`'s session layer is not carried over (the new
    stage has its own). The new stage holds both layers for as long as it lives.
    """
    src = stage.GetRootLayer()
    root = Sdf.Layer.CreateAnonymous("secondary_over.usda")
    for name in ("startTimeCode", "endTimeCode", "timeCodesPerSecond", "framesPerSecond"):
        if src.pseudoRoot.HasInfo(name):
            root.pseudoRoot.SetInfo(name, src.pseudoRoot.GetInfo(name))
    if not src.pseudoRoot.HasInfo("timeCodesPerSecond"):
        # the stage's own rate (a session layer's, or the fallback) is what the
        # augmented layer records: keep the two equal
        root.timeCodesPerSecond = float(stage.GetTimeCodesPerSecond())
    root.pseudoRoot.SetInfo(UsdGeom.Tokens.metersPerUnit,
                            float(UsdGeom.GetStageMetersPerUnit(stage)))
    root.pseudoRoot.SetInfo(UsdGeom.Tokens.upAxis, str(UsdGeom.GetStageUpAxis(stage)))
    if src.HasDefaultPrim():
        root.defaultPrim = src.defaultPrim
    root.subLayerPaths.append(layer.identifier)
    root.subLayerPaths.append(src.identifier)
    return Usd.Stage.Open(root)


def apply_to_edit_target(stage: Usd.Stage, layer: Sdf.Layer) -> int:
    """Author every property of `layer` on `stage` through its current edit target.

    For each attribute the layer holds, the edit target's own opinion (default and time
    samples) is cleared, then the layer's time samples are set (mapped to the target
    layer's time by the edit target, as any ``Usd.Attribute.Set``) and a blocked
    default is blocked; a relationship gets the layer's explicit targets (an empty list
    binds a mesh to no skeleton). Prims the stage lacks get an ``over``. Returns the
    number of properties authored.
    """
    count = 0
    for path in _prim_paths(layer):
        spec = layer.GetPrimAtPath(path)
        prim = stage.GetPrimAtPath(path) or stage.OverridePrim(path)
        for prop in spec.properties:
            if isinstance(prop, Sdf.AttributeSpec):
                attr = prim.GetAttribute(prop.name) or prim.CreateAttribute(
                    prop.name, prop.typeName, custom=prop.custom)
                attr.Clear()
                if isinstance(prop.default, Sdf.ValueBlock):
                    attr.Block()
                for t in layer.ListTimeSamplesForPath(prop.path):
                    attr.Set(layer.QueryTimeSample(prop.path, t), Usd.TimeCode(t))
            else:
                rel = prim.GetRelationship(prop.name) or prim.CreateRelationship(
                    prop.name, custom=prop.custom)
                rel.SetTargets(list(prop.targetPathList.explicitItems))
            count += 1
    return count


def _prim_paths(layer: Sdf.Layer) -> list:
    """Every prim spec path of `layer`, parents first."""
    out = []
    layer.Traverse(Sdf.Path.absoluteRootPath,
                   lambda p: out.append(p) if p.IsPrimPath() else None)
    return sorted(out, key=lambda p: p.pathElementCount)
