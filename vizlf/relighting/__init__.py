"""Relighting of extended light fields (thesis ch. 4, Table 4.1).

- :mod:`~vizlf.relighting.methods` — the methods A0, A1.x, A2.x: options,
  the fused per-ray kernel, dispatch, shading (its docstring describes the
  four stages);
- :mod:`~vizlf.relighting.reference` — the ground truth: the same view ray
  traced through Embree with the same shading (the errors against it, and
  the one relit-frame evaluation: :mod:`vizlf.evaluation.frames`).

The surface estimates the methods shade (intersections, normals) live in
:mod:`vizlf.lightfield.surface`; they are re-exported here with the rest.
"""

from vizlf.lightfield.display import channel_image
from vizlf.lightfield.surface import (approximated_normals, check_depth_threshold,
                                      diagonal_normals, intersect, sample_normals_approx,
                                      stored_normals)
from vizlf.relighting.methods import (Illumination, RelightOptions, RelightResult, relight,
                                      relight_a0, relight_a1_1, relight_a1_2, relight_a1_3,
                                      relight_a2_1, relight_a2_2, relight_a2_3)
from vizlf.relighting.reference import (MAX_LIGHTS, extra_lights, reference_lights,
                                        reference_render)

