"""Extended light fields (thesis ch. 4): plan, build, store, resample.

One module per step of the thesis's pipeline:

- :mod:`~vizlf.lightfield.plan` — what a build computes (Table 4.1: the
  channels each relighting method reads, bytes, rays, capture terms);
- :mod:`~vizlf.lightfield.build` — ray casting the sample lines (§4.2.2);
- :mod:`~vizlf.lightfield.field` — the stored channels and their encodings
  (:class:`LightField`; the front-surface rule);
- :mod:`~vizlf.lightfield.cache` — reuse of stored fields (:mod:`vizlf.store`);
- :mod:`~vizlf.lightfield.resampling` — camera rays to ``(u, v, s, t)`` and the
  filter's neighbours (§2.4.3);
- :mod:`~vizlf.lightfield.surface` — intersections and normals estimated from
  the stored depths (§4.2.5-4.2.7), which relighting shades;
- :mod:`~vizlf.lightfield.display` — stored channels shown from any camera.

Everything public is re-exported here (and documented in its own module).
:mod:`vizlf.relighting` depends on this package, never the reverse.
"""

from vizlf.lightfield.build import (CHANNEL_BUILDERS, build_lightfield, channel_layout,
                                    check_build_memory, lightfield_samples,
                                    silhouette_samples)
from vizlf.lightfield.cache import (default_lightfield_path, lightfield_key,
                                    load_or_build_lightfield, scene_lightfield,
                                    scene_memory_limit)
from vizlf.lightfield.display import channel_image, channel_values, display_image
from vizlf.lightfield.field import (DEPTH_EMPTY, LightField, dequantize_normals,
                                    quantize_normals, st_distances, twoplane_from_dict,
                                    twoplane_to_dict)
from vizlf.lightfield.plan import (BUILD_BYTES_PER_RAY, DEFAULT_MEMORY_LIMIT_MIB, NEUTRAL,
                                   LightFieldPlan, plan_from_scene, plan_lightfield,
                                   scene_bounds, scene_size, select_parameterization)
from vizlf.lightfield.resampling import (CHUNK, DEPTH_REJECT, THESIS, Recon,
                                         View, blend, neighbours, ray_neighbours,
                                         reconstruction, render_samples, resample,
                                         resample_channel, scatter, view_of)
from vizlf.lightfield.surface import (approximated_normals, check_depth_threshold,
                                      diagonal_normals, intersect, point_error_bound,
                                      sample_normals_approx, stored_normals)

