"""Paper-style figures: symbol conventions, labels naming engine/knobs/partial runs, files written."""

import matplotlib.image as mpimg
import numpy as np
import pandas as pd

from granseg.figures import (plot_camera_fluctuations, plot_camera_phi, plot_compare, plot_development,
                             plot_profiles, run_label, species_marker)

META = {"case": "test-I", "engine": "liggghts", "scene": "window", "knobs": {"dt_factor": 50},
        "t_from_dagger": 10.0, "t_to_dagger": 20.0, "n_frames_used": 40, "partial": True, "status": "failed",
        "species": [{"name": "A", "material": "ceramic", "radius": 1.59e-3},
                    {"name": "B", "material": "acrylic", "radius": 1.98e-3}],
        "F": 1000.0, "depth": 3.57e-3, "n_slices": 5, "nubar_A": 0.12, "nubar_B": 0.275,
        "x1": 0.292, "x2": 0.326, "nubar_cell": [0.1, 0.3]}


def fake_table(n=5, strips=False):
    y = (np.arange(n) + 0.5) / n
    rows = []
    for sp in ("A", "B", "mixture"):
        d = {"species": sp, "y_over_Y": y}
        for q in ("nu", "phi", "f", "u_over_U", "sqrtT_over_U", "ux_rms_over_U", "uy_rms_over_U", "uz_rms_over_U"):
            d[q] = np.linspace(0.1, 0.5, n)
            d[q + "_se"] = np.full(n, 0.01)
        rows.append(pd.DataFrame(d))
    return pd.concat(rows, ignore_index=True)


def test_species_markers_follow_fig6_and_labels_name_engine_knobs_and_partial_runs():
    assert species_marker(META, "A")[0] == "D"              # ceramic: diamond
    assert species_marker(META, "B")[0] == "o"              # larger acrylic: circle
    m2 = dict(META, species=[{"name": "A", "material": "acrylic", "radius": 1.6e-3},
                             {"name": "B", "material": "acrylic", "radius": 1.98e-3}])
    assert species_marker(m2, "A")[0] == "s"                # smaller acrylic: square
    lab = run_label(META)
    assert "liggghts" in lab and "dt_factor=50" in lab and "PARTIAL" in lab and "40 frames" in lab


def test_every_figure_is_written(tmp_path):
    t = fake_table()
    paths = [
        plot_profiles(t, META, tmp_path / "p.png"),
        plot_camera_fluctuations(t, META, tmp_path / "c4.png", interior=t),
        plot_camera_phi(t, META, tmp_path / "c5.png", interior=t),
        plot_compare([(t, META), (t, dict(META, engine="yade"))], tmp_path / "cmp.png",
                     theory=pd.DataFrame({"y_over_Y": [0.1, 0.9], "u_over_U": [0.1, 0.6], "sqrtT_over_U": [0.1, 0.2],
                                          "phi_A": [1.1, 0.9], "phi_B": [0.9, 1.1]})),
    ]
    dev = pd.DataFrame({"s": [0.1, 0.5, 0.9], "s_lo": [0, 0.4, 0.8], "s_hi": [0.2, 0.6, 1.0],
                        "section": ["lower straight", "right bend", "upper straight"],
                        **{c: [0.3, 0.35, 0.4] for c in ("nu", "nu_A", "nu_B")},
                        **{c + "_se": [0.01] * 3 for c in ("nu", "nu_A", "nu_B")}})
    paths.append(plot_development(dev, META, tmp_path / "d.png"))
    for p in paths:
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 500
        assert img[..., :3].std() > 0.05           # not a blank canvas
