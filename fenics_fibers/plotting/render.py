"""Off-screen pictures of networks with pyvista (tubes coloured by a field).

Real fiber radii (50-250 nm in a 95 um box) are too thin to see, so tubes are drawn
with a visual radius ``max(r, tube_fraction * box)``; the colour carries the data.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from fenics_fibers.errors import InputError
from fenics_fibers.io.atomic import atomic_path
from fenics_fibers.network.model import Network

__all__ = ["render_network"]


def _pyvista():
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import pyvista as pv
    except ImportError:
        raise InputError("network pictures need pyvista: pip install 'fenics-fibers[render]' (or pyvista)",
                         field="picture") from None

    pv.OFF_SCREEN = True
    return pv


def render_network(
    network: Network,
    path: str | os.PathLike,
    field: str | npt.ArrayLike = "radius",
    displacement: npt.ArrayLike | None = None,
    title: str | None = None,
    window_size: tuple[int, int] = (1200, 1000),
    tube_fraction: float = 0.002,
    log_scale: bool = False,
    cmap: str = "viridis",
) -> Path:
    """Render a network to a PNG file.

    Args:
        network: The network.
        path: Output ``.png``.
        field: ``"radius"``, ``"fiber_id"``, ``"node_kind"`` or per-element values (M,).
        displacement: Nodal displacement (N, 3) in um to draw the deformed state.
        title: Scalar bar title (default: the field name).
        window_size: Picture size in pixels.
        tube_fraction: Minimum tube radius as a fraction of the largest box edge.
        log_scale: Colour by log10 of the field (for energies).
        cmap: Matplotlib colour map name.

    Returns:
        The path written.
    """
    pv = _pyvista()
    x = network.nodes if displacement is None else network.nodes + np.asarray(displacement).reshape(-1, 3)
    lines = np.hstack([np.full((network.num_elements, 1), 2), network.elements]).ravel()
    poly = pv.PolyData(x, lines=lines)
    if isinstance(field, str):
        name = field
        if field == "radius":
            values = network.element_radius
        elif field == "fiber_id":
            values = network.element_fiber.astype(float)
        else:
            raise InputError("unknown field (use radius, fiber_id or pass per-element values)",
                             field="field", value=field)
    else:
        name = title or "value"
        values = np.asarray(field, dtype=np.float64)
        if values.shape != (network.num_elements,):
            raise InputError(f"need one value per element ({network.num_elements})", field="field",
                             value=values.shape)
    if log_scale:
        values = np.log10(np.maximum(values, np.max(values) * 1e-12 if np.max(values) > 0 else 1e-300))
        name = f"log10 {name}"
    poly.cell_data[name] = values
    size = float(np.max(network.size))
    tubes = poly.tube(radius=max(float(network.fiber_radius.max()), tube_fraction * size), n_sides=8)
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    plotter.add_mesh(tubes, scalars=name, cmap=cmap, show_scalar_bar=True,
                     # vertical bar right of the box; the title's line break lifts it clear of
                     # the top label
                     scalar_bar_args={"title": f"{title or name}\n", "color": "black", "vertical": True,
                                      "position_x": 0.88, "position_y": 0.2, "height": 0.6, "width": 0.04,
                                      "title_font_size": 16, "label_font_size": 14, "n_labels": 5})
    plotter.add_axes(color="black", xlabel="x", ylabel="y", zlabel="z")  # axis triad
    plotter.add_mesh(pv.Box(bounds=np.array(network.box).T.ravel()), style="wireframe", color="grey")
    centre = network.box.mean(axis=0)
    plotter.camera_position = [tuple(centre + size * np.array([1.5, 0.7, 2.4])), tuple(centre), (0, 1, 0)]
    plotter.camera.zoom(0.9)  # room for the colour bar
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return path
