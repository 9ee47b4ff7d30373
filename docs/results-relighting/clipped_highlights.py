"""A1.3 on the sphere scene with its own capture light (8-bit radiance), and
with the capture light 3x brighter, so that 8-bit storage clips the captured
highlight (8-bit vs hdr radiance): ΔE at the clipped pixels, over the whole
image, by distance from the silhouette, and the clamped (negative) pixels,
thesis vs depth reconstruction.  Writes the JSON file named on the command
line; make_figures.py turns it into the page's table."""
import json, sys
import numpy as np
from vizlf.scene import load_scene
from vizlf.cli._common import resolve_scene
from vizlf.lightfield import build_lightfield, plan_from_scene, scene_size
from vizlf.relighting import Illumination, RelightOptions, reference_render
from vizlf.evaluation.frames import error_mask, relight_frame
from vizlf.evaluation.metrics import delta_e_2000
from vizlf.geometry.raycast import RayCaster
from vizlf.cli._relight import lights_for
out = {}
for scale, hdr in ((1.0, False), (3.0, False), (3.0, True)):
    scene = load_scene(resolve_scene("sphere"), {"fields.lightfield.hdr": hdr, "fields.lightfield.methods": ["A0", "A1.3"]})
    import dataclasses
    from vizlf.lightfield import plan_lightfield
    base = plan_from_scene(scene)
    # Capture lights 3x brighter: the highlight exceeds 1 and 8-bit storage clips it.
    cap = [dataclasses.replace(lt, color=scale * np.asarray(lt.color)) for lt in base.capture_lights]
    plan = plan_lightfield(base.twoplane, list(base.materials), cap, methods=list(base.methods),
                           hdr=hdr, ambient=base.ambient, background=base.background)
    lf = build_lightfield(plan, scene.meshes)
    il0 = Illumination.from_scene(scene)
    il = Illumination(il0.materials, il0.ambient, tuple(cap), il0.background, il0.neutral)
    caster = RayCaster(scene.meshes)
    lights = lights_for(scene, None)
    cams = scene.cameras()
    cams = [cams[i].with_size((300, 300)) for i in np.linspace(0, len(cams) - 1, 4).round().astype(int)]
    for rec in ("thesis", "depth"):
        o = RelightOptions(reconstruction=rec)
        des, clipped, allde, bands, cl = [], 0, [], [], 0
        for cam in cams:
            cap = reference_render(caster, cam, il, list(il.capture_lights))
            clip = cap.mask & (cap.image.max(axis=2) >= 1.0)   # what 8-bit storage clips
            fr = relight_frame(lf, cam, "A1.3", lights, il, caster=caster,
                               scene_size=scene_size(scene), filter="uvst", options=o)
            res, ref, e = fr.result, fr.reference, fr.errors
            de = delta_e_2000(res.image, ref.image, error_mask(res, ref))
            if clip.any():
                des.append(float(de.per_pixel[clip].mean())); clipped += int(clip.sum())
            allde.append(e["deltaE_mean"]); bands.append(e["deltaE_by_distance"]); cl += e["clamped_pixels"]
        key = f"x{scale:g}-{'hdr' if hdr else '8bit'}-{rec}"
        out[key] = {"clipped_pixels": clipped, "deltaE_clipped": float(np.mean(des)) if des else None,
                    "deltaE_mean": float(np.mean(allde)), "clamped_pixels": cl,
                    "by_distance": {k: float(np.mean([b[k] for b in bands if b[k] is not None])) for k in bands[0]}}
        print(key, json.dumps(out[key]), flush=True)
json.dump(out, open(sys.argv[1], "w"), indent=1)
