"""What one stored sample holds, as rows for the viewer's sample inspector.

A sample ``(iu, iv, is, it)`` of a two-plane parameterization is the bundle
of lines from the uv sample to the st sample (thesis Section 2.2).  Its
visibility-field entry lists the cells those lines hit with hit counts
(Section 3.2); its light-field entry holds the radiance, depth, normal, kd
and coverage of the front surface along them (Section 4.2).  The rows are
plain ``(label, text)`` pairs so that they are checked without any GUI.
"""

from __future__ import annotations

import numpy as np

from vizlf.lightfield import dequantize_normals
from vizlf.shading import decode_srgb8


def _vec(v, fmt="{:.3f}") -> str:
    return "(" + ", ".join(fmt.format(float(x)) for x in v) + ")"


def _rgb(values) -> str:
    """Stored colour as 8-bit sRGB (how it is displayed) and linear RGB."""
    values = np.asarray(values)
    if values.dtype == np.uint8:
        linear = decode_srgb8(values)
        return f"sRGB {tuple(int(x) for x in values)}, linear {_vec(linear)}"
    return f"linear {_vec(values)}"


def sample_rows(tp, index, visibility=None, lightfield=None, *,
                not_built=()) -> list[tuple[str, str]]:
    """The inspector's rows for sample ``index`` of parameterization ``tp``.

    Parameters
    ----------
    tp : vizlf.geometry.twoplane.TwoPlane
    index : (iu, iv, is, it)
    visibility : vizlf.visibility.VisibilityField of ``tp``, optional: adds
        the cells the sample's lines hit, most-hit first, with their counts.
    lightfield : vizlf.lightfield.LightField of ``tp``, optional: adds every
        stored channel of the sample (an empty sample says so).
    not_built : names of fields the scene builds that are not built yet
        (said, so that a missing row is not taken for an empty sample).
    """
    idx = tuple(int(i) for i in index)
    o, d = tp.coords_to_lines(np.asarray(idx, float)[None] + 0.5)
    rows = [("sample (u, v, s, t)", str(idx)),
            ("centre line", f"from {_vec(o[0])} along {_vec(d[0])}")]
    rows += [(name.replace("lightfield", "light field"), "not built yet (shown once a "
              "mode or slice channel needs it)") for name in not_built]
    if visibility is not None:
        cells, counts = visibility.cells[idx], visibility.counts[idx]
        hit = [(int(c), int(n)) for c, n in zip(cells, counts) if c >= 0]
        total = visibility.sub_uv ** 2 * visibility.sub_st ** 2
        rows.append(("cells (hits of %d lines)" % total,
                     ", ".join(f"{c} ×{n}" for c, n in hit) if hit else "none (empty)"))
    if lightfield is not None:
        flat = int(np.ravel_multi_index(idx, lightfield.shape))
        ch = lightfield.channels
        if bool(lightfield.empty()[flat]):
            rows.append(("light field", "empty: every line missed the scene"))
            return rows
        if "radiance" in ch:
            rows.append(("radiance", _rgb(ch["radiance"][idx])))
        if "depth" in ch:
            rows.append(("depth (from uv)", f"{lightfield.uv_depth()[flat]:.4f}"))
        if "normal" in ch:
            rows.append(("normal", _vec(dequantize_normals(ch["normal"][idx][None])[0])))
        if "kd" in ch:
            rows.append(("kd", _rgb(ch["kd"][idx])))
        if "object" in ch:
            rows.append(("object", str(int(ch["object"][idx]))))
        rows.append(("coverage", f"{lightfield.alpha()[flat]:.3f}"))
    return rows
